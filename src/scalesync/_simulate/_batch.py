"""``simulate_batch``: many independent networks in one compiled integration."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import linalg, sparse

from .._design import Design
from .._network import Network
from .._saturation import saturation_levels
from .._validation import as_positive_float, check_option
from ._choices import special_method
from ._coords import from_error, to_error
from ._delay import Delay
from ._initial import draw_entries
from ._model import ClosedLoop
from ._options import (
    RunOptions,
    check_ic_size,
    check_initial_magnitude,
    check_level,
    check_max_points,
    check_rtol,
    check_seed,
    check_t_eval,
    check_until,
    require_run_memory,
)
from ._sampling import Sampling

__all__ = ["Batch", "simulate_batch"]


def _one_by_one(
    design: Design,
    level: Array,
    nets: list[Network],
    laps: list[Any],
    W0: Array,
    gstart: NDArray[np.int64],
    scales: list[float],
    options: RunOptions,
    sampling: Sampling | None,
    delay: Delay | None,
    seeds: list[Any],
) -> tuple[Array, Array, list[Any], Array, Array, NDArray[np.int64]]:
    """Each network through the compiled sampled or delayed loop (one call each), in the
    shape of :meth:`NumbaEngine.run_batch`'s results."""
    from ._engines._numba._engine import NumbaEngine

    engine = NumbaEngine()
    grid = options.t_eval
    assert grid is not None
    B = len(nets)
    final = np.empty_like(W0)
    error = np.full((B, grid.size), np.nan)
    codes, t_end, t_event = [], np.zeros(B), np.full(B, np.nan)
    steps = np.zeros(B, dtype=np.int64)
    for b, net in enumerate(nets):
        loop = ClosedLoop(design, net, saturation=level)
        clocks = None if sampling is None else sampling.resolve(net, seeds[b])
        delays = None if delay is None else delay.resolve(net)
        out = engine.integrate_rows(
            loop, laps[b], W0[gstart[b] : gstart[b + 1]], scale=scales[b],
            options=replace(options, sampling=clocks, delay=delays), record_states=False,
        )  # fmt: skip
        keep = np.isin(out.t, grid)
        error[b, np.searchsorted(grid, out.t[keep])] = out.error[keep]
        final[gstart[b] : gstart[b + 1]] = out.final
        codes.append(out.status)
        t_end[b] = out.t_end
        if out.t_event is not None:
            t_event[b] = out.t_event
        steps[b] = out.n_steps
    return final, error, codes, t_end, t_event, steps


Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Batch:
    """Results of :func:`simulate_batch`: one row per network, the time axis last.

    Attributes
    ----------
    t : ndarray, shape (T,)
        Recorded times, shared by every network.
    sync_error : ndarray, shape (B, T)
        Relative synchronization error ``max_i ||x_i - x_r|| / (value at 0)`` of each
        network at the recorded times.
    t_event : ndarray, shape (B,)
        First time each network's relative error reached ``until`` (NaN: not reached,
        or no ``until``), located on the dense output.
    x0, x_final : list of ndarray, shape (N_b, n)
        Each network's agent states at 0 and at the end.
    xr0, xr_final : ndarray, shape (B, n)
        Each network's exosystem state at 0 and at the end.
    t_end : ndarray, shape (B,)
        Where each network's integration ended (its event, or the horizon).
    statuses : ndarray of str, shape (B,)
        Each network's status, as :attr:`Simulation.status`.
    status, message : str
        Over all networks: ``"synchronized"`` when every one did, ``"finished"`` when all
        reached the horizon or their event, else the first network's failure.
    settings, stats : dict
    """

    t: Array
    sync_error: Array
    t_event: Array
    t_end: Array
    statuses: NDArray[np.str_]
    x0: list[Array] = field(repr=False)
    x_final: list[Array] = field(repr=False)
    xr0: Array = field(repr=False)
    xr_final: Array = field(repr=False)
    status: str = "finished"
    message: str = ""
    settings: dict[str, Any] = field(default_factory=dict, repr=False)
    stats: dict[str, Any] = field(default_factory=dict, repr=False)

    def __len__(self) -> int:
        return int(self.sync_error.shape[0])

    @property
    def success(self) -> bool:
        return self.status in ("finished", "synchronized")

    def to_xarray(self) -> Any:
        """The batch as an ``xarray.Dataset`` with a ``run`` dimension (extra ``xarray``):
        ``sync_error`` (run × time), event and end times, statuses, each network's size,
        and its initial and final states (padded with NaN to the largest network)."""
        from .._xarray import batch_to_xarray

        return batch_to_xarray(self)

    def settling_times(self, tol: float = 1e-3) -> Array:
        """Each network's settling time to relative error ``tol`` (``inf``: not reached).

        The event time where ``tol`` is the ``until`` level, else the last recorded
        crossing, interpolated in log-error as :meth:`Simulation.settling_time`.
        """
        tol = check_level(tol, "tol")
        until = self.settings.get("until")
        out = np.empty(len(self))
        for b, err in enumerate(self.sync_error):
            if until is not None and tol == until and not math.isnan(self.t_event[b]):
                out[b] = self.t_event[b]
                continue
            above = np.nonzero(err > tol)[0]
            if above.size == 0:
                out[b] = 0.0
            elif above[-1] == err.size - 1:
                out[b] = math.inf
            else:
                k = int(above[-1])
                e1, e2 = err[k], err[k + 1]
                s = 1.0 if e2 <= 0 else (math.log(e1 / tol)) / math.log(e1 / e2)
                out[b] = self.t[k] + s * (self.t[k + 1] - self.t[k])
        return out


