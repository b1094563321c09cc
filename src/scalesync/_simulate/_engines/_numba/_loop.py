"""The step loop every compiled method shares, and what it needs around a step.

:func:`run` stops, accepts or rejects, records, finds the ``until`` event and checks
divergence; the method fills in the step itself through its hooks (see :mod:`._method`).
The run state ``st`` and the controls ``ctl`` are float arrays with the named fields below.
Everything after the ``kernel`` line is kernel code (see :mod:`._cache`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..._outcome import (
    EVENT_ITERATIONS,
    EVENT_SCAN,
    bracket_done,
    bracket_next,
    bracket_start,
    bracket_update,
)
from ._system import (
    BUDGET,
    DIVERGED,
    FAILED,
    FINISHED,
    GO_ON,
    LANDS_ON_RECORDS,
    N_STATE,
    PARALLEL,
    SYNCHRONIZED,
    accept,
    attempt,
    commit,
    derivative,
    exchange_row,
    fit,
    grow,
    new_error,
    rows_at,
    shrink,
)

__all__ = ["CONTROLS", "FIELDS", "run"]

# --- kernel ---

# the run state st: time, next step, accepted and rejected steps, evaluations (RKC),
# largest entry, record spacing, most stages (RKC), which buffer is current, kinks stepped
# to (MR)
T = 0
H = 1
N_ACC = 2
N_REJ = 3
NFEV = 4
BIG = 5
SPACING = 6
STAGES = 7
CUR = 8
KINKS = 9
FIELDS = 10
# the controls ctl: horizon, step budget of this call, record every step (1) or at rec_t
# (0), tolerances, divergence bound, event level (<= 0: none), initial sync error
T_FINAL = 0
MAX_STEPS = 1
ADAPTIVE = 2
RTOL = 3
ATOL = 4
BOUND = 5
LEVEL = 6
SCALE = 7
CONTROLS = 8


@njit(cache=True, parallel=PARALLEL)
def exchange(Y, G, PR):
    """G[i] = the exchanged values of row i of Y, for every agent."""
    for i in prange(Y.shape[0]):
        exchange_row(Y, G, i, PR)


@njit(cache=True)
def put(dst, src, col):
    """dst[:, col:col + k] = src (k columns), written out: a loop compiles much faster
    than a slice assignment, whose shape checks Numba lowers with their messages."""
    for i in range(src.shape[0]):
        for q in range(src.shape[1]):
            dst[i, col + q] = src[i, q]


@njit(cache=True)
def put1(dst, src):
    """dst = src for vectors, written out (see `put`)."""
    for i in range(src.size):
        dst[i] = src[i]


@njit(cache=True)
def row_error(Y):
    """max over the rows of ||chi_i + eps_i|| (rows [chi, eps, ...])."""
    n = N_STATE
    worst = 0.0
    for i in range(Y.shape[0]):
        acc = 0.0
        for k in range(n):
            v = Y[i, k] + Y[i, n + k]
            acc += v * v
        if acc > worst:
            worst = acc
    return math.sqrt(worst)


@njit(cache=True)
def initial_step(W, f0, G, Y, f1, indptr, indices, data, rtol, atol, PR):
    """SciPy's starting step for order 5 (Hairer, Norsett & Wanner, II.4)."""
    N, S = W.shape
    d0 = 0.0
    d1 = 0.0
    for i in range(N):
        for q in range(S):
            sc = atol + abs(W[i, q]) * rtol
            d0 += (W[i, q] / sc) ** 2
            d1 += (f0[i, q] / sc) ** 2
    d0 = math.sqrt(d0 / (N * S))
    d1 = math.sqrt(d1 / (N * S))
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    for i in range(N):
        for q in range(S):
            Y[i, q] = W[i, q] + h0 * f0[i, q]
    exchange(Y, G, PR)
    derivative(Y, G, indptr, indices, data, f1, PR)
    d2 = 0.0
    for i in range(N):
        for q in range(S):
            sc = atol + abs(W[i, q]) * rtol
            d2 += ((f1[i, q] - f0[i, q]) / sc) ** 2
    d2 = math.sqrt(d2 / (N * S)) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** 0.2
    return min(100.0 * h0, h1)


@njit(cache=True)
def record(rows, t, r, scale, rec_t, rec_err, rec_states):
    """Record ``rows`` at time t in slot r: the relative error, and the rows if kept."""
    rec_t[r] = t
    rec_err[r] = row_error(rows) / scale
    if rec_states.shape[0] > 0:
        put(rec_states[r], rows, 0)


@njit(cache=True)
def thin(rec_t, rec_err, rec_states, rec_next, st):
    """Keep the first and every other record, and the last; double the spacing."""
    cnt = rec_next[0]
    smallest = np.inf
    for r in range(1, cnt):
        smallest = min(smallest, rec_t[r] - rec_t[r - 1])
    k = 0
    for r in range(0, cnt - 1, 2):
        rec_t[k] = rec_t[r]
        rec_err[k] = rec_err[r]
        if rec_states.shape[0] > 0:
            put(rec_states[k], rec_states[r], 0)
        k += 1
    rec_t[k] = rec_t[cnt - 1]
    rec_err[k] = rec_err[cnt - 1]
    if rec_states.shape[0] > 0:
        put(rec_states[k], rec_states[cnt - 1], 0)
    rec_next[0] = k + 1
    st[SPACING] = 2.0 * max(st[SPACING], smallest)


