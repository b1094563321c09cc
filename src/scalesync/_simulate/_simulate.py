"""``simulate``: the networked closed loop from initial conditions to synchronization.

It checks every option, draws the initial states, picks the engine and method (reading the
registry, :mod:`._engines._registry`), fills in the defaults and hands one frozen
:class:`RunOptions` to the engine, whose :class:`Outcome` becomes the :class:`Simulation`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._design import Design
from .._errors import DimensionError
from .._network import Network
from .._saturation import saturation_levels
from .._validation import as_count, as_positive_float, check_option
from ._accuracy import estimate_error
from ._choices import check_method, check_threads, resolve_engine, special_method
from ._choose import choose, warn_if_stiff
from ._delay import Delay
from ._engines._base import Engine, Start
from ._engines._registry import ENGINES
from ._initial import draw_entries
from ._model import ClosedLoop
from ._noise import Noise
from ._options import (
    LARGEST_STATE,
    RunOptions,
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
from ._outcome import Outcome, Status
from ._result import Simulation
from ._sampling import Sampling
from ._switching import Switching

__all__ = ["RECORD_BYTES", "simulate"]

#: The compiled engine keeps recorded trajectories under about this many bytes by
#: recording fewer points (``max_points``) on large networks.
RECORD_BYTES = 256 * 2**20


def record_points(max_points: int, state_size: int) -> int:
    """Records kept without ``t_eval``: at most ``max_points``, and fewer for a large state so
    that the record stays under :data:`RECORD_BYTES`."""
    return max(2, min(max_points, RECORD_BYTES // (8 * max(state_size, 1))))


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


def initial_states(
    loop: ClosedLoop,
    x0: ArrayLike | None,
    xr0: ArrayLike | None,
    controller0: ArrayLike | None,
    *,
    seed: Any,
    ic_size: tuple[float, float],
) -> Start:
    """The initial states given, with the missing ones drawn from ``seed``."""
    N, n, nc = loop.n_agents, loop.n, loop.n_controller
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
    return Start(x0=x0_, controller0=c0_, xr0=xr0_)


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
    engine: str | Engine = "auto",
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
    error_estimate: bool = True,
    sampling: Sampling | None = None,
    noise: Noise | None = None,
    switching: Switching | None = None,
    delay: Delay | None = None,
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
    engine : {"auto", "numba", "scipy", "jax"} or Engine
        A registered engine (:data:`scalesync.ENGINES`) or an instance of one (such as
        ``scalesync.engines.NumbaEngine(values="literal")``). ``"numba"``: compiled for
        this system, in error coordinates (see docs/simulation.md); ``"scipy"``: SciPy's
        ODE solvers, the reference; ``"jax"``: Dormand-Prince in error coordinates with JAX,
        on a GPU when JAX has one (extra ``gpu``; records at ``t_eval`` or at
        ``max_points`` evenly spaced times); ``"auto"`` (default): ``"numba"``, or
        ``"scipy"`` for a method only it has and for a loop of at most 200 states, not
        stiff, whose compiled kernel is not cached yet (DOP853, instead of compiling for
        10-15 s). ``sim.settings["choice"]`` says why.
    method : str, default "auto"
        ``"MR"`` (``"numba"``: multirate Dormand-Prince, global steps on the linear network
        part and each agent's saturated part on its own steps), ``"EMR"`` (``"numba"``:
        exponential multirate, the linear network part advanced exactly, for stiff small
        and medium networks), ``"RK45"`` (both engines), ``"RKC"`` (``"numba"``:
        Runge-Kutta-Chebyshev, for stiff networks; ``"jax"`` has RK45 only), ``"DOP853"``,
        ``"RK23"``, ``"BDF"``, ``"Radau"``, ``"LSODA"`` (``"scipy"``) or ``"auto"``: MR
        (compiled engine; RK45 at ``rtol >= 1e-3`` unless the agent loop is stiff; EMR when
        the network part's rate passes 50 and it fits: at most 1,500 network states, or
        undirected with at most 1,000 agents; else RKC when the rate passes 700) or, with
        SciPy's engine, RK45 (BDF with the exact sparse Jacobian for a stiff loop of up to
        20,000 states). ``"ZOH"`` and ``"DDE"`` (``"numba"``) run only sampled-data loops
        (``sampling=``) and loops with delays (``delay=``), and ``"auto"`` picks them there.
    rtol, atol : float
        Solver tolerances; ``rtol`` defaults to ``1e-8`` with the compiled engine (with
        the multirate methods the global error at the horizon is then at most 1e-6 of the
        initial synchronization error on random models of every class under saturation:
        it locates every switch of the saturation, see docs/simulation.md, "Accuracy")
        and to ``1e-6`` with SciPy's (``1e-8`` with JAX); ``atol`` defaults to
        ``1e-3 · rtol · max(1, max |z0|)``. The global error scales with them;
        ``sim.accuracy`` estimates it.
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
    error_estimate : bool, default True
        Estimate the run's global error (``sim.accuracy``): the same run again at ten
        times the tolerances, about 0.6 of its cost (see docs/simulation.md, "Accuracy").
        Sampled-data runs are exact to rounding and have none (``sim.accuracy`` is 0).
    sampling : Sampling, optional
        Run each agent's controller on a digital clock with a zero-order hold (its exact
        discretization, :meth:`scalesync.Controller.discretize`), simulated exactly
        (method ``"ZOH"``); the recorded controller states hold between samples. Random
        clocks (``offsets="random"``, jitter) are drawn from ``seed``, apart from the
        initial states. See docs/deployment.md.
    noise : Noise, optional
        Gaussian measurement noise on each sample of each agent's ``ζ̄``, and process
        noise (an input disturbance held between samples), drawn from ``seed`` (needs
        ``sampling``); ``sim.noise_band()`` measures the band the error enters and stays
        in.
    switching : Switching, optional
        The graphs the agents read over time (periodic or at given times) and random link
        failures at each sample (needs ``sampling``); ``network`` supplies the agents and
        the root set. ``sim.settings["switching"]`` says which graphs satisfy Definition 1
        and whether their union does.
    delay : Delay, optional
        Constant input and communication delays, uniform, per agent or per edge (method
        ``"DDE"``: Dormand-Prince by the method of steps on a history buffer; a step
        past the smallest delay reads its own interpolant, iterated); before ``t = 0``
        the delayed terms read the delay's ``history`` (by default every state holds its
        initial value). With ``sampling`` too, the delays act on the sampled signals
        (method ``"ZOHD"``, exact): each input reaches its plant ``τ_i`` after its
        sample, and each sample reads its links as they were ``τ_ij`` before it (history
        ``"constant"`` or ``"zero"``). See docs/deployment.md.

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
    engine_name, instance = resolve_engine(engine)
    check_method(engine_name, method)
    t_final = as_positive_float(t_final, "t_final")
    rtol = check_rtol(rtol)
    until = check_until(until)
    if max_steps is not None:
        max_steps = as_count(max_steps, "max_steps")
    if max_wall_time is not None:
        max_wall_time = as_positive_float(max_wall_time, "max_wall_time")
    threads = check_threads(threads)
    t_eval_ = check_t_eval(t_eval, t_final)
    max_points = check_max_points(max_points)
    ic_size = check_ic_size(ic_size)
    seed = check_seed(seed)
    progress = check_progress(progress)
    if not isinstance(error_estimate, bool | np.bool_):
        raise TypeError(f"`error_estimate` must be True or False; got {error_estimate!r}")
    sampling = check_option(sampling, Sampling, "sampling", "ss.Sampling(period=...)")
    noise = check_option(noise, Noise, "noise", "ss.Noise(measurement=...)")
    switching = check_option(
        switching, Switching, "switching", "ss.Switching([net_a, net_b], dwell=...)"
    )
    if sampling is None and (noise is not None or switching is not None):
        what = "`noise`" if noise is not None else "`switching`"
        raise ValueError(
            f"{what} acts at the agents' samples: pass sampling=ss.Sampling(period=...) too"
        )
    delay = check_option(delay, Delay, "delay", "ss.Delay(input=..., communication=...)")
    engine_name, method, sampled_why = special_method(
        engine_name, method, sampling=sampling, delay=delay
    )
    loop = ClosedLoop(design, network, saturation=saturation_levels(saturation, design.agent.m))
    N, n, nc = loop.n_agents, loop.n, loop.n_controller
    require_run_memory(
        n_agents=N,
        n_states=n + nc + 2 * design.agent.m,
        n_records=record_points(max_points, N * (n + nc)) if t_eval_ is None else t_eval_.size,
        n_edges=network.n_edges,
        what=f"simulating {N} agents",
    )
    clocks = (
        None
        if sampling is None
        else sampling.resolve(network, seed, noise=noise, switching=switching)
    )
    start = initial_states(loop, x0, xr0, controller0, seed=seed, ic_size=ic_size)
    delays = None if delay is None else delay.resolve(network, start, design.agent.A)
    requested = method
    engine_name, method, why, default_rtol = choose(
        loop, engine_name, method, rtol, threads=threads
    )
    info = ENGINES[engine_name].methods[method]
    if threads > 1 and not info.threads:
        threaded = [
            f"{e}: {m}" for e in ENGINES for m, i in ENGINES[e].methods.items() if i.threads
        ]
        raise ValueError(
            f"`threads` applies to the compiled engine; this run uses engine {engine_name!r} "
            f"(method {method!r}), which runs on one thread: leave threads=1, or pick a method "
            f"that has threads ({', '.join(threaded)})"
        )
    if sampled_why:
        why = sampled_why
    if requested == "auto" and not sampled_why:
        warn_if_stiff(loop, engine_name, method)
    if rtol is None:
        rtol = default_rtol
    z0 = loop.pack(start.x0, start.controller0, start.xr0)
    if atol is None:
        atol = 1e-3 * rtol * max(1.0, float(np.abs(z0).max()))
    atol = as_positive_float(atol, "atol")
    options = RunOptions(
        t_final=t_final,
        method=method,
        rtol=rtol,
        atol=atol,
        t_eval=t_eval_,
        max_points=max_points
        if engine_name == "scipy"
        else record_points(max_points, N * (n + nc)),
        until=until,
        max_steps=max_steps,
        max_wall_time=max_wall_time,
        threads=threads,
        progress=progress,
        sampling=clocks,
        delay=delays,
    )
    runner = instance if instance is not None else ENGINES[engine_name].engine()
    runner.require()
    began = time.perf_counter()
    out = runner.run(loop, start, options)
    wall = time.perf_counter() - began
    chosen = {"engine": engine_name, "why": why, "options": runner.options()}
    extra: dict[str, Any] = {}
    if delay is not None:
        chosen["delay"] = delay.settings()
    if sampling is not None:
        chosen["sampling"] = sampling.settings()
        if noise is not None:
            chosen["noise"] = noise.settings()
        if switching is not None:
            chosen["switching"] = switching.settings() | switching.report(network)
        if error_estimate:  # exact: a discrete map and matrix exponentials
            extra["accuracy"], extra["estimate_time"] = 0.0, 0.0
    elif error_estimate:
        began = time.perf_counter()
        extra["accuracy"] = estimate_error(runner, loop, start, options, out)
        extra["estimate_time"] = time.perf_counter() - began
    return _result(loop, out, options, chosen, seed, ic_size, wall, extra)


def _result(
    loop: ClosedLoop,
    out: Outcome,
    o: RunOptions,
    chosen: dict[str, Any],
    seed: Any,
    ic_size: tuple[float, float],
    wall: float,
    extra: dict[str, Any],
) -> Simulation:
    """The :class:`Simulation` of an engine's outcome."""
    n = loop.n
    x, xc, xr = loop.unpack(out.z.T)
    x = np.moveaxis(x, -1, 0)
    xc = np.moveaxis(xc, -1, 0)
    xr = np.moveaxis(xr, -1, 0)
    u = loop.inputs(xc[:, :, -n:])
    status, message = out.status, out.message
    if status.success and not (
        np.isfinite(x).all() and np.abs(x).max(initial=0.0) < LARGEST_STATE * 1e4
    ):
        status = Status.DIVERGED
        message = "overflow: a state or the synchronization error passed the float64 range"
    settings: dict[str, Any] = {
        "engine": chosen["engine"],
        "t_final": o.t_final,
        "method": o.method,
        "rtol": o.rtol,
        "atol": o.atol,
        "until": o.until,
        "seed": None if seed is None else str(seed),
        "ic_size": [float(v) for v in ic_size],
        "saturation": loop.saturation.tolist(),
        "max_steps": o.max_steps,
        "max_wall_time": o.max_wall_time,
        "threads": o.threads,
        "choice": chosen["why"],
        "engine_options": chosen["options"],
    }
    for key in ("sampling", "noise", "switching", "delay"):
        if key in chosen:
            settings[key] = chosen[key]
    unreached = chosen.get("switching", {}).get("union", [])
    if unreached and status is not Status.DIVERGED:
        shown = ", ".join(str(k) for k in unreached[:10])
        message += (
            f"; agent(s) {shown}{' ...' if len(unreached) > 10 else ''} are never reached from "
            "the root set by the schedule's networks (nor by their union), so they cannot "
            "synchronize"
        )
    return Simulation(
        t=out.t,
        x=x,
        xr=xr,
        controller=xc,
        u=u,
        sat_u=np.clip(u, -loop.saturation, loop.saturation),
        design=loop.design,
        network=loop.network,
        settings=settings,
        status=status.label,
        message=message,
        stats={"n_steps": out.n_steps, "nfev": out.nfev, "njev": out.njev, "wall_time": wall}
        | ({} if out.n_kinks is None else {"n_kinks": out.n_kinks})
        | extra,
    )