def simulate_batch(
    design: Design,
    networks: Sequence[Network],
    *,
    t_final: float = 200.0,
    seed: int | np.random.SeedSequence | None = None,
    initial: Sequence[tuple[Array, Array, Array]] | None = None,
    ic_size: Sequence[float] = (1.0, 10.0),
    until: float | None = None,
    rtol: float | None = None,
    atol: float | None = None,
    t_eval: Array | None = None,
    max_points: int = 201,
    saturation: float | Array = 1.0,
    sampling: Sampling | None = None,
    delay: Delay | None = None,
) -> Batch:
    """Simulate ``design`` on many independent networks at once (the compiled engine).

    One compiled call integrates the networks one after the other, each with its own
    Dormand-Prince step sizes (as :func:`simulate` with ``engine="numba"`` would, without
    the per-run Python overhead), so each gets the accuracy it would get alone.

    Parameters
    ----------
    design : Design
    networks : sequence of Network
        Any sizes and structures.
    t_final : float, default 200
        Horizon; with ``until`` each network stops at its event.
    seed : int or SeedSequence, optional
        Network ``b`` draws its initial conditions exactly as
        ``simulate(design, networks[b], seed=SeedSequence(seed).spawn(B)[b])`` does.
    initial : sequence of (x0, xr0, controller0), optional
        Explicit initial conditions, one triple per network (instead of ``seed``).
    ic_size, until, rtol, atol, saturation
        As in :func:`scalesync.simulate` (``rtol`` defaults to 1e-8, 1e-10 with delays;
        ``atol`` defaults from the largest initial entry of all networks).
    t_eval : array_like, optional
        Record times shared by all networks; default ``min(max_points, 201)`` points
        evenly spaced on ``[0, t_final]``.
    sampling : Sampling, optional
        Sampled-data controllers (method ``"ZOH"``, exact, as
        ``simulate(sampling=...)``): each network runs on its own through the compiled
        sampled loop, one call each (its random clocks drawn as ``simulate`` draws them
        from the network's seed).
    delay : Delay, optional
        Input and communication delays (method ``"DDE"``, as ``simulate(delay=...)``;
        with ``sampling``, ``"ZOHD"``), each network on its own in the same way.

    Returns
    -------
    Batch

    Examples
    --------
    >>> import scalesync as ss
    >>> d = ss.design(ss.example(1).agent)
    >>> nets = [ss.networks.random_tree(10, seed=s) for s in range(3)]
    >>> b = ss.simulate_batch(d, nets, t_final=50, seed=0)
    >>> b.sync_error.shape[0], b.success
    (3, True)
    """
    if not isinstance(design, Design):
        raise TypeError(f"`design` must be a scalesync.Design; got {type(design).__name__}")
    nets = list(networks)
    if not nets:
        raise ValueError("`networks` is empty: pass at least one Network")
    for k, net in enumerate(nets):
        if not isinstance(net, Network):
            raise TypeError(
                f"`networks[{k}]` must be a scalesync.Network; got {type(net).__name__}"
            )
    t_final = as_positive_float(t_final, "t_final")
    rtol = check_rtol(rtol) or (1e-10 if delay is not None else 1e-8)
    until = check_until(until)
    t_eval_ = check_t_eval(t_eval, t_final)
    max_points = check_max_points(max_points)
    ic_size = check_ic_size(ic_size)
    seed = check_seed(seed)
    sampling = check_option(sampling, Sampling, "sampling", "ss.Sampling(period=...)")
    delay = check_option(delay, Delay, "delay", "ss.Delay(input=..., communication=...)")
    if delay is not None and callable(delay.history):
        raise ValueError(
            "a callable `delay.history` is one run's past: give it to `simulate`, or use "
            "history='constant' or 'zero' for a batch"
        )
    if sampling is not None and sampling.random and seed is None:
        raise ValueError("the sampling clocks are random: pass `seed=`")
    level = saturation_levels(saturation, design.agent.m)
    n = design.agent.n
    partial = design.coupling == "partial"
    nc = 2 * n if partial else n
    B = len(nets)
    require_run_memory(
        n_agents=sum(net.n_agents for net in nets),
        n_states=3 * n,
        n_records=0,
        n_edges=sum(net.n_edges for net in nets),
        what=f"a batch of {B} networks",
    )
    children: list[Any] = []
    if seed is not None:
        children = (
            seed.spawn(B)
            if isinstance(seed, np.random.SeedSequence)
            else np.random.SeedSequence(seed).spawn(B)
        )
    if initial is None:
        if seed is None:
            raise ValueError("pass `seed=` (an int) or `initial=` (one triple per network)")
        initial = []
        for net, child in zip(nets, children, strict=True):
            rng = np.random.default_rng(child)
            N = net.n_agents
            initial.append(tuple(draw_entries(rng, s, ic_size) for s in ((N, n), (n,), (N, nc))))  # type: ignore[arg-type]
    elif len(initial) != B:
        raise ValueError(f"`initial` has {len(initial)} triples for {B} networks; give one each")
    laps = [net.expanded_laplacian() for net in nets]
    rows, scales, xr0s, x0s = [], [], [], []
    for b, (net, (x0, xr0, c0)) in enumerate(zip(nets, initial, strict=True)):
        N = net.n_agents
        x0 = np.asarray(x0, dtype=np.float64)
        xr0 = np.asarray(xr0, dtype=np.float64)
        c0 = np.asarray(c0, dtype=np.float64)
        for name, arr, shape in (
            ("x0", x0, (N, n)),
            ("xr0", xr0, (n,)),
            ("controller0", c0, (N, nc)),
        ):
            if arr.shape != shape:
                raise ValueError(
                    f"`initial[{b}]`: {name} must have shape {shape}; got {arr.shape}"
                )
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"`initial[{b}]`: {name} has NaN or infinite entries")
            check_initial_magnitude([(f"initial[{b}]: {name}", arr)])
        rows.append(to_error(x0, c0, xr0, laps[b], partial))
        err0 = float(np.linalg.norm(x0 - xr0, axis=1).max())
        scales.append(err0 if err0 > 0 else 1.0)
        xr0s.append(xr0)
        x0s.append(x0)
    W0 = np.vstack(rows)
    sizes = np.array([net.n_agents for net in nets], dtype=np.int64)
    gstart = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    Lbar = sparse.csr_array(sparse.block_diag(laps, format="csr"))
    if atol is None:
        biggest = max(
            float(np.abs(np.concatenate([x.ravel(), np.ravel(r)])).max())
            for x, r in zip(x0s, xr0s, strict=True)
        )
        atol = 1e-3 * rtol * max(1.0, biggest)
    atol = as_positive_float(atol, "atol")
    grid = np.linspace(0.0, t_final, min(max_points, 201)) if t_eval_ is None else t_eval_
    start = time.perf_counter()
    from ._engines._numba._engine import NumbaEngine  # imports Numba: only when it runs

    options = RunOptions(
        t_final=t_final,
        method=special_method("numba", "auto", sampling=sampling, delay=delay)[1]
        if sampling is not None or delay is not None
        else "RK45",
        rtol=rtol,
        atol=atol,
        t_eval=grid,
        until=until,
    )
    if sampling is None and delay is None:
        final, error, codes, t_end, t_event, steps = NumbaEngine().run_batch(
            design, level, Lbar, W0, gstart=gstart, scales=np.asarray(scales), options=options
        )
    else:
        clock_seeds = children if sampling is not None and sampling.random else [None] * B
        final, error, codes, t_end, t_event, steps = _one_by_one(
            design, level, nets, laps, W0, gstart, scales, options, sampling, delay, clock_seeds
        )
    wall = time.perf_counter() - start
    statuses = np.array([c.label for c in codes])
    x_final, xr_final = [], []
    for b in range(B):
        xr = linalg.expm(design.agent.A * t_end[b]) @ xr0s[b]
        block = final[gstart[b] : gstart[b + 1]]
        x_final.append(from_error(block, xr, laps[b], partial)[0])
        xr_final.append(xr)
    bad = np.nonzero(~np.isin(statuses, ("finished", "synchronized")))[0]
    if bad.size:
        status = str(statuses[bad[0]])
        message = f"{bad.size} of {B} networks did not finish (first: network {bad[0]}, {status})"
    elif until is not None and np.all(statuses == "synchronized"):
        status, message = (
            "synchronized",
            f"every network synchronized by t = {t_end.max():.6g}",
        )
    else:
        status = "finished"
        message = f"reached t_final = {t_final:g}"
        if until is not None:
            message += f"; {int(np.sum(statuses == 'synchronized'))} of {B} networks synchronized"
    settings: dict[str, Any] = {
        "engine": "numba",
        "t_final": t_final,
        "method": options.method,
        "rtol": rtol,
        "atol": atol,
        "until": until,
        "seed": None if seed is None else str(seed),
        "ic_size": [float(v) for v in ic_size],
        "saturation": level.tolist(),
    }
    if sampling is not None:
        settings["sampling"] = sampling.settings()
    if delay is not None:
        settings["delay"] = delay.settings()
    return Batch(
        t=grid,
        sync_error=error,
        t_event=t_event,
        t_end=t_end,
        statuses=statuses,
        x0=x0s,
        x_final=x_final,
        xr0=np.array(xr0s),
        xr_final=np.array(xr_final),
        status=status,
        message=message,
        settings=settings,
        stats={
            "n_steps": steps,
            "wall_time": wall,
            "n_networks": B,
            "n_agents": int(gstart[-1]),
        },
    )
