"""``margin``: how far a deployment imperfection can go before synchronization is lost.

For each network family and size, :func:`margin` finds by bisection the largest value of
a parameter (the sampling period, a link's failure probability, a delay) at which
*every* run synchronizes, and says what happens just past it. A protocol whose margin
stays flat as ``N`` grows tolerates that imperfection scale-free: the empirical
counterpart of the paper's claim that the gains depend on the agent alone.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import numpy as np

from ._design import Design
from ._linear_delay import smallest_linear_delay_margin
from ._linear_margin import smallest_linear_margin
from ._margin_result import Margin, MarginRow
from ._margin_store import RunStore, identity
from ._validation import as_count, as_positive_float

__all__ = ["PARAMETERS", "Margin", "MarginRow", "margin"]

#: The parameters :func:`margin` searches, with what each means.
PARAMETERS: dict[str, str] = {
    "sampling_period": "the period of every agent's digital clock (zero-order hold)",
    "link_failure": "the probability that a link is down at a sample (with `sampling`)",
    "input_delay": "every agent's input delay (of sampled controllers with `sampling`)",
    "communication_delay": "every link's delay (of sampled controllers with `sampling`)",
}
#: Each parameter's search limits (floor, ceiling) when not given.
_LIMITS: dict[str, tuple[float, float]] = {
    "sampling_period": (1e-4, 100.0),
    "link_failure": (1e-3, 0.99),
    "input_delay": (1e-4, 100.0),
    "communication_delay": (1e-4, 100.0),
}
#: A run synchronizes when its relative error reaches this within its horizon.
LEVEL = 1e-3
#: The horizon of a run is this many times the continuous loop's time to reach LEVEL.
HORIZON = 10.0


def _outcome(sim: Any) -> str:
    """``""`` for a run that synchronized, else what it did instead."""
    if sim.status == "synchronized":
        return ""
    if sim.status == "diverged":
        return "diverged"
    err = sim.sync_error() / max(sim.sync_error()[0], 1e-300)
    t = sim.t
    late = err[t >= 0.9 * t[-1]]
    middle = err[(t >= 0.4 * t[-1]) & (t <= 0.5 * t[-1])]
    if late.size and middle.size and late.max() < 0.5 * middle.min():
        return "stalls"
    return "oscillates"


def _search(
    fails: Callable[[float], str],
    start: float,
    *,
    floor: float,
    ceiling: float,
    rtol: float,
    upper: float = math.inf,
) -> tuple[float, float, str]:
    """The bracket ``[lo, hi)`` of the largest value at which ``fails`` returns ``""``:
    from ``start``, halved or doubled to a bracket within ``[floor, ceiling]``, then
    bisected geometrically to ``hi / lo <= 1 + rtol``; with what ``fails(hi)`` said.
    ``upper``: the value tried first above a ``start`` that synchronizes (a guess at
    where it fails), before doubling on from it."""
    lo, hi, beyond = math.nan, math.inf, ""
    value = start
    what = fails(value)
    if what:
        hi, beyond = value, what
        while value > floor:
            value = max(value / 2.0, floor)
            what = fails(value)
            if not what:
                lo = value
                break
            hi, beyond = value, what
    else:
        lo = value
        while value < ceiling:
            value = min(upper if upper > value else value * 2.0, ceiling)
            what = fails(value)
            if what:
                hi, beyond = value, what
                break
            lo = value
    while np.isfinite(lo) and np.isfinite(hi) and hi / lo > 1.0 + rtol:
        mid = math.sqrt(lo * hi)
        what = fails(mid)
        if what:
            hi, beyond = mid, what
        else:
            lo = mid
    return lo, hi, beyond


def _failure(
    design: Design,
    cases: list[Any],
    value: float,
    *,
    parameter: str,
    sampling: Any,
    ic_size: Sequence[float],
    count: list[int],
    options: dict[str, Any],
    store: RunStore | None,
    where: tuple[int, str, int],
    order: list[int],
) -> str:
    """``""`` when every case synchronizes with ``parameter`` at ``value``, else what the
    first one that did not did instead; ``count[0]`` counts the runs (those read back
    from ``store`` too). ``where``: the family's index and name, and the size. The cases
    run in ``order``, and one that fails moves to its front: near the margin the same
    network tends to fail again, and then a failing value costs one run."""
    from ._simulate import Delay, Sampling, Switching, simulate

    clocks, switching, delay = None, None, None
    if parameter == "sampling_period":
        clocks = Sampling(period=value)
    elif parameter == "link_failure":
        clocks, switching = sampling, Switching(link_failure=value)
    elif parameter == "input_delay":
        clocks, delay = sampling, Delay(input=value)
    else:
        clocks, delay = sampling, Delay(communication=value)
    for s in list(order):
        net, run_seed, horizon = cases[s]
        count[0] += 1
        what = None if store is None else store.get(*where, s, value)
        if what is None:
            sim = simulate(design, net, t_final=horizon, seed=run_seed, until=LEVEL,
                           ic_size=ic_size, progress=False, error_estimate=False,
                           sampling=clocks, switching=switching, delay=delay,
                           **options)  # fmt: skip
            what = _outcome(sim)
            if store is not None:
                store.put(*where, s, value, what)
        if what:
            order.remove(s)
            order.insert(0, s)
            return what
    return ""


def search_network(
    family: str, n_agents: int, seed: int, where: tuple[int, int], params: dict[str, Any]
) -> tuple[Any, int]:
    """The network and the initial-state seed of one run of a search with ``seed``:
    ``where`` is the family's index among the searched families and the run's seed."""
    from ._campaign._families import FAMILIES

    root = np.random.SeedSequence(seed, spawn_key=(where[0], n_agents, where[1]))
    net_seed, ic_seed = root.spawn(2)
    net = FAMILIES[family].build(n_agents, net_seed, params)
    return net, int(ic_seed.generate_state(1)[0])


def _linear_bound(design: Design, nets: list[Any], parameter: str, sampling: Any) -> float:
    """The smallest linear-regime margin of ``nets`` for ``parameter``: the sampling
    period's, or a continuous loop's delay (``nan`` for a link failure, for sampled
    controllers' delays, and where a network's cycles join too many agents)."""
    if parameter == "sampling_period":
        return smallest_linear_margin(design, nets)
    if parameter.endswith("_delay") and sampling is None:
        return smallest_linear_delay_margin(design, nets, parameter.removesuffix("_delay"))
    return math.nan


def _start(start: Any, floor: float, ceiling: float) -> tuple[float, float]:
    """``margin``'s ``start`` as (where the search starts, the value tried first above it:
    ``inf`` for none), each within ``[floor, ceiling]``."""
    if isinstance(start, (tuple, list, np.ndarray)):
        if len(start) != 2:
            raise ValueError(f"`start` as a bracket is a pair (lo, hi); got {len(start)} values")
        lo = as_positive_float(start[0], "start[0]")
        hi = as_positive_float(start[1], "start[1]")
        if not lo < hi:
            raise ValueError(
                f"`start` = ({lo:g}, {hi:g}) is a bracket (lo, hi) with lo < hi: "
                "lo where runs synchronize, hi where they fail"
            )
        return min(max(lo, floor), ceiling), min(max(hi, floor), ceiling)
    return min(max(as_positive_float(start, "start"), floor), ceiling), math.inf


def margin(
    design: Design,
    parameter: str,
    *,
    families: Sequence[str] = ("random_tree", "scale_free"),
    sizes: Sequence[int] = (10, 100, 1000),
    seeds: int = 3,
    seed: int = 0,
    rtol: float = 0.02,
    start: float | tuple[float, float] | None = None,
    floor: float | None = None,
    ceiling: float | None = None,
    sampling: Any = None,
    horizon: float = HORIZON,
    options: dict[str, Any] | None = None,
    ic_size: Sequence[float] = (1.0, 10.0),
    family_params: dict[str, dict[str, Any]] | None = None,
    store: str | os.PathLike[str] | None = None,
    progress: bool = True,
) -> Margin:
    """The largest value of ``parameter`` at which every run synchronizes, per family and N.

    For each family and size, ``seeds`` networks and initial states are drawn; each run
    synchronizes when its relative error reaches 1e-3 within ten times the time its
    continuous loop takes to (``horizon``). The value is bracketed (from ``start``,
    doubling or halving)
    and bisected geometrically until the bracket's ratio is below ``1 + rtol``.

    Parameters
    ----------
    design : Design
    parameter : {"sampling_period", "link_failure", "input_delay", "communication_delay"}
        What to search (see :data:`PARAMETERS`). ``"link_failure"``: the probability that
        each link is down at each sample, with the clocks of ``sampling``; the delays:
        the same delay on every agent's input, or on every link (of sampled-data
        controllers when ``sampling`` is given, else of the continuous ones).
    families : sequence of str
        Network families (:data:`scalesync.campaigns.FAMILIES`).
    sizes : sequence of int
        Numbers of agents.
    seeds : int, default 3
        Networks and initial states per family and size.
    seed : int, default 0
        Root of every network's and run's seed.
    rtol : float, default 0.02
        Relative width of the final bracket.
    start : float or (float, float), optional
        Where the bracketing starts (default for the period: the linear-regime loop's
        fastest time scale, ``1 / max(1, max |λ(A + B·feedback)|)``; for link failures 0.1
        and for the delays as for the period). A pair ``(lo, hi)`` is a bracket to try
        first, e.g. a smaller network's margin and the value that failed there: ``lo``
        is run, then (where it synchronizes) ``hi``, and the search goes on doubling from
        ``hi`` or halving from ``lo`` where the guess was wrong. A good guess saves the
        runs of the bracketing, which near a margin are the longest.
    floor, ceiling : float, optional
        Limits of the search (defaults: ``1e-4`` and ``100`` for the period, ``1e-3`` and
        ``0.99`` for link failures): a margin below ``floor`` is reported as ``nan``, one
        at ``ceiling`` as ``ceiling`` with ``failing = inf``.
    sampling : Sampling, optional
        The clocks of a ``"link_failure"`` search (required there), or of a delay search
        on sampled-data controllers; not with ``"sampling_period"``.
    horizon : float, default 10
        A run synchronizes when it reaches 1e-3 within this many times the time its
        continuous loop takes to (near a margin convergence slows down).
    options : dict, optional
        More keywords of :func:`scalesync.simulate` for every searched run (not the
        continuous reference), e.g. ``{"rtol": 1e-6}`` to search delays faster.
    ic_size : (float, float)
        Size range of the drawn initial entries (as :func:`scalesync.simulate`'s).
    family_params : dict, optional
        Parameters per family (as in a campaign's ``[families]`` table).
    store : path, optional
        A file (JSON lines) that keeps each run's verdict as it finishes. Searching
        again with the same settings reads them back instead of simulating, so a search
        that was stopped or died resumes where it was (``rtol``, ``start``, ``floor`` and
        ``ceiling`` may differ: they choose values, not verdicts). Other searches' lines
        in the file are kept and ignored.
    progress : bool, default True
        Print one line per family and size.

    Returns
    -------
    Margin

    Raises
    ------
    ValueError
        For an unknown parameter or family, or a bad size, count or tolerance.
    """
    from ._campaign._families import FAMILIES
    from ._simulate import simulate

    if not isinstance(design, Design):
        raise TypeError(f"`design` must be a scalesync.Design; got {type(design).__name__}")
    if parameter not in PARAMETERS:
        raise ValueError(f"unknown parameter {parameter!r}; `margin` searches {list(PARAMETERS)}")
    if isinstance(families, str):
        families = [families]
    for fam in families:
        if fam not in FAMILIES:
            raise ValueError(f"unknown family {fam!r}; choose from {sorted(FAMILIES)}")
    sizes_ = [as_count(s, "sizes", 2) for s in sizes]
    if not sizes_:
        raise ValueError("`sizes` is empty: give at least one number of agents")
    seeds = as_count(seeds, "seeds")
    horizon = as_positive_float(horizon, "horizon")
    rtol = as_positive_float(rtol, "rtol")
    floor = as_positive_float(_LIMITS[parameter][0] if floor is None else floor, "floor")
    ceiling = as_positive_float(_LIMITS[parameter][1] if ceiling is None else ceiling, "ceiling")
    if parameter == "link_failure":
        from ._simulate import Sampling

        if not isinstance(sampling, Sampling):
            raise ValueError(
                "parameter 'link_failure' acts at the agents' samples: pass "
                "sampling=ss.Sampling(period=...)"
            )
        if ceiling >= 1.0:
            raise ValueError(
                f"`ceiling` is a probability for 'link_failure': below 1; got {ceiling}"
            )
    if parameter == "sampling_period" and sampling is not None:
        raise ValueError("parameter 'sampling_period' sets the clocks itself: drop `sampling`")
    if floor >= ceiling:
        raise ValueError(f"`floor` ({floor:g}) must be below `ceiling` ({ceiling:g})")
    params = dict(family_params or {})
    extra = dict(options or {})
    clash = {"t_final", "seed", "until", "ic_size", "sampling", "switching", "delay"} & set(extra)
    if clash:
        raise ValueError(f"`options` may not set {sorted(clash)}: margin sets those itself")
    if start is None and parameter == "link_failure":
        start = 0.1
    elif start is None:
        fastest = float(np.abs(design.linear_loop_eigenvalues).max())
        start = 1.0 / max(1.0, fastest)
    start, upper = _start(start, floor, ceiling)
    runs = None
    if store is not None:
        search = identity(design, parameter=parameter, seed=seed, horizon=horizon,
                          ic_size=list(ic_size), options=extra, sampling=sampling,
                          family_params=params, level=LEVEL)  # fmt: skip
        runs = RunStore(store, search)
    began = time.perf_counter()
    rows = []
    for f_index, fam in enumerate(families):
        for N in sizes_:
            cases = []
            for s in range(seeds):
                net, run_seed = search_network(fam, N, seed, (f_index, s), params.get(fam, {}))
                cont = simulate(design, net, t_final=1e6, seed=run_seed, until=LEVEL,
                                ic_size=ic_size, progress=False, error_estimate=False)  # fmt: skip
                cases.append((net, run_seed, horizon * float(cont.t[-1])))
            count = [0]
            fails = partial(_failure, design, cases, parameter=parameter, sampling=sampling,
                            ic_size=ic_size, count=count, options=extra, store=runs,
                            where=(f_index, fam, N), order=list(range(seeds)))  # fmt: skip
            lo, hi, beyond = _search(fails, start, floor=floor, ceiling=ceiling, rtol=rtol,
                                     upper=upper)  # fmt: skip
            degree = max(float(c[0].expanded_laplacian().diagonal().max()) for c in cases)
            linear = _linear_bound(design, [c[0] for c in cases], parameter, sampling)
            row = MarginRow(fam, N, lo, hi, beyond, tuple(c[2] for c in cases), count[0],
                            degree, linear)  # fmt: skip
            rows.append(row)
            if progress:
                past = beyond or "-"
                print(f"{fam} N={N}: {parameter} margin {lo:.4g} (fails at {hi:.4g}: {past}), "
                      f"{count[0]} runs")  # fmt: skip
    return Margin(
        parameter=parameter,
        rows=tuple(rows),
        settings={
            "seeds": seeds,
            "seed": seed,
            "rtol": rtol,
            "level": LEVEL,
            "horizon": horizon,
            "ic_size": list(ic_size),
            "start": start if math.isinf(upper) else [start, upper],
            "options": extra,
        },
        wall_time=time.perf_counter() - began,
    )
