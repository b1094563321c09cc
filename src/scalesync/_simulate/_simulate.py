"""``simulate``: the networked closed loop from initial conditions to synchronization."""

from __future__ import annotations

import time
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import linalg

from .._design import Design
from .._errors import DimensionError
from .._network import Network
from .._saturation import saturation_levels
from .._validation import as_count, as_positive_float
from ._driver import IMPLICIT, METHODS, Outcome, integrate_loop
from ._fast import from_error, integrate_fast, to_error
from ._initial import draw_entries
from ._jax import integrate_jax
from ._model import ClosedLoop
from ._options import (
    LARGEST_STATE,
    check_ic_size,
    check_initial_magnitude,
    check_max_points,
    check_progress,
    check_rtol,
    check_seed,
    check_t_eval,
    check_until,
    require_run_memory,
)
from ._result import Simulation

__all__ = [
    "ENGINES",
    "StiffnessWarning",
    "choose_method",
    "fast_method",
    "network_rate",
    "simulate",
    "stiffness_rate",
]


class StiffnessWarning(UserWarning):
    """The network or the gains make the problem stiff for the chosen solver."""


#: Registered simulation engines: ``"numba"`` (compiled, in error coordinates; the
#: default), ``"scipy"`` (SciPy's ODE solvers, the reference) and ``"jax"`` (the same
#: error coordinates with JAX, for GPUs; the ``gpu`` extra).
ENGINES: tuple[str, ...] = ("numba", "scipy", "jax")
#: Methods of the compiled engine: multirate Dormand-Prince (``"MR"``: global steps on the
#: linear network part, every agent's saturated part on its own steps; the default),
#: Dormand-Prince 5(4) on the whole state (``"RK45"``, as SciPy's) and damped
#: second-order Runge-Kutta-Chebyshev (``"RKC"``: explicit, with a stability interval that
#: grows with the square of its stage count, for networks whose in-degrees make them stiff).
FAST_METHODS: tuple[str, ...] = ("MR", "RK45", "RKC")
#: Default relative tolerance of each engine.
DEFAULT_RTOL = {"numba": 1e-8, "scipy": 1e-6, "jax": 1e-8}
#: Methods of the JAX engine (Dormand-Prince 5(4) on the whole state, as SciPy's RK45).
JAX_METHODS: tuple[str, ...] = ("RK45",)
#: The compiled engine keeps recorded trajectories under about this many bytes by
#: recording fewer points (``max_points``) on large networks.
RECORD_BYTES = 256 * 2**20

#: Above this linear-regime rate the default method is implicit (BDF). The saturated
#: transients of these protocols need steps of about 0.05-0.1 time units for accuracy;
#: an explicit method is held to ``h < 3 / rate`` by stability, which costs more than
#: that only once the rate passes a few tens.
_STIFF_RATE = 50.0
#: From this relative tolerance on, the compiled engine's default is Dormand-Prince on the
#: whole state instead of the multirate method (see :func:`fast_method`).
_LOOSE_RTOL = 1e-3
#: Largest state for which BDF with a sparse LU is used automatically.
_IMPLICIT_MAX_SIZE = 20_000


