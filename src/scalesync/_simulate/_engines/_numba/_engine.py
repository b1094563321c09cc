"""The compiled engine: the host side that drives a kernel module (see :mod:`._cache`).

It turns the loop into error-coordinate rows, gets the kernel of the system and method,
lets the method allocate its arrays, and calls the shared step loop in slices of about a
quarter of a second, between which it shows progress and checks the budgets.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import integrate, sparse

from ...._design import Design
from ...._progress import time_bar
from ..._choose import stiffness_rate
from ..._coords import rows_to_states, to_error
from ..._model import ClosedLoop
from ..._options import RunOptions
from ..._outcome import Outcome, Status, divergence_bound, status_message
from .._base import Engine, Start
from ._cache import compiled_method, kernel_for
from ._codegen import VALUES
from ._loop import (
    ADAPTIVE,
    ATOL,
    BIG,
    BOUND,
    CONTROLS,
    FIELDS,
    LEVEL,
    MAX_STEPS,
    N_ACC,
    N_REJ,
    RTOL,
    SCALE,
    T_FINAL,
    H,
    T,
)
from ._method import CSR, Setup
from ._python import python_kernel

__all__ = ["NumbaEngine", "RowsOutcome"]

Array = NDArray[np.float64]

#: What the host's loop returns when the wall-time budget stopped the run.
_WALL_TIME = -2
#: Networks from this size on are renumbered for memory locality (reverse Cuthill-McKee).
REORDER_MIN = 200_000


@dataclass(frozen=True, eq=False)
class RowsOutcome:
    """A run in error coordinates: recorded times, rows (or None) and relative errors."""

    t: Array
    rows: Array | None  # (T, N, S)
    error: Array  # (T,)
    final: Array  # (N, S)
    t_end: float
    t_event: float | None
    status: Status
    message: str
    n_steps: int
    n_rejected: int
    nfev: int
    n_kinks: int | None = None


@contextmanager
def numba_threads(threads: int) -> Iterator[None]:
    """Run the block with Numba's parallel kernels on ``threads`` threads; the number
    before is restored however the block ends. Numba keeps this number per calling
    thread, so runs in other threads are not disturbed."""
    if threads <= 1:
        yield
        return
    import numba

    before = int(numba.get_num_threads())
    numba.set_num_threads(threads)
    try:
        yield
    finally:
        numba.set_num_threads(before)


def locality_order(Lbar: sparse.csr_array) -> NDArray[np.int64]:
    """Reverse Cuthill-McKee on the symmetrised graph: in-neighbours close in memory.

    Every stage gathers each agent's in-neighbours' values; on a large network these
    scattered reads miss the caches, and this order makes one derivative pass 10-17 %
    faster on the benchmark's random graphs (breadth-first order from the roots never did
    better). It is a function of the graph alone, so a run is repeatable bit for bit; it
    changes only the order of floating-point sums.
    """
    from scipy.sparse import csgraph

    csr = sparse.csr_array(Lbar)
    sym = sparse.csr_array(csr + csr.T)  # off-diagonal entries are all <= 0: no cancelling
    return csgraph.reverse_cuthill_mckee(sym, symmetric_mode=True).astype(np.int64)


def _csr(Lbar: sparse.csr_array, perm: NDArray[np.int64] | None) -> CSR:
    out = sparse.csr_array(Lbar if perm is None else sparse.csr_array(Lbar)[perm][:, perm])
    out.sort_indices()
    return CSR(out.indptr.astype(np.int64), out.indices.astype(np.int64), out.data.astype(float))


class NumbaEngine(Engine):
    """The compiled engine.

    Parameters
    ----------
    values : {"runtime", "literal"}, default "runtime"
        How the system's numbers enter the kernel: passed at run time (one compilation
        serves every gain of one agent) or compiled in as literals.
    jit : bool, default True
        False runs the same kernel code as plain Python, from the package's own modules
        (for a debugger, and for coverage of the kernel code): the same arithmetic,
        hundreds of times slower, so for a few agents and short horizons.
    """

    name = "numba"

    def __init__(self, *, values: str = "runtime", jit: bool = True) -> None:
        if values not in VALUES:
            raise ValueError(f"`values` must be one of {VALUES}, got {values!r}")
        if not isinstance(jit, bool):
            raise TypeError(f"`jit` must be True or False; got {jit!r}")
        self.values = values
        self.jit = jit

    def options(self) -> dict[str, Any]:
        return {"values": self.values, "jit": self.jit}

    def _kernel(self, design: Design, saturation: Array, method: Any, parallel: bool) -> Any:
        if not self.jit:
            return python_kernel(design, saturation, method, values=self.values)
        return kernel_for(design, saturation, method, values=self.values, parallel=parallel)

    def run(self, loop: ClosedLoop, start: Start, options: RunOptions) -> Outcome:
        Lbar = loop.network.expanded_laplacian()
        W0 = to_error(start.x0, start.controller0, start.xr0, Lbar, loop.partial)
        out = self.integrate_rows(
            loop, Lbar, W0, scale=start.sync_error, options=options, rho=stiffness_rate(loop)
        )
        assert out.rows is not None
        return Outcome(
            t=out.t,
            z=rows_to_states(loop, Lbar, out.t, out.rows, start.xr0),
            status=out.status,
            message=out.message,
            n_steps=out.n_steps,
            n_rejected=out.n_rejected,
            nfev=out.nfev,
            t_event=out.t_event,
            n_kinks=out.n_kinks,
        )

    def integrate_rows(
        self,
        loop: ClosedLoop,
        Lbar: sparse.csr_array,
        W0: Array,
        *,
        scale: float,
        options: RunOptions,
        rho: float = 0.0,
        record_states: bool = True,
    ) -> RowsOutcome:
        """Integrate rows ``W0`` of one network (error coordinates) from 0 to t_final."""
        o = options
        method = compiled_method(o.method)
        design = loop.design
        kernel = self._kernel(design, loop.saturation, method, o.threads > 1)
        mod, PR = kernel.module, kernel.params
        N, S = W0.shape
        perm = method.order(o)
        if perm is None and N >= REORDER_MIN:
            perm = locality_order(Lbar)
        rows0 = np.ascontiguousarray(W0 if perm is None else W0[perm], dtype=np.float64)
        setup = Setup(
            rows=rows0,
            csr=_csr(Lbar, perm),
            n=design.agent.n,
            m=design.agent.m,
            A=design.agent.A,
            coupling_gain=float(design.coupling_gain),
            partial=loop.partial,
            rho=rho,
            exchange=int(mod.EXCHANGE),
            t_final=float(o.t_final),
            levels=np.asarray(loop.saturation, dtype=np.float64),
            iota=np.asarray(loop.network.iota, dtype=np.float64)[
                perm if perm is not None else slice(None)
            ],
            design=design,
            sampling=_permuted(o.sampling, perm),
            delay=_permuted(o.delay, perm),
        )
        work, h0 = method.work(setup, mod, PR, o.rtol, o.atol)
        adaptive = o.t_eval is None
        rec_t = np.zeros(max(2, o.max_points) + 1) if adaptive else np.array(o.t_eval)
        n_rec = rec_t.size
        rec_err = np.full(n_rec, np.nan)
        rec_states = np.empty((n_rec if record_states else 0, N, S))
        rec_next = np.zeros(1, dtype=np.int64)
        g0 = float(mod.row_error(rows0)) / scale
        while rec_next[0] < n_rec and rec_t[rec_next[0]] <= 0.0:  # what lies at t = 0
            rec_err[rec_next[0]] = g0
            if record_states:
                rec_states[rec_next[0]] = rows0
            rec_next[0] += 1
            if adaptive:
                break
        level = -1.0 if o.until is None else float(o.until)
        g_now = np.array([g0 - level])
        st = np.zeros(FIELDS)
        st[H] = min(h0, o.t_final)
        st[BIG] = float(np.abs(rows0).max())
        ctl = np.zeros(CONTROLS)
        ctl[T_FINAL], ctl[ADAPTIVE], ctl[RTOL], ctl[ATOL] = o.t_final, adaptive, o.rtol, o.atol
        bound = divergence_bound(rows0)
        ctl[BOUND], ctl[LEVEL], ctl[SCALE] = bound, level, scale
        del setup, rows0  # the method holds its own copy: keep the peak memory down
        buf, final = np.empty((N, S)), np.empty((N, S))
        code = self._loop(mod, work, st, ctl, g_now, rec_t, rec_err, rec_states, rec_next,
                          buf, final, PR, o)  # fmt: skip
        wall = code == _WALL_TIME
        status = Status.BUDGET if wall else Status.from_code(code)
        t_end = float(st[T])
        why = method.failure(work)
        if status is not Status.SYNCHRONIZED:
            final = method.rows(work, st)
        message = status_message(status, t=t_end, t_final=o.t_final, bound=bound,
                                 max_steps=o.max_steps,
                                 max_wall_time=o.max_wall_time if wall else None)  # fmt: skip
        if why is not None:
            status, message = Status.FAILED, f"{why} (at t = {t_end:.6g})"
        got = int(rec_next[0])
        t_rec, err_rec = rec_t[:got].copy(), rec_err[:got].copy()
        states = rec_states[:got] if record_states else None
        if status not in (Status.FINISHED, Status.DIVERGED) and (
            t_rec.size == 0 or t_rec[-1] != t_end
        ):
            # an event (records past it dropped), a budget or a failure: the state the
            # run stopped at closes the record
            keep = t_rec < t_end
            t_rec = np.append(t_rec[keep], t_end)
            err_rec = np.append(err_rec[keep], float(mod.row_error(final)) / scale)
            if states is not None:
                states = np.concatenate([states[keep], final[None]], axis=0)
        if perm is not None:  # back to the caller's numbering
            final = _unpermute(final, perm)
            if states is not None:
                states = _unpermute(states, perm, axis=1)
        n_acc, n_rej = int(st[N_ACC]), int(st[N_REJ])
        return RowsOutcome(
            t=t_rec,
            rows=states,
            error=err_rec,
            final=np.array(final),
            t_end=t_end,
            t_event=t_end if status is Status.SYNCHRONIZED else None,
            status=status,
            message=message,
            n_steps=n_acc,
            n_rejected=n_rej,
            nfev=method.nfev(st, n_acc, n_rej),
            n_kinks=method.kinks(st),
        )

    @staticmethod
    def _loop(mod: Any, work: Any, st: Array, ctl: Array, g_now: Array, rec_t: Array,
              rec_err: Array, rec_states: Array, rec_next: Any, buf: Array, final: Array,
              PR: Array, o: RunOptions) -> int:  # fmt: skip
        """The kernel's step loop in slices of about a quarter of a second. Returns its
        code, or _WALL_TIME when the wall-time budget stopped it."""
        start = time.perf_counter()
        bar = time_bar(o.t_final) if o.progress else None
        chunk = 8
        try:
            with numba_threads(o.threads):
                while True:
                    limit = chunk
                    if o.max_steps is not None:
                        limit = min(limit, o.max_steps - int(st[N_ACC]))
                    ctl[MAX_STEPS] = limit
                    t_before, c0 = st[T], time.perf_counter()
                    code = int(mod.run(work, st, ctl, g_now, rec_t, rec_err, rec_states,
                                       rec_next, buf, final, PR))  # fmt: skip
                    elapsed = time.perf_counter() - c0
                    if bar is not None:
                        bar.update(st[T] - t_before)
                    if code != Status.BUDGET.code:
                        return code
                    if o.max_steps is not None and st[N_ACC] >= o.max_steps:
                        return code
                    if (
                        o.max_wall_time is not None
                        and time.perf_counter() - start > o.max_wall_time
                    ):
                        return _WALL_TIME
                    per_step = elapsed / max(1, limit)
                    chunk = int(min(100_000, max(8, 0.25 / max(per_step, 1e-9))))
        finally:
            if bar is not None:
                bar.close()

    def run_batch(
        self,
        design: Design,
        saturation: Array,
        Lbar: sparse.csr_array,
        W0: Array,
        *,
        gstart: NDArray[np.int64],
        scales: Array,
        options: RunOptions,
    ) -> tuple[Array, Array, list[Status], Array, Array, NDArray[np.int64]]:
        """Integrate each network (a diagonal block of ``Lbar``, rows
        ``gstart[b]:gstart[b+1]``) on its own, with its own steps, in one compiled call
        (RK45). Returns the final rows, each network's relative errors at
        ``options.t_eval``, statuses, end and event times, and steps tried."""
        o = options
        kernel = self._kernel(design, saturation, compiled_method("RK45"), False)
        csr = sparse.csr_array(Lbar)
        csr.sort_indices()
        row_group = np.repeat(np.arange(gstart.size - 1), np.diff(gstart))
        owner = np.repeat(row_group, np.diff(csr.indptr))
        local = csr.indices.astype(np.int64) - gstart[owner]
        if np.any(local < 0) or np.any(local >= np.diff(gstart)[owner]):
            raise ValueError("`Lbar` couples different networks: it must be block diagonal")
        W = np.ascontiguousarray(W0, dtype=np.float64).copy()
        B = gstart.size - 1
        assert o.t_eval is not None
        rec_t = np.asarray(o.t_eval, dtype=np.float64)
        rec_err = np.full((B, rec_t.size), np.nan)
        codes = np.zeros(B, dtype=np.int64)
        t_end, t_event = np.zeros(B), np.full(B, np.nan)
        steps = np.zeros(B)
        ctl = np.zeros(CONTROLS)
        ctl[T_FINAL], ctl[RTOL], ctl[ATOL] = o.t_final, o.rtol, o.atol
        ctl[MAX_STEPS] = float(o.max_steps or 10**15)
        ctl[LEVEL] = -1.0 if o.until is None else float(o.until)
        bounds = np.array([divergence_bound(W[a:b]) for a, b in itertools.pairwise(gstart)])
        kernel.module.advance_each(
            W, gstart.astype(np.int64), csr.indptr.astype(np.int64), local, csr.data, ctl,
            np.asarray(scales, dtype=np.float64), bounds, rec_t, rec_err, codes, t_end,
            t_event, steps, np.ascontiguousarray(integrate.RK45.P),
            float(integrate.RK45.A[1, 0]), kernel.params,
        )  # fmt: skip
        statuses = [Status.from_code(int(c)) for c in codes]
        return W, rec_err, statuses, t_end, t_event, steps.astype(np.int64)


def _permuted(sampling: Any, perm: NDArray[np.int64] | None) -> Any:
    """The clocks of a sampled-data run, or the delays of a delayed one, in the kernel's
    numbering."""
    if sampling is None or perm is None:
        return sampling
    return sampling.permuted(perm)


def _unpermute(rows: Array, perm: NDArray[np.int64], axis: int = 0) -> Array:
    out = np.empty_like(rows)
    if axis == 0:
        out[perm] = rows
    else:
        out[:, perm] = rows
    return out
