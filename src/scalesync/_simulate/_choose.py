"""Which engine and method a run uses when it does not say: the loop's rates decide.

The choice reads the loop's linear-regime rates (:func:`network_rate`,
:func:`stiffness_rate`) and the registry (:mod:`._engines._registry`), and it says why:
:func:`choose` returns the engine, the method and the reason recorded in
``sim.settings["choice"]``.
"""

from __future__ import annotations

import warnings

import numpy as np

from ._engines._registry import ENGINES
from ._model import ClosedLoop

__all__ = [
    "StiffnessWarning",
    "choose",
    "choose_method",
    "fast_method",
    "network_rate",
    "stiffness_rate",
    "warn_if_stiff",
]


class StiffnessWarning(UserWarning):
    """The network or the gains make the problem stiff for the chosen solver."""


#: Above this linear-regime rate the default method is implicit (BDF). The saturated
#: transients of these protocols need steps of about 0.05-0.1 time units for accuracy;
#: an explicit method is held to ``h < 3 / rate`` by stability, which costs more than
#: that only once the rate passes a few tens.
STIFF_RATE = 50.0
#: From this relative tolerance on, the compiled engine's default is Dormand-Prince on the
#: whole state instead of the multirate method (see :func:`fast_method`).
LOOSE_RTOL = 1e-3
#: Where the exponential multirate method does not fit (:func:`exponential_fits`): up to
#: this network rate the multirate method, its global steps held by stability to about
#: ``3 / rate``, is faster than Runge-Kutta-Chebyshev and far faster than BDF; past it RKC
#: is (Example 1, t in [0, 30], on two cores: stars of 60 and 200 agents, rates 119 and
#: 399: MR 0.06 s and 0.39 s, RKC 0.13 s and 0.56 s, BDF 0.79 s and 1.95 s; a star of
#: 1,000, rate 1,999: MR 6.7 s, RKC 2.4 s, BDF 6.5 s). Where it fits, EMR is faster than
#: all three (the same stars, both ways: 0.02 s, 0.08 s and 0.73 s; Les Misérables with
#: Example 2's design, rate 316, until 1e-3: 3.0 s against 15.8 s with MR).
MR_STIFF_MAX = 700.0
#: Largest state that runs on SciPy's DOP853 when its compiled kernel is not cached yet:
#: compiling costs 10-15 s, DOP853 on such a loop a second or two.
TINY_SIZE = 200


def network_rate(loop: ClosedLoop) -> float:
    """Bound on the fastest linear rate of the network part of the loop.

    In error coordinates (see :mod:`._coords`) the network rows ``(ε, ξ)`` are linear, with
    the spectrum of ``I⊗A - c L̄⊗I`` and of the observer ``A - FC``: the larger of
    ``|λ(A - FC)|`` and ``c`` times :meth:`Network.spectral_radius_bound` (the smaller of
    Gershgorin's row and column bounds). This is what holds the multirate method's global
    steps.
    """
    d = loop.design
    rates = [d.coupling_gain * loop.network.spectral_radius_bound()]
    obs = d.observer_eigenvalues
    if obs is not None:
        rates.append(float(np.abs(obs).max()))
    return max(rates)


def stiffness_rate(loop: ClosedLoop) -> float:
    """Bound on the fastest linear-regime rate of the networked loop: the larger of
    :func:`network_rate` and the fastest eigenvalue of the agent loop ``A + B·feedback``.
    """
    return max(float(np.abs(loop.design.linear_loop_eigenvalues).max()), network_rate(loop))


#: Largest state for which SciPy's engine picks BDF with a sparse LU by itself.
IMPLICIT_MAX_SIZE = 20_000


def exponential_fits(loop: ClosedLoop) -> bool:
    """Whether the exponential multirate method takes this loop: its network rows are few
    enough to hold ``exp(M h)`` densely, or its network is undirected (symmetric weights:
    ``L̄``'s eigenvectors are orthogonal) with few enough agents to work in its modes."""
    from ._engines._numba._linear import DENSE_MAX, MODES_MAX

    N = loop.network.n_agents
    rows = N * loop.design.agent.n * (2 if loop.partial else 1)
    if rows <= DENSE_MAX:
        return True
    adj = loop.network.adjacency
    return 0 < loop.network.n_edges and N <= MODES_MAX and abs(adj - adj.T).max() == 0.0


def choose_method(loop: ClosedLoop) -> str:
    """SciPy's method: ``"RK45"``, or ``"BDF"`` (exact sparse Jacobian) when the loop is
    stiff and small."""
    stiff = stiffness_rate(loop) > STIFF_RATE
    return "BDF" if stiff and loop.size <= IMPLICIT_MAX_SIZE else "RK45"


def fast_method(loop: ClosedLoop, rtol: float | None = None) -> str:
    """The compiled engine's method for ``method="auto"``.

    With a stiff network part (rate above :data:`STIFF_RATE`), the exponential multirate
    method where it fits (:func:`exponential_fits`): its network steps follow the accuracy,
    not the stiffness. Else RKC when the network part is stiffer than
    :data:`MR_STIFF_MAX`; else the multirate
    method (whose global steps a stiff network part holds by stability), except at loose
    tolerances (``rtol >= 1e-3``) with an agent loop that is not stiff either, where
    Dormand-Prince on the whole state is faster (1.1-2.2× on 10⁵-10⁶ agents) at an
    accuracy of the same order (up to twice the error at 10⁶ agents: its RMS norm lets a
    few agents' errors grow): there the global steps are as long as the agents' own
    would be, so the multirate method's separate per-agent integration only adds a second
    pass over the agents each step. See docs/simulation.md.
    """
    rate = network_rate(loop)
    if rate > STIFF_RATE and exponential_fits(loop):
        return "EMR"
    if rate > MR_STIFF_MAX:
        return "RKC"
    loose = rtol is not None and rtol >= LOOSE_RTOL
    return "RK45" if loose and stiffness_rate(loop) <= STIFF_RATE else "MR"


