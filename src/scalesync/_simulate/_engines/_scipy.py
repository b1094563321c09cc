"""The SciPy engine, the reference: SciPy's ``OdeSolver`` stepped by hand on the states.

Stepping by hand (instead of ``solve_ivp``) gives what long saturated runs need: a bounded
record (every accepted step, thinned by halves when it grows past ``max_points``), the
``until`` event located on the dense output, the step and wall-clock budgets, the one
divergence rule and a progress bar.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import integrate

from ..._progress import time_bar
from .._model import ClosedLoop
from .._options import RunOptions
from .._outcome import Outcome, Status, divergence_bound, locate, status_message
from ._base import Engine, Start

__all__ = ["SOLVERS", "ScipyEngine"]

Vector = NDArray[np.float64]

#: SciPy's solver class of each method.
SOLVERS: dict[str, type[integrate.OdeSolver]] = {
    "RK45": integrate.RK45,
    "DOP853": integrate.DOP853,
    "RK23": integrate.RK23,
    "BDF": integrate.BDF,
    "Radau": integrate.Radau,
    "LSODA": integrate.LSODA,
}


def _on_step(
    gap: Callable[[Vector], float], dense: Callable[[float], Vector], t0: float, h: float
) -> Callable[[float], float]:
    """``gap`` at fraction ``x`` of the step from ``t0`` of length ``h``, on its dense output."""
    return lambda x: gap(dense(t0 + x * h))


class ScipyEngine(Engine):
    """SciPy's solvers on the loop's states (:meth:`ClosedLoop.rhs`, with the exact sparse
    Jacobian for the implicit methods)."""

    name = "scipy"

    def run(self, loop: ClosedLoop, start: Start, options: RunOptions) -> Outcome:
        o = options
        z0 = loop.pack(start.x0, start.controller0, start.xr0)
        N, n = loop.n_agents, loop.n
        kwargs: dict[str, Any] = {"rtol": o.rtol, "atol": o.atol}
        if o.method in ("BDF", "Radau"):
            kwargs["jac"] = loop.jacobian
        elif o.method == "LSODA":
            kwargs["jac"] = lambda t, z: loop.jacobian(t, z).toarray()
        solver = SOLVERS[o.method](loop.rhs, 0.0, z0, o.t_final, **kwargs)
        scale, k = start.sync_error, N * n

        def gap(z: Vector) -> float:  # the relative sync error less the level
            x, xr = z[:k].reshape(N, n), z[-n:]
            return float(np.linalg.norm(x - xr, axis=1).max()) / scale - (o.until or 0.0)

        bound = divergence_bound(z0)
        times: list[float] = [0.0]
        states: list[Vector] = [z0.copy()]
        evals = o.t_eval
        next_eval = 0
        if evals is not None:
            times, states = [], []
            while next_eval < evals.size and evals[next_eval] <= 0.0:
                times.append(float(evals[next_eval]))
                states.append(z0.copy())
                next_eval += 1
        spacing = 0.0  # minimum spacing of recorded steps, doubled at each thinning
        g_old = gap(z0) if o.until is not None else None
        status, t_event, detail = Status.FINISHED, None, ""
        start_time = time.perf_counter()
        bar = time_bar(o.t_final) if o.progress else None
        n_steps = 0
        wall = False
        t_new = 0.0
        try:
            while solver.status == "running":
                t_old = solver.t
                msg = solver.step()
                if solver.status == "failed":
                    status, detail, t_new = Status.FAILED, f"{msg} at t = {t_old:.6g}", t_old
                    break
                z, t_new = solver.y, solver.t
                if not (np.abs(z).max() <= bound):  # NaN compares false; the step is not taken
                    status, t_new = Status.DIVERGED, t_old
                    break
                n_steps += 1
                dense = None
                if g_old is not None:
                    g_new = gap(z)
                    if g_old > 0 >= g_new:
                        dense = solver.dense_output()
                        x = locate(_on_step(gap, dense, t_old, t_new - t_old))
                        t_new = t_event = t_old + x * (t_new - t_old)
                        z = dense(t_event)
                        status = Status.SYNCHRONIZED
                    g_old = g_new
                if evals is not None:
                    upto = np.searchsorted(evals, t_new, side="right")
                    if upto > next_eval:
                        dense = dense or solver.dense_output()
                        for s in evals[next_eval:upto]:
                            times.append(float(s))
                            states.append(dense(s))
                        next_eval = upto
                elif t_new - times[-1] >= spacing or solver.status != "running":
                    times.append(t_new)
                    states.append(np.array(z, copy=True))
                    if len(times) > o.max_points:
                        # keep the first and every other point; at least the last stays
                        keep = [*range(0, len(times) - 1, 2), len(times) - 1]
                        times = [times[j] for j in keep]
                        states = [states[j] for j in keep]
                        spacing = 2.0 * max(spacing, float(np.min(np.diff(times))))
                if bar is not None:
                    bar.update(t_new - t_old)
                    if g_old is not None and n_steps % 100 == 0:
                        bar.set_postfix_str(
                            f"rel. error {g_old + (o.until or 0.0):.2e}", refresh=False
                        )
                if status is Status.SYNCHRONIZED:
                    break
                if o.max_steps is not None and n_steps >= o.max_steps:
                    status = Status.BUDGET
                    break
                if o.max_wall_time is not None:
                    if time.perf_counter() - start_time > o.max_wall_time:
                        status, wall = Status.BUDGET, True
                        break
        finally:
            if bar is not None:
                bar.close()
        if status not in (Status.FINISHED, Status.DIVERGED) and (not times or times[-1] < t_new):
            # an event or a budget: the state the run stopped at closes the record
            times.append(t_new)
            states.append(np.array(z if status is Status.SYNCHRONIZED else solver.y))
        message = status_message(
            status, t=t_new, t_final=o.t_final, bound=bound, max_steps=o.max_steps,
            max_wall_time=o.max_wall_time if wall else None, detail=detail,
        )  # fmt: skip
        return Outcome(
            t=np.asarray(times),
            z=np.asarray(states),
            status=status,
            message=message,
            n_steps=n_steps,
            n_rejected=0,
            nfev=int(solver.nfev),
            njev=int(getattr(solver, "njev", 0)),
            t_event=t_event,
        )
