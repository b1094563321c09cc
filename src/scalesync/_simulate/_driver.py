"""The integration loop: SciPy's ``OdeSolver`` stepped by hand.

Stepping by hand (instead of ``solve_ivp``) gives what long saturated runs need: a bounded
record (every accepted step, thinned by halves when it grows past ``max_points``), a
terminal event on the relative synchronization error located on the dense output, a step
budget, a wall-clock budget, detection of NaN and divergence, and a progress bar.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import integrate, optimize

from .._progress import time_bar

__all__ = ["METHODS", "Outcome", "integrate_loop"]

Vector = NDArray[np.float64]

#: SciPy methods available to the reference engine.
METHODS: dict[str, type[integrate.OdeSolver]] = {
    "RK45": integrate.RK45,
    "DOP853": integrate.DOP853,
    "RK23": integrate.RK23,
    "BDF": integrate.BDF,
    "Radau": integrate.Radau,
    "LSODA": integrate.LSODA,
}
IMPLICIT = ("BDF", "Radau", "LSODA")


@dataclass(frozen=True)
class Outcome:
    """Raw result of :func:`integrate_loop`."""

    t: Vector
    z: NDArray[np.float64]  # (T, size)
    status: str  # "finished" | "synchronized" | "failed" | "diverged" | "budget"
    message: str
    n_steps: int
    nfev: int
    njev: int
    t_event: float | None


def integrate_loop(
    fun: Callable[[float, Vector], Vector],
    z0: Vector,
    t_final: float,
    *,
    method: str,
    rtol: float,
    atol: float,
    jac: Callable[[float, Vector], object] | None = None,
    t_eval: Vector | None = None,
    max_points: int = 4000,
    event: Callable[[Vector], float] | None = None,
    event_label: Callable[[float], str] | None = None,
    max_steps: int | None = None,
    max_wall_time: float | None = None,
    divergence: float = 1e12,
    progress: bool = False,
) -> Outcome:
    """Integrate ``z' = fun(t, z)`` from 0 to ``t_final``.

    ``event(z)`` is a scalar that is positive while the run must go on; the run stops
    where it first crosses to ``<= 0``. ``divergence`` stops a run whose state norm
    exceeds ``divergence · (1 + ||z0||)``.
    """
    cls = METHODS[method]
    kwargs: dict[str, object] = {"rtol": rtol, "atol": atol}
    if jac is not None and method in IMPLICIT:
        if method == "LSODA":
            kwargs["jac"] = lambda t, z: jac(t, z).toarray()  # type: ignore[attr-defined]
        else:
            kwargs["jac"] = jac
    solver = cls(fun, 0.0, z0, t_final, **kwargs)
    bound = divergence * (1.0 + float(np.linalg.norm(z0)))
    times: list[float] = [0.0]
    states: list[Vector] = [z0.copy()]
    eval_points = None if t_eval is None else np.asarray(t_eval, dtype=np.float64)
    next_eval = 0
    if eval_points is not None:
        times, states = [], []
        while next_eval < eval_points.size and eval_points[next_eval] <= 0.0:
            times.append(float(eval_points[next_eval]))
            states.append(z0.copy())
            next_eval += 1
    spacing = 0.0  # minimum spacing of recorded steps, doubled at each thinning
    g_old = event(z0) if event is not None else None
    status, message, t_event = "finished", f"reached t_final = {t_final:g}", None
    start = time.perf_counter()
    bar = time_bar(t_final) if progress else None
    n_steps = 0
    try:
        while solver.status == "running":
            t_old = solver.t
            msg = solver.step()
            n_steps += 1
            if solver.status == "failed":
                status, message = "failed", f"solver failed at t = {t_old:.6g}: {msg}"
                break
            z, t_new = solver.y, solver.t
            if not np.all(np.isfinite(z)):
                status, message = (
                    "diverged",
                    f"the state became NaN or infinite near t = {t_new:.6g}",
                )
                break
            if float(np.linalg.norm(z)) > bound:
                status, message = (
                    "diverged",
                    f"the state norm exceeded {bound:.3g} at t = {t_new:.6g}",
                )
                break
            dense = None
            if event is not None:
                g_new = event(z)
                if g_old is not None and g_old > 0 >= g_new:
                    dense = solver.dense_output()
                    t_event = _locate(event, dense, t_old, t_new)
                    z = dense(t_event)
                    t_new = t_event
                    status, message = "synchronized", f"synchronized at t = {t_event:.6g}"
                g_old = g_new
            if eval_points is not None:
                upto = np.searchsorted(eval_points, t_new, side="right")
                if upto > next_eval:
                    dense = dense or solver.dense_output()
                    for s in eval_points[next_eval:upto]:
                        times.append(float(s))
                        states.append(dense(s))
                    next_eval = upto
                if status == "synchronized" and (not times or times[-1] < t_new):
                    times.append(t_new)
                    states.append(z.copy())
            elif (
                t_new - times[-1] >= spacing
                or status == "synchronized"
                or solver.status != "running"
            ):
                times.append(t_new)
                states.append(np.array(z, copy=True))
                if len(times) > max_points:
                    # keep the first and every other point; at least the last stays
                    keep = [*range(0, len(times) - 1, 2), len(times) - 1]
                    times = [times[k] for k in keep]
                    states = [states[k] for k in keep]
                    spacing = 2.0 * max(spacing, float(np.min(np.diff(times))))
            if bar is not None:
                bar.update(t_new - t_old)
                if g_old is not None and event_label is not None and n_steps % 100 == 0:
                    bar.set_postfix_str(event_label(g_old), refresh=False)
            if status == "synchronized":
                break
            if max_steps is not None and n_steps >= max_steps:
                status, message = (
                    "budget",
                    f"step budget of {max_steps} steps exhausted at t = {t_new:.6g}",
                )
                break
            if max_wall_time is not None and time.perf_counter() - start > max_wall_time:
                status = "budget"
                message = f"wall-time budget of {max_wall_time:g} s exhausted at t = {t_new:.6g}"
                break
    finally:
        if bar is not None:
            bar.close()
    return Outcome(
        t=np.asarray(times),
        z=np.asarray(states),
        status=status,
        message=message,
        n_steps=n_steps,
        nfev=int(solver.nfev),
        njev=int(getattr(solver, "njev", 0)),
        t_event=t_event,
    )


def _locate(
    event: Callable[[Vector], float], dense: Callable[[float], Vector], t0: float, t1: float
) -> float:
    """The time in ``[t0, t1]`` where ``event`` crosses zero, on the step's dense output."""
    return float(optimize.brentq(lambda s: event(dense(s)), t0, t1, xtol=1e-10 * max(1.0, t1)))