def choose(
    loop: ClosedLoop, engine: str, method: str, rtol: float | None, *, threads: int = 1
) -> tuple[str, str, str, float]:
    """The engine, method, reason and default ``rtol`` of ``simulate(engine=engine,
    method=method)``.

    With ``engine="auto"``: the compiled engine's :func:`fast_method` (a stiff agent loop
    costs the multirate method only each agent's own steps, a stiff network part its
    global steps, up to :data:`MR_STIFF_MAX`; past that, Runge-Kutta-Chebyshev); a method
    only SciPy has goes to SciPy. A loop of at most :data:`TINY_SIZE` states whose compiled
    kernel is not cached runs on SciPy's DOP853 instead of compiling (a newcomer's first
    runs, or a new agent's), at the compiled method's default tolerance, unless ``threads``
    asks for the compiled engine's threads. It does so until the kernel is compiled by a
    run that needs it (``engine="numba"``, or a larger loop of the same agent), so the
    engine of such a run depends on the machine's kernel cache; ``sim.settings`` says
    which it was.
    """
    engine, method, why, tol_of = _choose(loop, engine, method, rtol, threads)
    return engine, method, why, ENGINES[tol_of[0]].methods[tol_of[1]].default_rtol


def _choose(
    loop: ClosedLoop, engine: str, method: str, rtol: float | None, threads: int
) -> tuple[str, str, str, tuple[str, str]]:
    """:func:`choose`, with the engine and method whose default tolerance applies."""
    if engine != "auto":
        if method != "auto":
            return engine, method, "as asked", (engine, method)
        if engine == "scipy":
            chosen = choose_method(loop)
            return engine, chosen, "SciPy's default for this loop's rates", (engine, chosen)
        if engine == "jax":
            return engine, "RK45", "the JAX engine's one method", (engine, "RK45")
        chosen = fast_method(loop, rtol)
        return engine, chosen, _why_fast(loop, chosen), (engine, chosen)
    if method != "auto":
        if method in ENGINES["numba"].methods:
            return "numba", method, "the compiled engine has this method", ("numba", method)
        return "scipy", method, "only SciPy has this method", ("scipy", method)
    chosen = fast_method(loop, rtol)
    if loop.size <= TINY_SIZE and stiffness_rate(loop) <= STIFF_RATE and threads == 1:
        from ._engines._numba._cache import kernel_is_cached  # compiles nothing

        if not kernel_is_cached(loop.design, loop.saturation, chosen):
            return (
                "scipy",
                "DOP853",
                f"a loop of {loop.size} states whose compiled kernel ({chosen}) is not cached "
                "yet: SciPy's DOP853 instead of compiling it",
                ("numba", chosen),  # at the compiled method's tolerance
            )
    return "numba", chosen, _why_fast(loop, chosen), ("numba", chosen)


def _why_fast(loop: ClosedLoop, method: str) -> str:
    """Why :func:`fast_method` picked ``method`` for ``loop``."""
    if method == "RKC":
        return "the compiled engine: the network part is stiff, Runge-Kutta-Chebyshev"
    if method == "RK45":
        return "the compiled engine: at rtol >= 1e-3, Dormand-Prince on the whole state"
    if method == "EMR":
        return (
            f"the compiled engine: the network part is stiff (rate {network_rate(loop):.3g}) "
            "and small enough to advance exactly, exponential multirate"
        )
    if network_rate(loop) > STIFF_RATE:
        return (
            "the compiled engine's default: multirate Dormand-Prince, its global steps held "
            f"by the stiff network part (rate {network_rate(loop):.3g} <= {MR_STIFF_MAX:g})"
        )
    return "the compiled engine's default: multirate Dormand-Prince"


def warn_if_stiff(loop: ClosedLoop, engine: str, method: str) -> None:
    """Warn when the loop is stiff for an explicit method chosen for it."""
    rate = stiffness_rate(loop)
    if rate <= STIFF_RATE:
        return
    degree = loop.network.in_degree.max()
    if method == "RKC":
        stages = 1 + int(np.sqrt(1.0 + 1.54 * 0.1 * rate))
        warnings.warn(
            f"the closed loop is stiff (fastest linear-regime rate ≈ {rate:.3g}, from the "
            f"gains or a weighted in-degree of {degree:.3g}): the compiled engine integrates "
            f"it with Runge-Kutta-Chebyshev, whose stage count grows with the step (about "
            f"{stages} stages at h = 0.1) instead of Dormand-Prince held to steps of about "
            f"{3.0 / rate:.2g}",
            StiffnessWarning,
            stacklevel=3,
        )
    elif method in ("RK45", "DOP853"):
        why, fix = (
            ("the JAX engine has only RK45", "pass engine='numba' or 'auto' instead")
            if engine == "jax"
            else (
                f"too large (state size {loop.size}) for the implicit solver",
                "pass method='BDF' to force the implicit solver",
            )
        )
        warnings.warn(
            f"the closed loop is stiff (fastest linear-regime rate ≈ {rate:.3g}, from the "
            f"gains or a weighted in-degree of {degree:.3g}) and {why}: {method} will take "
            f"steps of about {3.0 / rate:.2g}; {fix}",
            StiffnessWarning,
            stacklevel=3,
        )
