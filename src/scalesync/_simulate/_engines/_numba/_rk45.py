"""``"RK45"``: Dormand-Prince 5(4) on the whole state, as SciPy's; also the batch method.

Every row ``[χ, ε(, ξ)]`` steps together. Records and the event come from the step's
dense output. :func:`advance_each` integrates many independent networks one after the
other in one call, each with its own steps (``simulate_batch``). Everything after the
``kernel`` line is kernel code (see :mod:`._cache`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from ._dopri5 import (
    dp_attempt,
    dp_commit,
    dp_error,
    dp_grow,
    dp_rows_at,
    dp_shrink,
    dp_work,
)
from ._loop import (
    ATOL,
    BOUND,
    CUR,
    FIELDS,
    LEVEL,
    N_ACC,
    N_REJ,
    RTOL,
    SCALE,
    T_FINAL,
    H,
    T,
    exchange,
    initial_step,
    no_accept,
    no_fit,
    put,
    put1,
    row_error,
    run,
)
from ._method import CompiledMethod, Setup
from ._system import EXCHANGE, SYNCHRONIZED, derivative

__all__ = ["RK45"]


class RK45(
    CompiledMethod, name="RK45", generated=("stages",), kernels=("_sums", "_dopri5", "_rk45")
):
    """Dormand-Prince 5(4) on the whole state."""

    def work(self, setup: Setup, module: Any, params: Any, rtol: float, atol: float) -> Any:
        dp, h0 = dp_work(setup, setup.rows, module, params, rtol, atol)
        return (dp,), h0

    def rows(self, work: Any, st: Any) -> Any:
        return np.array(work[0][0][int(st[CUR])])


# --- kernel ---

LANDS_ON_RECORDS = False


attempt = dp_attempt
accept = no_accept
fit = no_fit
rows_at = dp_rows_at
new_error = dp_error
commit = dp_commit
grow = dp_grow
shrink = dp_shrink


@njit(cache=True)
def advance_each(W_all, gstart, indptr, indices, data, ctl, scales, bounds, rec_t, rec_err,
                 codes, t_end, t_event, steps, tab_p, a10, PR):  # fmt: skip
    """Integrate every network (rows W_all[gstart[b]:gstart[b+1]], its CSR rows indexing
    its own agents from 0) on its own, with its own steps; ctl as `run`'s, with each
    network's scales[b] and bounds[b] for ctl[SCALE] and ctl[BOUND]. W_all gets the final
    rows; rec_err[b] each network's relative errors at rec_t (NaN after it stopped);
    codes, t_end, t_event, steps: per network."""
    S = W_all.shape[1]
    T_ = rec_t.size
    st = np.zeros(FIELDS)
    c = ctl.copy()
    g_now = np.zeros(1)
    rec_next = np.zeros(1, dtype=np.int64)
    rec_row = np.empty(T_)
    for b in range(gstart.size - 1):
        lo, hi = gstart[b], gstart[b + 1]
        n_b = hi - lo
        Wb = np.empty((2, n_b, S))
        K = np.empty((7, n_b, S))
        G = np.empty((2, n_b, EXCHANGE))
        buf = np.empty((n_b, S))
        out = np.empty((n_b, S))
        empty_states = np.empty((0, n_b, S))
        put(Wb[0], W_all[lo:hi], 0)
        ip = indptr[lo : hi + 1] - indptr[lo]
        ix = indices[indptr[lo] : indptr[hi]].copy()
        dt = data[indptr[lo] : indptr[hi]].copy()
        exchange(Wb[0], G[0], PR)
        derivative(Wb[0], G[0], ip, ix, dt, K[0], PR)
        h = initial_step(Wb[0], K[0], G[0], Wb[1], K[1], ip, ix, dt, ctl[RTOL], ctl[ATOL], PR)
        dp = (Wb, K, np.arange(7), G, ip, ix, dt, np.array([0, n_b]), np.zeros(1),
              np.zeros(2), tab_p, a10)  # fmt: skip
        st[:] = 0.0
        st[H] = min(h, ctl[T_FINAL])
        c[SCALE] = scales[b]
        c[BOUND] = bounds[b]
        g0 = row_error(Wb[0]) / c[SCALE]
        rec_row[:] = np.nan
        rec_next[0] = 0
        while rec_next[0] < T_ and rec_t[rec_next[0]] <= 0.0:
            rec_row[rec_next[0]] = g0
            rec_next[0] += 1
        g_now[0] = g0 - c[LEVEL]
        code = run((dp,), st, c, g_now, rec_t, rec_row, empty_states, rec_next, buf, out, PR)
        if code == SYNCHRONIZED:
            put(W_all[lo:hi], out, 0)
            t_event[b] = st[T]
        else:
            put(W_all[lo:hi], Wb[int(st[CUR])], 0)
        put1(rec_err[b], rec_row)
        codes[b] = code
        t_end[b] = st[T]
        steps[b] = st[N_ACC] + st[N_REJ]