def record_points(max_points: int, state_size: int) -> int:
    """Records kept without ``t_eval``: at most ``max_points``, and fewer for a large state so
    that the record stays under :data:`RECORD_BYTES`."""
    return max(2, min(max_points, RECORD_BYTES // (8 * max(state_size, 1))))


def network_rate(loop: ClosedLoop) -> float:
    """Bound on the fastest linear rate of the network part of the loop.

    In error coordinates (see :mod:`scalesync._simulate._kernel`) the network rows
    ``(ε, ξ)`` are linear, with the spectrum of ``I⊗A - c L̄⊗I`` and of the observer
    ``A - FC``: the larger of ``|λ(A - FC)|`` and ``c`` times
    :meth:`Network.spectral_radius_bound` (the smaller of Gershgorin's row and column
    bounds). This is what holds the multirate method's global steps.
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


def choose_method(loop: ClosedLoop) -> str:
    """``"RK45"``, or ``"BDF"`` (exact sparse Jacobian) when the loop is stiff and small."""
    stiff = stiffness_rate(loop) > _STIFF_RATE
    return "BDF" if stiff and loop.size <= _IMPLICIT_MAX_SIZE else "RK45"


def fast_method(loop: ClosedLoop, rtol: float | None = None) -> str:
    """The compiled engine's method for ``method="auto"``.

    RKC when the network part is stiff; else the multirate method, except at loose
    tolerances (``rtol >= 1e-3``) with an agent loop that is not stiff either, where
    Dormand-Prince on the whole state is faster (1.1-2.2× on 10⁵-10⁶ agents) at an
    accuracy of the same order (up to twice the error at 10⁶ agents: its RMS norm lets a
    few agents' errors grow): there the global steps are as long as the agents' own
    would be, so the multirate method's separate per-agent integration only adds a second
    pass over the agents each step. See docs/simulation.md.
    """
    if network_rate(loop) > _STIFF_RATE:
        return "RKC"
    loose = rtol is not None and rtol >= _LOOSE_RTOL
    return "RK45" if loose and stiffness_rate(loop) <= _STIFF_RATE else "MR"


def choose_engine(loop: ClosedLoop, method: str, rtol: float | None = None) -> tuple[str, str]:
    """The engine and method ``simulate(engine="auto", method=method, rtol=rtol)`` uses.

    The compiled engine's :func:`fast_method` while the network part is not stiff (a
    stiff agent loop costs the multirate method only each agent's own steps); for a stiff
    network part, SciPy's BDF (exact sparse Jacobian) while the state is small enough for
    its sparse LU, else the compiled Runge-Kutta-Chebyshev; a SciPy method asked for by
    name goes to SciPy.
    """
    if method not in ("auto", *FAST_METHODS):
        return "scipy", method
    if method != "auto":
        return "numba", method
    if network_rate(loop) > _STIFF_RATE and loop.size <= _IMPLICIT_MAX_SIZE:
        return "scipy", "BDF"
    return "numba", fast_method(loop, rtol)


def _threads(value: Any) -> int:
    """``threads``, checked: an int from 1 to the number of threads Numba can run."""
    value = as_count(value, "threads")
    if value > 1:
        import numba

        most = int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]
        if value > most:
            raise ValueError(
                f"`threads={value}` is more than the {most} threads Numba can run on this "
                f"machine: pass at most {most} (or set NUMBA_NUM_THREADS before the import)"
            )
    return int(value)


def _block(
    value: ArrayLike | None, shape: tuple[int, ...], name: str
) -> NDArray[np.float64] | None:
    if value is None:
        return None
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"`{name}` must be an array of numbers of shape {shape}: {exc}") from exc
    if arr.shape != shape:
        raise DimensionError(f"`{name}` must have shape {shape}; got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"`{name}` has NaN or infinite entries")
    return arr


def simulate(
    design: Design,
    network: Network,
    *,
    t_final: float = 200.0,
    x0: ArrayLike | None = None,
    xr0: ArrayLike | None = None,
    controller0: ArrayLike | None = None,
    seed: int | np.random.SeedSequence | None = None,
    ic_size: Sequence[float] = (1.0, 10.0),
    until: float | None = None,
    engine: str = "auto",
    method: str = "auto",
    rtol: float | None = None,
    atol: float | None = None,
    t_eval: ArrayLike | None = None,
    max_points: int = 4000,
    max_steps: int | None = None,
    max_wall_time: float | None = None,
    saturation: float | ArrayLike = 1.0,
    threads: int = 1,
    progress: bool = True,
) -> Simulation:
    """Simulate ``design`` on ``network``: N agents, their protocols and the exosystem.

    Parameters
    ----------
    design : Design
        The protocol (from :func:`scalesync.design`).
    network : Network
        The communication network with its root set.
    t_final : float, default 200
        Horizon (the cap when ``until`` is given).
    x0 : array_like, shape (N, n), optional
        Agent initial states.
    xr0 : array_like, shape (n,), optional
        Exosystem initial state.
    controller0 : array_like, shape (N, n_c), optional
        Protocol initial states: ``χ`` (``n_c = n``) or ``(x̂, χ)`` (``n_c = 2n``).
    seed : int or SeedSequence, optional
        Required when any initial condition is drawn. Drawn entries are ``±U(lo, hi)``
        with ``(lo, hi) = ic_size`` and a random sign, independently for every entry of
        ``x0``, ``xr0`` and ``controller0``.
    ic_size : (float, float), default (1, 10)
        Size range of drawn initial entries.
    until : float in (0, 1), optional
        Stop when the relative synchronization error ``max_i ||x_i - x_r|| / (value at 0)``
        first falls to ``until`` (the horizon ``t_final`` still caps the run).
    engine : {"auto", "numba", "scipy", "jax"}
        ``"numba"``: compiled for this system, in error coordinates (see
        docs/simulation.md); ``"scipy"``: SciPy's ODE solvers, the reference; ``"jax"``:
        Dormand-Prince in error coordinates with JAX, on a GPU when JAX has one (extra
        ``gpu``; records at ``t_eval`` or at ``max_points`` evenly spaced times);
        ``"auto"`` (default): ``"numba"``, or ``"scipy"`` for a method only it has and for
        stiff loops small enough for its implicit BDF.
    method : str, default "auto"
        ``"MR"`` (``"numba"``: multirate Dormand-Prince, global steps on the linear network
        part and each agent's saturated part on its own steps), ``"RK45"`` (both engines),
        ``"RKC"`` (``"numba"``: Runge-Kutta-Chebyshev, for stiff networks; ``"jax"`` has
        RK45 only), ``"DOP853"``, ``"RK23"``, ``"BDF"``, ``"Radau"``, ``"LSODA"``
        (``"scipy"``) or ``"auto"``: MR (compiled engine; RK45 at ``rtol >= 1e-3`` unless
        the agent loop is stiff) or RK45 (SciPy's), or when the network or gains make the
        problem stiff BDF with the exact sparse Jacobian (state up to 20,000) or RKC.
    rtol, atol : float
        Solver tolerances; ``rtol`` defaults to ``1e-8`` with the compiled engine (its
        trajectories then stay within 1e-3 of a tight reference, relative to the initial
        synchronization error, on the test problems; 1e-6 does not under saturation) and
        to ``1e-6`` with SciPy's (``1e-8`` with JAX); ``atol`` defaults to
        ``1e-3 · rtol · max(1, max |z0|)``.
        Long saturated transients are sensitive to tolerances: keep ``rtol <= 1e-6``
        for accurate trajectories.
    t_eval : array_like, optional
        Record at these times (strictly increasing, within ``[0, t_final]``); default:
        every accepted step, thinned by halves beyond
        ``max_points`` points (the compiled engine lowers ``max_points`` so that the
        record stays under about 256 MB).
    max_steps, max_wall_time : optional
        Budgets; a run that exhausts one ends with ``status="budget"``.
    saturation : float or array of shape (m,), default 1
        Saturation level(s) of ``σ`` (the paper's is 1).
    threads : int, default 1
        The compiled engine's passes over the agents (stages, gathers, each agent's
        saturated part) run on this many of Numba's threads, at most the number of cores
        Numba sees. Worth it from about 10⁵ agents (at 10⁶ a Dormand-Prince step is 1.7×
        faster on two cores); the first run with ``threads > 1`` compiles a parallel
        kernel. Results agree with one
        thread's to the tolerance, not bit for bit: the error norm is summed in another
        order, which can change the step sizes.
    progress : bool, default True
        Show a progress bar for runs longer than two seconds.

    Returns
    -------
    Simulation
        Trajectories, inputs, settings and status. Solver failure, NaN, overflow and
        divergence are reported in ``status``/``message`` (``success`` is False), never
        returned silently.

    Raises
    ------
    ValueError, TypeError
        For any invalid option, before anything is integrated; the message names it.
    MemoryLimitError
        When the run's arrays would not fit in the memory available (with the estimate).

    Examples
    --------
    >>> import scalesync as ss
    >>> d = ss.design(ss.example(1).agent)
    >>> sim = ss.simulate(d, ss.networks.paper_network(1), t_final=50, seed=1, progress=False)
    >>> sim.success, sim.x.shape == (sim.t.size, 3, 2)
    (True, True)
    """
    if not isinstance(design, Design):
        raise TypeError(f"`design` must be a scalesync.Design; got {type(design).__name__}")
    if not isinstance(network, Network):
        raise TypeError(f"`network` must be a scalesync.Network; got {type(network).__name__}")
    if engine != "auto" and engine not in ENGINES:
        raise ValueError(
            f"unknown engine {engine!r}; choose 'auto' or a registered engine: {list(ENGINES)}"
        )
    known = [*METHODS, *(m for m in FAST_METHODS if m not in METHODS)]
    if method != "auto" and method not in known:
        raise ValueError(f"unknown method {method!r}; choose 'auto' or one of {known}")
    if engine == "scipy" and method not in ("auto", *METHODS):
        raise ValueError(
            f"method {method!r} belongs to the compiled engine: pass engine='numba' or 'auto'"
        )
    if engine == "numba" and method not in ("auto", *FAST_METHODS):
        raise ValueError(
            f"engine 'numba' has methods {list(FAST_METHODS)}; got method={method!r}: pass "
            "engine='scipy' for SciPy's methods"
        )
    if engine == "jax" and method not in ("auto", *JAX_METHODS):
        raise ValueError(
            f"engine 'jax' has methods {list(JAX_METHODS)}; got method={method!r}: pass "
            "engine='numba' or 'scipy' for the others"
        )
    t_final = as_positive_float(t_final, "t_final")
    rtol = check_rtol(rtol)
    until = check_until(until)
    if max_steps is not None:
        max_steps = as_count(max_steps, "max_steps")
    if max_wall_time is not None:
        max_wall_time = as_positive_float(max_wall_time, "max_wall_time")
    threads = _threads(threads)
    t_eval_ = check_t_eval(t_eval, t_final)
    max_points = check_max_points(max_points)
    ic_size = check_ic_size(ic_size)
    seed = check_seed(seed)
    progress = check_progress(progress)
    loop = ClosedLoop(design, network, saturation=saturation_levels(saturation, design.agent.m))
    N, n, nc = loop.n_agents, loop.n, loop.n_controller
    require_run_memory(
        n_agents=N,
        n_states=n + nc + 2 * design.agent.m,
        n_records=record_points(max_points, N * (n + nc)) if t_eval_ is None else t_eval_.size,
        n_edges=network.n_edges,
        what=f"simulating {N} agents",
    )
    x0_ = _block(x0, (N, n), "x0")
    xr0_ = _block(xr0, (n,), "xr0")
    c0_ = _block(controller0, (N, nc), "controller0")
    check_initial_magnitude(
        [(k, v) for k, v in (("x0", x0_), ("xr0", xr0_), ("controller0", c0_)) if v is not None]
    )
    if any(v is None for v in (x0_, xr0_, c0_)):
        if seed is None:
            raise ValueError(
                "initial conditions are drawn at random: pass `seed=` (an int) or give all of "
                "`x0`, `xr0` and `controller0`"
            )
        rng = np.random.default_rng(seed)
        drawn = [draw_entries(rng, s, ic_size) for s in ((N, n), (n,), (N, nc))]
        x0_ = drawn[0] if x0_ is None else x0_
        xr0_ = drawn[1] if xr0_ is None else xr0_
        c0_ = drawn[2] if c0_ is None else c0_
    assert x0_ is not None and xr0_ is not None and c0_ is not None
    z0 = loop.pack(x0_, c0_, xr0_)
    requested = method
    if engine == "auto":
        engine, method = choose_engine(loop, method, rtol)
    elif engine == "jax":
        method = "RK45"
    elif method == "auto":
        method = choose_method(loop) if engine == "scipy" else fast_method(loop, rtol)
    if threads > 1 and engine != "numba":
        raise ValueError(
            f"`threads` applies to the compiled engine; this run uses engine {engine!r} "
            f"(method {method!r}): pass engine='numba' or leave threads=1"
        )
    if requested == "auto":
        rate = stiffness_rate(loop)
        if rate > _STIFF_RATE and method == "RKC":
            stages = 1 + int(np.sqrt(1.0 + 1.54 * 0.1 * rate))
            warnings.warn(
                f"the closed loop is stiff (fastest linear-regime rate ≈ {rate:.3g}, from the "
                f"gains or a weighted in-degree of {loop.network.in_degree.max():.3g}): the "
                f"compiled engine integrates it with Runge-Kutta-Chebyshev, whose stage count "
                f"grows with the step (about {stages} stages at h = 0.1) instead of Dormand-"
                f"Prince held to steps of about {3.0 / rate:.2g}",
                StiffnessWarning,
                stacklevel=2,
            )
        elif rate > _STIFF_RATE and method == "RK45":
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
                f"gains or a weighted in-degree of {loop.network.in_degree.max():.3g}) and "
                f"{why}: RK45 will take steps of about {3.0 / rate:.2g}; {fix}",
                StiffnessWarning,
                stacklevel=2,
            )
    if rtol is None:
        rtol = DEFAULT_RTOL[engine]
    if atol is None:
        atol = 1e-3 * rtol * max(1.0, float(np.abs(z0).max()))
    atol = as_positive_float(atol, "atol")

    start = time.perf_counter()
    if engine in ("numba", "jax"):
        out = _integrate_error_rows(
            engine,
            loop,
            x0_,
            c0_,
            xr0_,
            t_final=t_final,
            rtol=rtol,
            atol=atol,
            method=method,
            t_eval=t_eval_,
            max_points=max_points,
            until=until,
            max_steps=max_steps,
            max_wall_time=max_wall_time,
            progress=progress,
            threads=threads,
        )
    else:
        out = _integrate_scipy(
            loop,
            z0,
            x0_,
            xr0_,
            t_final=t_final,
            method=method,
            rtol=rtol,
            atol=atol,
            t_eval=t_eval_,
            max_points=max_points,
            until=until,
            max_steps=max_steps,
            max_wall_time=max_wall_time,
            progress=progress,
        )
    wall = time.perf_counter() - start
    x, xc, xr = loop.unpack(out.z.T)
    x = np.moveaxis(x, -1, 0)
    xc = np.moveaxis(xc, -1, 0)
    xr = np.moveaxis(xr, -1, 0)
    u = loop.inputs(xc[:, :, -n:])
    status, message = out.status, out.message
    if status in ("finished", "synchronized") and not (
        np.isfinite(x).all() and np.abs(x).max(initial=0.0) < LARGEST_STATE * 1e4
    ):
        status = "diverged"
        message = "overflow: a state or the synchronization error passed the float64 range"
    settings: dict[str, Any] = {
        "engine": engine,
        "t_final": t_final,
        "method": method,
        "rtol": rtol,
        "atol": atol,
        "until": until,
        "seed": None if seed is None else str(seed),
        "ic_size": [float(v) for v in ic_size],
        "saturation": loop.saturation.tolist(),
        "max_steps": max_steps,
        "max_wall_time": max_wall_time,
        "threads": threads,
    }
    return Simulation(
        t=out.t,
        x=x,
        xr=xr,
        controller=xc,
        u=u,
        sat_u=np.clip(u, -loop.saturation, loop.saturation),
        design=design,
        network=network,
        settings=settings,
        status=status,
        message=message,
        stats={"n_steps": out.n_steps, "nfev": out.nfev, "njev": out.njev, "wall_time": wall},
    )


def _integrate_scipy(
    loop: ClosedLoop,
    z0: NDArray[np.float64],
    x0_: NDArray[np.float64],
    xr0_: NDArray[np.float64],
    *,
    t_final: float,
    method: str,
    rtol: float,
    atol: float,
    t_eval: ArrayLike | None,
    max_points: int,
    until: float | None,
    max_steps: int | None,
    max_wall_time: float | None,
    progress: bool,
) -> Outcome:
    N, n = loop.n_agents, loop.n
    event = None
    if until is not None:
        err0 = float(np.linalg.norm(x0_ - xr0_, axis=1).max())
        scale = err0 if err0 > 0 else 1.0
        k = N * n
        level = until

        def event(z: NDArray[np.float64]) -> float:
            x, xr = z[:k].reshape(N, n), z[-n:]
            return float(np.linalg.norm(x - xr, axis=1).max()) / scale - level

    return integrate_loop(
        loop.rhs,
        z0,
        t_final,
        method=method,
        rtol=rtol,
        atol=atol,
        jac=loop.jacobian if method in IMPLICIT else None,
        t_eval=None if t_eval is None else np.asarray(t_eval, dtype=np.float64),
        max_points=max_points,
        event=event,
        event_label=None if until is None else (lambda g: f"rel. error {g + until:.2e}"),
        max_steps=max_steps,
        max_wall_time=max_wall_time,
        progress=progress,
    )


def _integrate_error_rows(
    engine: str,
    loop: ClosedLoop,
    x0_: NDArray[np.float64],
    c0_: NDArray[np.float64],
    xr0_: NDArray[np.float64],
    *,
    t_final: float,
    rtol: float,
    atol: float,
    method: str,
    t_eval: NDArray[np.float64] | None,
    max_points: int,
    until: float | None,
    max_steps: int | None,
    max_wall_time: float | None,
    progress: bool,
    threads: int = 1,
) -> Outcome:
    N = loop.n_agents
    Lbar = loop.network.expanded_laplacian()
    W0 = to_error(x0_, c0_, xr0_, Lbar, loop.partial)
    err0 = float(np.linalg.norm(x0_ - xr0_, axis=1).max())
    points = record_points(max_points, W0.size)
    s0 = err0 if err0 > 0 else 1.0
    common: dict[str, Any] = {
        "t_final": t_final,
        "rtol": rtol,
        "atol": atol,
        "saturation": loop.saturation,
        "records": t_eval,
        "max_points": points,
        "until": until,
        "max_steps": max_steps,
        "max_wall_time": max_wall_time,
        "progress": progress,
    }
    if engine == "jax":
        out = integrate_jax(loop.design, Lbar, W0, scale=s0, **common)
    else:
        out = integrate_fast(
            loop.design,
            Lbar,
            W0,
            gstart=np.array([0, N], dtype=np.int64),
            scale=np.array([s0]),
            reorder=True,
            method=method,
            rho=stiffness_rate(loop),
            record_states=True,
            threads=threads,
            **common,
        )
    assert out.W is not None
    A = loop.design.agent.A
    z = np.empty((out.t.size, loop.size))
    for r, (tr, Wr) in enumerate(zip(out.t, out.W, strict=True)):
        xr = linalg.expm(A * tr) @ xr0_
        x, xc = from_error(Wr, xr, Lbar, loop.partial)
        z[r] = loop.pack(x, xc, xr)
    return Outcome(
        t=out.t,
        z=z,
        status=out.status,
        message=out.message,
        n_steps=out.n_steps,
        nfev=out.nfev,
        njev=0,
        t_event=None if until is None or np.isnan(out.t_event[0]) else float(out.t_event[0]),
    )
