"""``"DDE"``: input and communication delays, by the method of steps on a history buffer.

Dormand-Prince 5(4) on each agent's ``[x̃, x_c]`` (``x̃ = x - x_r``), with SciPy's step-size
control. A delayed value is read from the history of accepted points, each kept with its
derivative, by cubic Hermite interpolation (the same interpolant gives records inside a
step); before ``t = 0`` the history is the initial state. A step at most the smallest
delay reads only the past (the method of steps). A step of at least :data:`LONG` times it,
which the accuracy allows once the delays are short, reads its own interpolant too: the
step's end is kept in the history as it is computed (first guessed by :func:`predict`)
and the step is taken again until its end is within :data:`CONVERGED` of where the
passes converge in the error norm (two ends that agree, or ends whose differences contract
fast enough), at most :data:`ITERATIONS` times (else it is rejected and shortened). Its
first pass's error estimate already tells a step that will be rejected: it is rejected
then, and its retry starts from that pass's dense output (:func:`predict`). A
step between the two is cut to the smallest delay, now and then probed at the shortest
long one (:data:`PROBE`). Steps land where the constant history's derivative jumps
propagate (``k d`` for each delay ``d``, ``k <= 5``; of a crowd of them, its ends). A
step's sums are passes, one a stage (:mod:`._sums`).

The right-hand side is :mod:`._delayed_rhs`'s. States are turned into the engine's
error-coordinate rows for records. Everything after the ``kernel`` line is kernel code
(see :mod:`._cache`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit
from scipy import integrate, sparse

from ._delayed_rhs import rhs
from ._history import (
    HISTORY_BYTES,
    PIECES,
    drop,
    hermite_slopes,
    hermite_weights,
    make_room,
    push,
    renew,
)
from ._loop import ATOL, CUR, NFEV, RTOL
from ._method import CompiledMethod, Setup
from ._natural import natural_states, to_rows
from ._sums import combine, dense_weights, moved, step_error, weighted

__all__ = ["Delayed"]


class Delayed(
    CompiledMethod,
    name="DDE",
    generated=("delayed",),
    kernels=("_natural", "_history", "_sums", "_delayed_rhs", "_delayed"),
):
    """Delays by the method of steps: Dormand-Prince on a history buffer."""

    def work(self, setup: Setup, module: Any, params: Any, rtol: float, atol: float) -> Any:
        delay, design = setup.delay, setup.design
        assert delay is not None and design is not None and setup.iota is not None
        m = setup.m
        N = setup.rows.shape[0]
        csr = setup.csr
        z0 = np.ascontiguousarray(np.hstack(natural_states(setup)))
        S = z0.shape[1]
        c0 = design.controller()
        mats = (design.agent.A.copy(),)  # its size n; the matrices are in the generated rows
        adj = sparse.csr_array(delay.adjacency)
        iota = np.asarray(setup.iota, dtype=np.float64)
        tau_e, tau_in = (np.ascontiguousarray(v) for v in (delay.communication, delay.input))
        rows = np.repeat(np.arange(N), np.diff(adj.indptr))
        still = np.flatnonzero(tau_e <= 0.0)
        # links (CSR), their and the inputs' delays, ι; the links' weights (0 where
        # undelayed), the undelayed links' rows and places, the undelayed agents
        net = (adj.indptr.astype(np.int64), adj.indices.astype(np.int64),
               adj.data.astype(np.float64), tau_e, tau_in, iota,
               np.where(tau_e > 0.0, adj.data, 0.0), rows[still].astype(np.int64), still,
               np.flatnonzero(tau_in <= 0.0))  # fmt: skip
        past = delay.past
        ahead = 0 if past is None else past[0].size  # a given history's samples
        # the first ring, a power of 2 (see _history.seek); the buffer: it times another
        ring = 2 ** int(np.ceil(np.log2(ahead + 16)))
        most = max(ring, min(65536, HISTORY_BYTES // (16 * N * S)))
        entries = ring * 2 ** int(np.log2(most / ring))
        zero = int(delay.history == "zero")  # the constant history before 0 is zero
        hist = (np.zeros(entries), np.zeros((entries, N, S)), np.zeros((entries, N, S)),
                np.array([0, 0, 0, 0, ring, zero], dtype=np.int64))  # fmt: skip
        if past is not None:  # the history before 0 is the buffer's first entries
            hist[0][:ahead], hist[1][:ahead], hist[2][:ahead] = past
            hist[3][:4] = (ahead - 1, ahead, 0, 1)
        Z = np.zeros((2, N, S))
        Z[0] = z0
        K = np.zeros((7, N, S))
        g, p = c0.H_c.shape[0], design.agent.C.shape[0]
        G = p + g  # the exchange [C x̃, ξ]
        # scratch: a stage's states; states (a step's error, a slope); two exchanges;
        # every agent's input and exchange (or differences); where each link's and each
        # input's delayed time was found last (see _history.seek); the history's pieces
        # that a pass's delayed times lie in (see _history.window)
        (links, *by_link), (inputs, *by_input) = map(_spread, (delay.communication, delay.input))
        scr = (np.zeros((N, S)), np.zeros((N, S)), np.zeros((2, G)),
               np.zeros((N, m)), np.zeros((N, G)),
               np.full(adj.nnz, -1, dtype=np.int64), np.full(N, -1, dtype=np.int64),
               np.zeros((8, PIECES)))  # fmt: skip
        rk = integrate.RK45
        tab = tuple(np.ascontiguousarray(t) for t in (rk.A, rk.B, rk.C, rk.E, rk.P))
        base = (csr.indptr, csr.indices, csr.data)
        brk = delay.breaks(setup.t_final)
        # clock: t, smallest delay, next break, rtol, atol, partial, largest delay, failed,
        # the one delay of every link and the one input delay of every agent (0: none;
        # -1: they differ), whether the history's newest entry is the attempted step's
        # own end, the smallest and largest delay > 0 of the links and of the inputs; the
        # steps cut to the smallest delay since the last probe, the wait before the next
        # and whether the attempted step is one (see PROBE); the end of the run; the
        # length of a step rejected after its first pass, whose stages are kept (0: none),
        # and the first pass's error norm that rejects (see FORETOLD)
        clock = np.array([0.0, delay.smallest, 0.0, rtol, atol, float(setup.partial),
                          delay.largest, 0.0, links, inputs, 0.0, *by_link,
                          *by_input, 0.0, PROBE, 0.0, setup.t_final, 0.0,
                          FORETOLD])  # fmt: skip
        work = (Z, K, hist, mats, net, tab, base, brk, clock, scr, np.zeros((N, S)))
        module.dde_start(work, params)
        f0 = np.sqrt(np.mean(K[0] ** 2))
        y0 = np.sqrt(np.mean(z0**2))
        h0 = 0.01 * max(y0, 1e-6) / f0 if f0 > 0 else 1e-3
        return work, float(min(h0, delay.smallest, setup.t_final))

    def rows(self, work: Any, st: Any) -> Any:
        Z, base, clock = work[0], work[6], work[8]
        z = Z[int(st[CUR])]
        N = z.shape[0]
        n = work[3][0].shape[0]
        out = np.empty((N, 3 * n if clock[5] else 2 * n))
        x, xc = z[:, :n], z[:, n:]
        chi = xc[:, -n:]
        out[:, :n], out[:, n : 2 * n] = chi, x - chi
        if clock[5]:
            Lbar = sparse.csr_array((base[2], base[1], base[0]), shape=(N, N))
            out[:, 2 * n :] = xc[:, :n] - Lbar @ chi
        return out

    def failure(self, work: Any) -> str | None:
        hist = work[2]
        if work[8][7]:
            return (
                f"the delay history needs more than its {hist[0].size} entries (steps within "
                "the largest delay): use a larger rtol, or shorter delays"
            )
        return None

    def nfev(self, st: Any, n_steps: int, n_rejected: int) -> int:
        return 1 + 6 * (n_steps + n_rejected) + int(st[NFEV])  # NFEV: the iterations'


def _spread(delays: Any) -> tuple[float, float, float]:
    """The one delay of every entry when they are all equal (0: none, as when there are no
    entries), else -1; and the smallest and largest of those > 0 (0 when none is)."""
    some, common = delays[delays > 0.0], np.unique(delays)
    lo, hi = (float(some.min()), float(some.max())) if some.size else (0.0, 0.0)
    return float(common[0]) if common.size == 1 else (-1.0 if common.size else 0.0), lo, hi


#: A step longer than the smallest delay whose first pass's error norm is at least this
#: is rejected without more passes. That pass's history within the step is only guessed,
#: yet its error estimate foretells the last pass's: at 10⁴ agents, of 870 such steps, the
#: 127 rejected ones all had first-pass norms of at least 1, and of the accepted ones one
#: did. The retry starts from the pass's dense output: mostly 1-10 from where its passes
#: converge, in the error norm, against 100-1000 for a guess carried on from the past.
FORETOLD = 1.0

# --- kernel ---

LANDS_ON_RECORDS = False
#: A step longer than the smallest delay is taken again until its end is within this of
#: where the passes converge, in its error norm (the one that accepts its error at 1):
#: until two ends differ by at most this, or by d where the passes contract by
#: q <= CONTRACTS (the ratio of the last two differences) and d q / (1 - q) is at most
#: this ...
CONVERGED = 0.1
CONTRACTS = 0.5
#: ... at most this many times; else it is rejected as one with the error UNCONVERGED
#: (shortened five-fold).
ITERATIONS = 6
UNCONVERGED = 1e3
#: A step longer than the smallest delay is taken only when it is at least this many
#: times as long (it costs about three passes); else the smallest delay is.
LONG = 3.0
#: ... except that after this many such steps in a row the shortest long step is tried
#: (a probe): told by the short steps' errors, which fall more slowly with the step than
#: its order says (at 10⁴ agents about a tenth of those of steps nine times as long), the
#: step-size control can hold the steps below LONG times the delay where far longer ones
#: pass. The wait halves after an accepted probe (down to PROBE) and doubles after a
#: rejected one (up to PROBES).
PROBE = 8.0
PROBES = 256.0
#: The last step's interpolant guesses the next end when the next is at most this many
#: times as long (else the current derivative's Euler step does).
REACH = 2.0


@njit(cache=True)
def dde_start(work, PR):
    """The first history entry (the start, which the constant history reads) and f at
    t = 0, its derivative."""
    Z, K, hist = work[0], work[1], work[2]
    push(hist, 0.0, Z[0], K[0])
    rhs(work, 0.0, Z[0], K[0], PR)
    renew(hist, Z[0], K[0])


@njit(cache=True)
def fit(work, t, h):
    """Landing on the next point where a derivative jump of the history arrives; at most
    the smallest delay unless :data:`LONG` times it (an iterated step costs about three),
    or a probe (:data:`PROBE`)."""
    clock, brk = work[8], work[7]
    clock[0] = t
    if clock[1] < h < LONG * clock[1]:
        if clock[15] >= clock[16] and t + LONG * clock[1] <= clock[18]:  # a probe (PROBE)
            h = LONG * clock[1]
            clock[15], clock[17] = 0.0, 1.0
        else:
            h = clock[1]
            clock[15] += 1.0
    k = int(clock[2])
    slack = 1e-12 * max(1.0, abs(t))
    while k < brk.size and brk[k] <= t + slack:
        k += 1
    clock[2] = k
    if k < brk.size and brk[k] - t < h:
        h = brk[k] - t
    return h


@njit(cache=True)
def stages(work, W, t, h, out, PR):
    """The stages of a Dormand-Prince step of h from (t, W) after the first (``K[0]``):
    the candidate in ``out``, its derivative in ``K[6]``."""
    K = work[1]
    tabA, tabB, tabC = work[5][:3]
    Y = work[9][0]
    for s in range(1, 6):
        combine(W, K, tabA[s], s, h, Y)
        rhs(work, t + tabC[s] * h, Y, K[s], PR)
    combine(W, K, tabB, 6, h, out)
    rhs(work, t + h, out, K[6], PR)


@njit(cache=True)
def predict(work, t, h, W, retry):
    """The first guess of a step's end (t + h, ``P``, ``K[6]``): where a longer step from
    t was rejected after its first pass (``retry``, its length), that pass's dense
    output; else the last step's cubic Hermite carried on, when the history holds it and
    h is at most :data:`REACH` times it; else the Euler step of the current derivative
    ``K[0]``."""
    K, hist, P = work[1], work[2], work[10]
    Ht, Hy, Hf, info = hist
    N, S = W.shape
    if h < retry:  # the stages of the rejected step are still in K
        b, v = dense_weights(work[5][4], h / retry)
        combine(W, K, b, 7, retry, P)
        slope = work[9][1]
        weighted(K, v, 7, slope)
        K[6, :, :] = slope
        return
    head = info[0]
    prev = (head - 1 + info[4]) % info[4]
    hp = t - Ht[prev] if info[1] > 1 else 0.0
    if hp > 0.0 and h <= REACH * hp and Ht[head] == t:
        x = 1.0 + h / hp
        w0, w1, w2, w3 = hermite_weights(x)
        v0, v1, v2, v3 = hermite_slopes(x)
        for i in range(N):
            for q in range(S):
                y0, f0, y1, f1 = Hy[prev, i, q], Hf[prev, i, q], Hy[head, i, q], Hf[head, i, q]
                P[i, q] = w0 * y0 + w1 * hp * f0 + w2 * y1 + w3 * hp * f1
                K[6, i, q] = (v0 * y0 + v2 * y1) / hp + v1 * f0 + v3 * f1
        return
    for i in range(N):
        for q in range(S):
            P[i, q] = W[i, q] + h * K[0, i, q]
            K[6, i, q] = K[0, i, q]


@njit(cache=True)
def iterate(work, st, ctl, h, retry, PR):
    """A step longer than the smallest delay: its end kept in the history (first as
    :func:`predict` guesses it), the step taken again until the end is within
    :data:`CONVERGED` of where the passes converge: 0. Else the error norm that rejects
    it: the first pass's where that is at least :data:`FORETOLD` (the stages are kept
    for the retry, see :func:`predict`), :data:`UNCONVERGED` where the passes do not
    converge within :data:`ITERATIONS`."""
    Z, K, hist, clock, P = work[0], work[1], work[2], work[8], work[10]
    c = int(st[CUR])
    W, out = Z[c], Z[1 - c]
    t = clock[0]
    rtol, atol = ctl[RTOL], ctl[ATOL]
    predict(work, t, h, W, retry)
    push(hist, t + h, P, K[6])
    clock[10] = 1.0
    before = 0.0
    for it in range(ITERATIONS):
        if it > 0:
            st[NFEV] += 6
        stages(work, W, t, h, out, PR)
        if it == 0:
            norm, _ = step_error(W, out, K, work[5][3], h, rtol, atol, work[9][1])
            if not (norm < clock[20]):
                clock[19] = h
                return norm
        change = moved(W, out, P, rtol, atol)
        renew(hist, out, K[6])
        if change <= CONVERGED or not (change < 1e300):  # not finite: the error norm says so
            return 0.0
        # the passes contract by q (the ratio of the last two changes): the end is within
        # change q / (1 - q) of where they converge
        q = change / before if it > 0 else 1.0
        if q <= CONTRACTS and change * q / (1.0 - q) <= CONVERGED:
            return 0.0
        before = change
    return UNCONVERGED


@njit(cache=True)
def attempt(work, st, ctl, h, PR):
    """One Dormand-Prince step: the stages, the candidate and its error norm."""
    Z, hist = work[0], work[2]
    clock = work[8]
    retry = clock[19]  # a rejected step's stages are kept for this attempt only
    clock[19] = 0.0
    if clock[7] != 0.0:  # the history lost an entry it needs: stop (see Delayed.failure)
        return np.inf, 0.0
    if clock[10] != 0.0:  # a rejected step's own end
        drop(hist)
        clock[10] = 0.0
    c = int(st[CUR])
    d = 1 - c
    W = Z[c]
    t = clock[0]
    if h <= clock[1]:
        stages(work, W, t, h, Z[d], PR)
    else:
        if not make_room(hist, t + h, clock[6]):
            clock[7] = 1.0
            return np.inf, 0.0
        rejected = iterate(work, st, ctl, h, retry, PR)
        if rejected != 0.0:
            probed(clock, False)
            return rejected, 0.0
    norm, big = step_error(W, Z[d], work[1], work[5][3], h, ctl[RTOL], ctl[ATOL], work[9][1])
    if not (norm < 1.0):
        probed(clock, False)
    return norm, big


@njit(cache=True)
def probed(clock, accepted):
    """After a probe (the attempted step is one; see :data:`PROBE`): the wait before the
    next halved when it was accepted, doubled when not."""
    if clock[17] != 0.0:
        clock[16] = max(PROBE, 0.5 * clock[16]) if accepted else min(2.0 * clock[16], PROBES)
        clock[17] = 0.0


@njit(cache=True)
def accept(work, st, ctl, h, PR):
    """Keep the new point in the history; flag a history too short for the delays."""
    Z, K, hist = work[0], work[1], work[2]
    clock = work[8]
    probed(clock, True)
    if clock[10] != 0.0:  # the step's own end is the newest entry already
        clock[10] = 0.0
        return 0.0
    t_new = clock[0] + h
    if not make_room(hist, t_new, clock[6]):
        clock[7] = 1.0
    push(hist, t_new, Z[1 - int(st[CUR])], K[6])
    return 0.0


@njit(cache=True)
def rows_at(work, st, x, h, out, PR):
    """Rows at fraction x of the step, from the Hermite interpolant (x == 1: the point)."""
    Z, K = work[0], work[1]
    indptr, indices, data = work[6]
    partial = work[8][5] != 0.0
    c = int(st[CUR])
    d = 1 - c
    n = work[3][0].shape[0]
    N, S = Z.shape[1], Z.shape[2]
    buf = work[9][0]
    if x >= 1.0:
        for i in range(N):
            for q in range(S):
                buf[i, q] = Z[d, i, q]
    else:
        h00, h10, h01, h11 = hermite_weights(x)
        for i in range(N):
            for q in range(S):
                buf[i, q] = (h00 * Z[c, i, q] + h10 * h * K[0, i, q] + h01 * Z[d, i, q]
                             + h11 * h * K[6, i, q])  # fmt: skip
    to_rows(buf[:, :n], buf[:, n:], partial, indptr, indices, data, out)


@njit(cache=True)
def new_error(work, st):
    """max_i ||x̃_i|| at the step's end."""
    Z = work[0]
    d = 1 - int(st[CUR])
    n = work[3][0].shape[0]
    worst = 0.0
    for i in range(Z.shape[1]):
        acc = 0.0
        for q in range(n):
            acc += Z[d, i, q] * Z[d, i, q]
        worst = max(worst, acc)
    return math.sqrt(worst)


@njit(cache=True)
def commit(work, st):
    """The new point becomes the current one; its derivative the next first stage."""
    K = work[1]
    st[CUR] = 1 - int(st[CUR])
    for i in range(K.shape[1]):
        for q in range(K.shape[2]):
            K[0, i, q] = K[6, i, q]


@njit(cache=True, inline="always")
def grow(err, rejected):
    """SciPy's factor after an accepted step (at most 1 after a rejection)."""
    f = 10.0 if err == 0.0 else min(10.0, 0.9 * err**-0.2)
    return min(1.0, f) if rejected else f


@njit(cache=True, inline="always")
def shrink(err):
    """SciPy's factor after a rejected step."""
    return max(0.2, 0.9 * err**-0.2)