@njit(cache=True)
def stop_code(t, h, t_final, steps, max_steps):
    """Why the loop stops before its next step (GO_ON: it does not)."""
    if t >= t_final:
        return FINISHED
    if steps >= max_steps:
        return BUDGET  # this call's share of steps: the host goes on or stops
    if h < 10.0 * abs(np.nextafter(t, np.inf) - t):
        return FAILED
    return GO_ON


@njit(cache=True, inline="always")
def no_accept(work, st, ctl, h, PR):
    """The accept hook of a method that has nothing to add to a step."""
    return 0.0


@njit(cache=True, inline="always")
def no_fit(work, t, h):
    """The fit hook of a method that takes a step of any size: h itself."""
    return h


@njit(cache=True, inline="always")
def gap(work, st, x, h, target, buf, PR):
    """The sync error at fraction x of the accepted step, less the target."""
    rows_at(work, st, x, h, buf, PR)
    return row_error(buf) - target


@njit(cache=True, inline="always")
def locate(work, st, h, target, buf, PR):
    """Fraction of the accepted step where the sync error first falls to target (samples,
    then Illinois; see scalesync._simulate._outcome.locate, the same algorithm)."""
    lo, f_lo, hi, f_hi = 0.0, gap(work, st, 0.0, h, target, buf, PR), 1.0, 0.0
    for j in range(1, EVENT_SCAN + 1):  # the first sample at or below the target
        x = j / EVENT_SCAN
        f = gap(work, st, x, h, target, buf, PR)
        if f <= 0.0:
            hi, f_hi = x, f
            break
        lo, f_lo = x, f
    br = bracket_start(lo, f_lo, hi, f_hi)
    for _ in range(EVENT_ITERATIONS):
        if bracket_done(br):
            break
        x = bracket_next(br)
        bracket_update(br, x, gap(work, st, x, h, target, buf, PR))
    return br[2]


@njit(cache=True)
def run(work, st, ctl, g_now, rec_t, rec_err, rec_states, rec_next, buf, out, PR):
    """Steps of the module's method from t = st[T] with step st[H], until ctl[T_FINAL],
    the event, a non-finite or too large state, a step-size underflow or ctl[MAX_STEPS]
    steps (BUDGET). On SYNCHRONIZED, ``out`` holds the rows at the event. g_now[0]: the
    relative sync error less the level at the current point."""
    t_final = ctl[T_FINAL]
    adaptive = ctl[ADAPTIVE] != 0.0
    level = ctl[LEVEL]
    scale = ctl[SCALE]
    bound = ctl[BOUND]
    t = st[T]
    h = st[H]
    steps = 0
    rejected = False
    code = GO_ON
    while True:
        code = stop_code(t, h, t_final, steps, ctl[MAX_STEPS])
        if code != GO_ON:
            break
        h_use = min(h, t_final - t)
        if LANDS_ON_RECORDS and not adaptive and rec_next[0] < rec_t.size:
            h_use = min(h_use, rec_t[rec_next[0]] - t)
        h_use = fit(work, t, h_use)
        clipped = h_use < h
        err, big = attempt(work, st, ctl, h_use, PR)
        if not (err < 1e300):
            code = DIVERGED
            break
        if err >= 1.0:
            h = h_use * shrink(err)
            rejected = True
            st[N_REJ] += 1
            continue
        big = max(big, accept(work, st, ctl, h_use, PR))
        if not (big <= bound):  # not committed: the run ends at the current point
            st[BIG] = big
            code = DIVERGED
            break
        st[BIG] = big
        t_old = t
        t = t + h_use
        if t_final - t < 1e-13 * max(1.0, abs(t_final)):
            t = t_final
        st[N_ACC] += 1
        steps += 1
        if adaptive:
            if t - rec_t[rec_next[0] - 1] >= st[SPACING] or t >= t_final:
                rows_at(work, st, 1.0, h_use, buf, PR)
                record(buf, t, rec_next[0], scale, rec_t, rec_err, rec_states)
                rec_next[0] += 1
                if rec_next[0] == rec_t.size:
                    thin(rec_t, rec_err, rec_states, rec_next, st)
        else:
            while rec_next[0] < rec_t.size and rec_t[rec_next[0]] <= t:
                x = 1.0 if LANDS_ON_RECORDS else (rec_t[rec_next[0]] - t_old) / h_use
                rows_at(work, st, x, h_use, buf, PR)
                record(buf, rec_t[rec_next[0]], rec_next[0], scale, rec_t, rec_err, rec_states)
                rec_next[0] += 1
        if level > 0.0:
            gn = new_error(work, st) / scale - level
            if g_now[0] > 0.0 >= gn:
                x = locate(work, st, h_use, level * scale, buf, PR)
                rows_at(work, st, x, h_use, out, PR)
                t = t_old + x * h_use
                code = SYNCHRONIZED
                break
            g_now[0] = gn
        factor = grow(err, rejected)
        h = max(h, h_use * factor) if clipped else h_use * factor
        rejected = False
        commit(work, st)
    st[T] = t
    st[H] = h
    return code
