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
from .._model import ClosedLoop, region_of
from .._options import RunOptions
from .._outcome import EVENT_TOL, Outcome, Status, divergence_bound, locate, status_message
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


#: ``kinks="auto"`` locates the saturation's switches for loops of at most this many
#: inputs (``N·m``), with the explicit methods.
KINKS_MAX = 2000
#: Fractions of a step at which the inputs' interpolant is sampled for a switch.
_SAMPLES = (0.25, 0.5, 0.75)


class _Switches:
    """Where the loop's inputs switch between saturated and not: the regions they are in
    (:meth:`ClosedLoop.regions`) and the first time in a step that one changes."""

    def __init__(self, loop: ClosedLoop, z0: Vector) -> None:
        self.loop = loop
        self.now = loop.regions(z0)
        n = loop.n
        self._chi = lambda z: loop.unpack(z)[1][:, -n:]

    def _v(self, z: Vector) -> Vector:
        return self.loop.inputs(self._chi(z)) / self.loop.saturation

    def changed(self, solver: integrate.OdeSolver, z_old: Vector, f_old: Vector | None,
                h: float) -> bool:  # fmt: skip
        """Whether an input leaves its region in the step just taken: at its end, or at
        the samples of a cubic Hermite interpolant of the inputs (of the step's dense
        output when the solver keeps no derivative)."""
        z1 = solver.y
        if self._differs(z1):
            return True
        f1 = getattr(solver, "f", None)
        if f_old is None or f1 is None:
            dense = solver.dense_output()
            return any(self._differs(dense(solver.t_old + x * h)) for x in _SAMPLES)
        v0, v1 = self._v(z_old), self._v(z1)
        d0, d1 = h * self._v(f_old), h * self._v(f1)
        for x in _SAMPLES:
            h00, h10 = 2 * x**3 - 3 * x**2 + 1, x**3 - 2 * x**2 + x
            h01, h11 = -2 * x**3 + 3 * x**2, x**3 - x**2
            v = h00 * v0 + h10 * d0 + h01 * v1 + h11 * d1
            if not np.array_equal(region_of(v), self.now):
                return True
        return False

    def _differs(self, z: Vector) -> bool:
        return not np.array_equal(self.loop.regions(z), self.now)

    def first(self, dense: Callable[[float], Vector], t0: float, h: float) -> float | None:
        """The end of a bracket of :data:`EVENT_TOL` of the step around the first switch
        in it (bisection on "some input has left its region" on the dense output); None
        when no sample of the dense output shows one."""
        lo, hi = 0.0, 1.0
        for x in (*_SAMPLES, 1.0):
            if self._differs(dense(t0 + x * h)):
                hi = x
                break
            lo = x
        else:
            return None
        while hi - lo > EVENT_TOL:
            mid = 0.5 * (lo + hi)
            if self._differs(dense(t0 + mid * h)):
                hi = mid
            else:
                lo = mid
        return t0 + hi * h


class ScipyEngine(Engine):
    """SciPy's solvers on the loop's states (:meth:`ClosedLoop.rhs`, with the exact sparse
    Jacobian for the implicit methods).

    Parameters
    ----------
    kinks : {"auto", True, False}
        Locate the instants where an input enters or leaves saturation and restart the
        solver there, so that no step spans a kink of the right-hand side: between them it
        is smooth (:meth:`ClosedLoop.rhs_in`), and the solver's error estimate holds.
        ``"auto"``: for the explicit methods on loops of at most :data:`KINKS_MAX` inputs.
    """

    name = "scipy"

    def __init__(self, *, kinks: bool | str = "auto") -> None:
        if not (isinstance(kinks, bool) or (isinstance(kinks, str) and kinks == "auto")):
            raise ValueError(f"`kinks` must be 'auto', True or False; got {kinks!r}")
        self.kinks = kinks

    def options(self) -> dict[str, Any]:
        return {"kinks": self.kinks}

    def locates_kinks(self, loop: ClosedLoop, method: str) -> bool:
        """Whether a run of ``loop`` with ``method`` locates the saturation's switches."""
        if self.kinks != "auto":
            return bool(self.kinks)
        explicit = method in ("RK45", "DOP853", "RK23")
        return explicit and loop.n_agents * loop.design.agent.m <= KINKS_MAX

    def run(self, loop: ClosedLoop, start: Start, options: RunOptions) -> Outcome:
        o = options
        z0 = loop.pack(start.x0, start.controller0, start.xr0)
        N, n = loop.n_agents, loop.n
        kwargs: dict[str, Any] = {"rtol": o.rtol, "atol": o.atol}
        switches = _Switches(loop, z0) if self.locates_kinks(loop, o.method) else None

        def new_solver(t0: float, y0: Vector, **more: Any) -> integrate.OdeSolver:
            fun, jac = loop.rhs, loop.jacobian
            if switches is not None:
                fun, jac = loop.rhs_in(switches.now), loop.jacobian_in(switches.now)
            if o.method in ("BDF", "Radau"):
                more["jac"] = jac
            elif o.method == "LSODA":
                more["jac"] = lambda t, z: jac(t, z).toarray()
            return SOLVERS[o.method](fun, t0, y0, o.t_final, **kwargs, **more)

        solver = new_solver(0.0, z0)
        n_kinks, nfev, njev = 0, 0, 0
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
                z_old, f_old = solver.y, getattr(solver, "f", None)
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
                if switches is not None and switches.changed(solver, z_old, f_old, t_new - t_old):
                    # the step ends at the first switch, where the solver starts again
                    dense = solver.dense_output()
                    t_kink = switches.first(dense, t_old, t_new - t_old)
                    if t_kink is not None:
                        t_new, z = t_kink, dense(t_kink)
                        switches.now = loop.regions(z)
                        n_kinks += 1
                        nfev += solver.nfev
                        njev += int(getattr(solver, "njev", 0))
                        if o.t_final - t_new > 0:
                            step = min(t_new - t_old, o.t_final - t_new)
                            solver = new_solver(t_new, z, first_step=step)
                if g_old is not None:
                    g_new = gap(z)
                    if g_old > 0 >= g_new:
                        dense = dense or solver.dense_output()  # the step's, if restarted
                        x = locate(_on_step(gap, dense, t_old, t_new - t_old))
                        t_new = t_event = t_old + x * (t_new - t_old)
                        z = dense(t_event)
                        status = Status.SYNCHRONIZED
                    g_old = g_new
                if evals is not None:
                    upto = int(np.searchsorted(evals, t_new, side="right"))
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
            nfev=nfev + int(solver.nfev),
            njev=njev + int(getattr(solver, "njev", 0)),
            t_event=t_event,
            n_kinks=n_kinks if switches is not None else None,
        )
