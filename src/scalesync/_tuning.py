"""``tune``: choose the free parameters of a protocol for fast global synchronization.

The paper's theorems hold for every gain in the family its conditions define, on every
network, so the free parameters can be chosen for speed without losing scale-freeness.
The tuner searches only inside the family: every candidate is built by
:func:`scalesync.design` and passes its checks. What is searched, per class:

* double integrator: ``K1 = -a I``, ``K2 = -b I`` (``a, b > 0``);
* mixed: with ``Γ_x`` of the default design, ``P_d = p·P_d⁰`` and
  ``sym(K B̃) = -r·R⁰`` (``p, r > 0``; ``R⁰``, ``P_d⁰`` and the skew part of the default
  design), and ``ρ``. ``r`` is what matters most under saturation: the Lyapunov function
  decreases by ``ρ σ(u)ᵀ(K B̃ + B̃ᵀKᵀ)σ(u)`` while inputs saturate, so a larger ``r``
  shortens the saturated phase — at the price of a faster, stiffer linear loop;
* neutrally stable: ``ρ`` on the default ``P``;
* every class: the coupling gain ``c`` of the χ equation (any constant ``c > 0`` keeps the
  theorems; see :func:`scalesync.design`) and, for partial-state coupling, the observer
  decay.

The objective stands for global behaviour and not for one graph. For each initial-condition
magnitude (default 10 and 100, entries ``±U(M/10, M)``) it takes the geometric mean of the
settling times (relative synchronization error ``tol``) on a small set of training
networks of different families (a cycle, a random tree, a scale-free graph and a forest
with two roots), divided by the same mean for the default design; the objective is the
largest of these ratios. Minimising the worst ratio makes the design faster at every
magnitude, instead of trading small initial conditions against large ones (the gains that
shorten a long saturated phase are not those that finish a short one fastest). A run
that does not settle by the cap counts as twice the cap. The search is Nelder-Mead in the
logarithms of the parameters from the default design; it is deterministic for a given
``seed``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import optimize

from . import _network as networks
from ._agent import Agent
from ._design import Design, design
from ._design._design import DESIGNERS, TUNERS
from ._network import Network
from ._progress import progress_bar
from ._simulate import simulate
from ._simulate._options import check_level, check_progress, check_rtol, check_seed
from ._validation import as_count, as_positive_float

__all__ = ["Tuning", "training_networks", "tune"]


@dataclass(frozen=True)
class Tuning:
    """What :func:`tune` optimised, on what, and what it reached.

    Attributes
    ----------
    objective : str
        The objective, in words.
    parameters, start : dict
        Tuned and initial values of the searched parameters.
    training_networks : tuple of str
        Names of the networks the objective was measured on.
    magnitudes : tuple of float
        Initial-condition magnitudes used.
    tol : float
        Relative synchronization error that defines settling.
    baseline, value : dict
        Geometric-mean settling time per magnitude, at the start and at the end.
    objective_value : float
        The objective at the end: the largest ratio ``value[M] / baseline[M]``.
    evaluations : int
        Objective evaluations spent.
    seed : int
    wall_time : float
        Seconds the tuning took.
    history : tuple
        ``(parameters, objective)`` of every evaluation.
    """

    objective: str
    parameters: dict[str, float]
    start: dict[str, float]
    training_networks: tuple[str, ...]
    magnitudes: tuple[float, ...]
    tol: float
    baseline: dict[float, float]
    value: dict[float, float]
    objective_value: float
    evaluations: int
    seed: int
    wall_time: float
    history: tuple[tuple[dict[str, float], float], ...] = field(repr=False)

    @property
    def speedup(self) -> dict[float, float]:
        """``baseline / value`` per magnitude, on the training set."""
        return {m: self.baseline[m] / self.value[m] for m in self.value}


def training_networks(seed: int = 0) -> list[Network]:
    """The default training set: four small networks of different families."""
    ss = np.random.SeedSequence(seed).spawn(3)
    return [
        networks.paper_network(1),
        networks.random_tree(10, extra_edges=10, seed=ss[0]),
        networks.scale_free(10, m=2, seed=ss[1]),
        networks.forest(12, n_roots=2, extra_edges=6, seed=ss[2]),
    ]


def _names(base: Design) -> tuple[str, ...]:
    partial = ("observer_decay",) if base.coupling == "partial" else ()
    return (*DESIGNERS[base.protocol.kind].tuning_names, "coupling_gain", *partial)


def _candidate(base: Design, values: dict[str, float]) -> Design:
    kwargs: dict[str, Any] = {
        "coupling": base.coupling,
        "kind": base.protocol.kind,
        "coupling_gain": values["coupling_gain"],
    }
    if "observer_decay" in values:
        kwargs["observer_decay"] = values["observer_decay"]
    gains = DESIGNERS[base.protocol.kind].tuning_gains(base, values)
    return design(base.agent, **kwargs, **gains)


def _start(base: Design) -> dict[str, float]:
    values = {"coupling_gain": base.coupling_gain}
    values |= DESIGNERS[base.protocol.kind].tuning_start(base)
    if base.coupling == "partial":
        values["observer_decay"] = 0.5  # the default of design()
    return values


def settling_times(
    d: Design,
    nets: Sequence[Network],
    magnitudes: Sequence[float],
    *,
    seed: int,
    tol: float,
    t_cap: float,
    rtol: float = 1e-6,
    max_wall_time: float | None = None,
) -> list[float]:
    """Settling time of ``d`` on each network and magnitude (``inf`` when not settled)."""
    out = []
    seeds = np.random.SeedSequence(seed).spawn(len(nets) * len(magnitudes))
    k = 0
    for net in nets:
        for M in magnitudes:
            sim = simulate(
                d,
                net,
                t_final=t_cap,
                until=tol,
                seed=seeds[k],
                ic_size=(M / 10.0, M),
                max_points=200,
                rtol=rtol,
                max_wall_time=max_wall_time,
                progress=False,
                error_estimate=False,  # only the settling time counts here
            )
            k += 1
            out.append(float(sim.t[-1]) if sim.status == "synchronized" else math.inf)
    return out


def _geomean(times: list[float], cap: float) -> float:
    return float(np.exp(np.mean([math.log(t if math.isfinite(t) else 2.0 * cap) for t in times])))


def tune(
    agent: Agent,
    *,
    coupling: str | None = None,
    seed: int = 0,
    magnitudes: Sequence[float] = (10.0, 100.0),
    training: Sequence[Network] | None = None,
    evaluations: int = 40,
    tol: float = 1e-3,
    t_cap: float = 1e5,
    rtol: float = 1e-4,
    progress: bool = True,
) -> Design:
    """A design of ``agent``'s protocol tuned for fast synchronization from large states.

    Parameters
    ----------
    agent : Agent
    coupling : {"full", "partial"}, optional
        As in :func:`scalesync.design`.
    seed : int, default 0
        Seeds the training networks and initial conditions: the result is reproducible.
    magnitudes : sequence of float, default (10, 100)
        Initial-condition magnitudes of the objective (entries ``±U(M/10, M)``).
    training : sequence of Network, optional
        Training networks (default: :func:`training_networks`).
    evaluations : int, default 40
        Budget of objective evaluations (each is one simulation per network and magnitude).
    tol : float, default 1e-3
        Relative synchronization error that defines settling.
    t_cap : float, default 1e5
        Horizon of the baseline runs; later candidates are capped at 3× the baseline's
        slowest settling time.
    rtol : float, default 1e-4
        Solver tolerance of the objective's simulations. Settling times from large initial
        conditions change by about 1 % between ``1e-4`` and ``1e-6`` (Example 2: 897 vs
        890), while ``1e-4`` takes half the steps.
    progress : bool, default True
        Show a progress bar over evaluations.

    Returns
    -------
    Design
        The tuned design (it passed every check of :func:`scalesync.design`), with
        :attr:`Design.tuning` saying what was optimised and what it reached.
    """
    start_time = time.perf_counter()
    tol = check_level(tol, "tol")
    progress = check_progress(progress)
    if isinstance(magnitudes, str):
        raise ValueError(f"`magnitudes` must be a list of numbers; got {magnitudes!r}")
    t_cap = as_positive_float(t_cap, "t_cap")
    evaluations = as_count(evaluations, "evaluations")
    try:
        mags_ = [as_positive_float(m, "magnitudes") for m in magnitudes]
    except TypeError as exc:
        raise ValueError(f"`magnitudes` must be a list of numbers; got {magnitudes!r}") from exc
    if not mags_:
        raise ValueError("`magnitudes` is empty: pass at least one, e.g. (10, 100)")
    check_rtol(rtol)
    check_seed(seed)
    given = None if training is None else list(training)
    if given is not None and not given:
        raise ValueError("`training` is empty: pass networks, or leave it out for the default")
    base = design(agent, coupling=coupling)
    nets = given if given is not None else training_networks(seed)
    names = _names(base)
    start = _start(base)
    x0 = np.log([start[n] for n in names])
    history: list[tuple[dict[str, float], float]] = []
    means: list[dict[float, float]] = []
    cap = {"t": float(t_cap)}
    mags = tuple(mags_)
    bar = progress_bar(total=evaluations, desc="tune", unit="eval", enabled=progress)

    def objective(x: np.ndarray) -> float:
        values = {n: float(np.exp(v)) for n, v in zip(names, np.clip(x, -7.0, 7.0), strict=True)}
        try:
            d = _candidate(base, values)
        except ValueError:
            value, per = math.inf, dict.fromkeys(mags, math.inf)
        else:
            times = settling_times(d, nets, mags, seed=seed, tol=tol, t_cap=cap["t"], rtol=rtol)
            # times are ordered network by network, magnitude by magnitude
            per = {m: _geomean(times[k :: len(mags)], cap["t"]) for k, m in enumerate(mags)}
            if not means:
                value = 1.0
                if all(math.isfinite(t) for t in times):
                    cap["t"] = 3.0 * max(times)
            else:
                value = max(per[m] / means[0][m] for m in mags)
        means.append(per)
        history.append((values, value))
        bar.update(1)
        bar.set_postfix_str(f"best {min(h[1] for h in history):.4g}", refresh=False)
        return value

    try:
        objective(x0)
        # a factor 2 per parameter, 10 for r (the default sits far from fast saturated decay)
        steps = np.array([np.log(10.0) if n == "r" else np.log(2.0) for n in names])
        simplex = np.vstack([x0, x0 + np.diag(steps)])
        optimize.minimize(
            objective,
            x0,
            method="Nelder-Mead",
            options={
                "maxfev": max(evaluations - 1, 1),
                "initial_simplex": simplex,
                "xatol": 1e-2,
                "fatol": 1e-3,
            },
        )
    finally:
        bar.close()
    best_index = min(range(len(history)), key=lambda k: history[k][1])
    best_values, best = history[best_index]
    tuned = _candidate(base, best_values)
    info = Tuning(
        objective=(
            f"largest, over initial magnitudes {mags}, ratio of the geometric-mean settling "
            f"time (relative sync error {tol:g}) on {len(nets)} training networks to the "
            "default design's"
        ),
        parameters=best_values,
        start=start,
        training_networks=tuple(net.name for net in nets),
        magnitudes=tuple(float(m) for m in magnitudes),
        tol=tol,
        baseline=means[0],
        value=means[best_index],
        objective_value=best,
        evaluations=len(history),
        seed=seed,
        wall_time=time.perf_counter() - start_time,
        history=tuple(history),
    )
    return dataclasses.replace(tuned, tuning=info)


TUNERS["fast"] = tune
