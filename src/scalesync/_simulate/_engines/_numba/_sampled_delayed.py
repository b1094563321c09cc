"""``"ZOHD"``: the sampled-data loop with input and communication delays, exactly.

The clocks, holds, noise, link failures and schedules are :mod:`._sampled`'s; the delays
are :class:`scalesync.Delay`'s, on the sampled signals:

- an agent's input computed at its sample ``t_k`` reaches its plant ``τ_i`` later: the
  plant holds ``σ(u[k])`` (and the disturbance drawn at ``t_k``) from ``t_k + τ_i`` to
  ``t_{k+1} + τ_i``; its controller runs on its own clock, unaware of the delay;
- at its sample ``s`` agent ``i`` reads over the link from ``j`` what the link carried
  ``τ_ij`` earlier: ``(y_i - y_j)(s - τ_ij)`` and ``(ξ_i - ξ_j)(s - τ_ij)``, each message
  the last one published by then; a root's own ``ι_i y_i(s)`` is current.

Before an agent's first sample (and its first input's arrival) it sends and applies what
the history gives: its initial controller's message and input (``"constant"``), or
nothing (``"zero"``); before ``t = 0`` its output is its initial one (``"constant"``), or
the link carries nothing (``"zero"``).

Each agent keeps two rings in the order they happened: its samples (time, message,
input, disturbance) and its *base points*, the states where its held input switched
(time, ``x̃``, what it holds from there). An output at any time in the rings' window is
exact: the latest base point before it advanced by the held plant (:mod:`._hold`). A
ring holds the samples of the largest delay and a step more, so a step reads only what
is kept. A step (a period less the jitter) is two passes over the agents, in any order:
first each due agent samples and publishes, and every agent's plant is advanced through
its input switches to the step's end; then each due agent reads its links and updates.
Nothing a reader needs is computed in the second pass, since a message published in the
step is read only after it was sent. Everything after the ``kernel`` line is kernel code
(see :mod:`._cache`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit
from scipy import sparse

from ...._memory import require_memory
from ._clocked import active_graph, carry, due, first_times, publish, read_done
from ._hold import plant_at
from ._loop import CUR
from ._method import Setup
from ._natural import to_rows
from ._sampled import Sampled, clocked_parts, two
from ._streams import normal, uniform

__all__ = ["SampledDelayed", "edge_delays"]

#: Samples a ring holds beyond the largest delay's (its window and the step's).
RING_SPARE = 5


def edge_delays(delay: Any, graphs: list) -> Any:
    """Each link's communication delay, for every graph of the schedule in turn (aligned
    with their CSR entries), from the run's delays on the network's links: a link of a
    schedule's graph must be one of the network's, or every link into its agent must
    have the same delay."""
    adj = sparse.csr_array(delay.adjacency)
    N = adj.shape[0]
    tau = np.asarray(delay.communication, dtype=np.float64)
    rows = np.repeat(np.arange(N), np.diff(adj.indptr))
    lo = np.full(N, np.inf)
    hi = np.full(N, -np.inf)
    np.minimum.at(lo, rows, tau)
    np.maximum.at(hi, rows, tau)
    per_agent = np.where(np.isfinite(lo) & (lo == hi), lo, np.nan)
    if tau.size and np.all(tau == tau[0]):
        per_agent[:] = tau[0]
    shifted = sparse.csr_array((tau + 1.0, adj.indices, adj.indptr), shape=adj.shape)
    out = []
    for a in graphs:
        r = np.repeat(np.arange(N), np.diff(a.indptr))
        got = np.asarray(shifted[r, a.indices]).ravel() - 1.0 if a.nnz else np.zeros(0)
        missing = got < 0.0
        got[missing] = per_agent[r[missing]]
        if np.isnan(got).any():
            k = int(np.flatnonzero(np.isnan(got))[0])
            raise ValueError(
                f"the schedule's link {int(a.indices[k])} -> {int(r[k])} is not one of the "
                "network's, and `delay.communication` differs over that agent's links: give "
                "one delay, or one per receiving agent, with a switching schedule"
            )
        out.append(got)
    return np.ascontiguousarray(np.concatenate(out), dtype=np.float64)


class SampledDelayed(
    Sampled,
    name="ZOHD",
    generated=(),
    kernels=("_natural", "_hold", "_streams", "_clocked", "_sampled_delayed"),
):
    """The sampled-data loop with zero-order holds and delays, exactly."""

    def work(self, setup: Setup, module: Any, params: Any, rtol: float, atol: float) -> Any:
        k = clocked_parts(setup)
        delay = setup.delay
        assert delay is not None and delay.history in ("constant", "zero")
        N, n, m = k.x0.shape[0], setup.n, setup.m
        p, g, nc = k.gains[7].shape[0], k.G0.shape[1], k.xc0.shape[1]
        spacing = float(k.prm[0] - k.prm[1])  # the shortest time between two samples
        K = math.ceil(delay.largest / spacing) + RING_SPARE
        require_memory(
            8.0 * K * N * (2 + n + g + 4 * m),
            what=f"the delays' rings of {N} agents ({K} samples each: the largest delay "
            f"{delay.largest:g} over the period less the jitter, {spacing:g})",
            fix="shorten the largest delay, or lengthen the period",
        )
        zero = delay.history == "zero"
        tb, Xb = np.zeros((K, N)), np.zeros((K, N, n))
        Vs, Vw = np.zeros((K, N, m)), np.zeros((K, N, m))
        Xb[0] = k.x0
        if not zero:
            Vs[0] = k.S0
        rings = (tb, Xb, Vs, Vw, np.zeros((K, N)), np.zeros((K, N, g)),
                 np.zeros((K, N, m)), np.zeros((K, N, m)))  # fmt: skip
        hist = (np.zeros_like(k.G0), np.zeros((N, p))) if zero else (k.G0, k.x0 @ k.gains[7].T)
        delays = (np.ascontiguousarray(delay.input, dtype=np.float64),
                  edge_delays(delay, k.graphs), *hist, np.array([float(zero)]))  # fmt: skip
        # samples taken, base points kept, the next sample whose input has not arrived
        counts = np.zeros((N, 3))
        counts[:, 1] = 1.0
        zeros = np.zeros(N)
        state = (two(k.x0), two(k.xc0), two(k.xc0), two(k.S0), two(zeros), two(zeros),
                 two(k.rng), two(counts))  # fmt: skip
        # each agent's sample time in the step (inf: none), the agents due, each one's
        # output and measurement noise at its sample, Taylor's terms, ζ̄, ζ̂, a state,
        # two agents' outputs and messages at a read, records' scratch
        scr = (np.full(N, np.inf), np.zeros(N, dtype=np.int64), np.zeros((N, p)),
               np.zeros((N, p)), np.zeros((3, n)), np.zeros(p), np.zeros(g), np.zeros((1, n)),
               np.zeros(p), np.zeros(g), np.zeros(p), np.zeros(g), np.zeros((N, nc)),
               np.zeros((N, n)))  # fmt: skip
        work = (state, k.maps, k.gains, k.net, k.prm, np.zeros(1), scr, k.reads, rings, delays)
        module.first_samples(work)
        return work, float(setup.t_final)


# --- kernel ---


@njit(cache=True, inline="always")
def latest(times, count, i, r):
    """The ring index (not yet wrapped) of agent i's latest entry at or before r among
    its ``count`` entries in ``times`` (K, N); one before its oldest kept when none."""
    K = times.shape[0]
    k = int(count) - 1
    oldest = max(0, int(count) - K)
    while k >= oldest and times[k % K, i] > r:
        k -= 1
    return k


@njit(cache=True)
def output_at(work, d, i, r, y):
    """y = agent i's output ``C x̃_i(r)``: from its latest base point before r, or the
    history's before t = 0."""
    Cout = work[2][7]
    phi, gam, aug = work[1]
    prm, term, xj = work[4], work[6][4], work[6][7]
    tb, Xb, Vs, Vw = work[8][0], work[8][1], work[8][2], work[8][3]
    Yhist, zero = work[9][3], work[9][4][0] != 0.0
    p, n = Cout.shape
    if r < -1e-12 * max(1.0, abs(r)):
        for q in range(p):
            y[q] = 0.0 if zero else Yhist[i, q]
        return
    count = work[0][7][d, i, 1]
    k = max(latest(tb, count, i, max(r, 0.0)), int(count) - tb.shape[0], 0) % tb.shape[0]
    r = max(r, 0.0)
    plant_at(phi, gam, aug, prm, Vs, Vw, term, Xb, k, i, max(r - tb[k, i], 0.0), k, xj, 0)
    for q in range(p):
        v = 0.0
        for s in range(n):
            v += Cout[q, s] * xj[0, s]
        y[q] = v


@njit(cache=True)
def message_at(work, d, i, r, out):
    """out = the last message agent i published at or before r (ties: published), or the
    history's before its first sample."""
    ts, Gs = work[8][4], work[8][5]
    Ghist = work[9][2]
    k = latest(ts, work[0][7][d, i, 0], i, r + 1e-12 * max(1.0, abs(r)))
    first = int(work[0][7][d, i, 0]) - ts.shape[0]
    for q in range(out.size):
        out[q] = Ghist[i, q] if k < max(first, 0) else Gs[k % ts.shape[0], i, q]


@njit(cache=True)
def sample_window(work, c, d, t, t_end):
    """Every sample in (t, t_end] (from t = 0: in [0, 0]) in two passes. First each due
    agent publishes (its message, input and disturbance into its ring, its noise drawn),
    every agent's plant goes through the input switches due by t_end (new base points)
    to t_end, and each due agent's own output at its sample is kept. Then each due agent
    reads its links as they were its delay before its sample, and updates."""
    X, Cx, Q, S, tn, kc, rng, cnt = work[0]
    Fc, Hc, Ec, Cout, lev = work[2][4:]
    iota = work[3][3]
    ptr, indices, data, starts, rd = work[7]
    failing, sigma, process = rd[1], rd[2], rd[3]
    phi, gam, aug = work[1]
    prm = work[4]
    ev, order, Ye, Nz, term, zb, zh, _, yi, gi, yj, gj = work[6][:12]
    tb, Xb, Vs, Vw, ts, Gs, Us, Uw = work[8]
    tau_in, tau_e = work[9][0], work[9][1]
    K = tb.shape[0]
    N = X.shape[1]
    m, g, p = S.shape[2], Gs.shape[2], Cout.shape[0]
    slack = 1e-12 * max(1.0, abs(t_end))
    Xd = X[d]
    count = 0
    for i in range(N):
        ev[i] = due(tn, c, i, t_end, slack)
        if ev[i] < np.inf:  # it samples: publishes, and its input leaves
            order[count] = i
            count += 1
            ks = int(cnt[d, i, 0]) % K
            ts[ks, i] = ev[i]
            publish(Fc, Hc, Ec, lev, Q, Cx, S, Gs, d, i, ks)
            for r in range(m):
                Us[ks, i, r] = S[d, i, r]
            if sigma > 0.0:
                for r in range(p):
                    Nz[i, r] = sigma * normal(rng[d], i)
            for r in range(m):
                Uw[ks, i, r] = process * normal(rng[d], i) if process > 0.0 else 0.0
            cnt[d, i, 0] += 1.0
        while cnt[d, i, 2] < cnt[d, i, 0]:  # the inputs that arrive by the step's end
            ks = int(cnt[d, i, 2]) % K
            arrive = ts[ks, i] + tau_in[i]
            if arrive > t_end + slack:
                break
            kb = int(cnt[d, i, 1] - 1.0) % K
            nb = int(cnt[d, i, 1]) % K
            tau = max(min(arrive, t_end) - tb[kb, i], 0.0)
            plant_at(phi, gam, aug, prm, Vs, Vw, term, Xb, kb, i, tau, kb, Xb[nb], i)
            tb[nb, i] = min(arrive, t_end)
            for r in range(m):
                Vs[nb, i, r] = Us[ks, i, r]
                Vw[nb, i, r] = Uw[ks, i, r]
            cnt[d, i, 1] += 1.0
            cnt[d, i, 2] += 1.0
        kb = int(cnt[d, i, 1] - 1.0) % K
        plant_at(phi, gam, aug, prm, Vs, Vw, term, Xb, kb, i, t_end - tb[kb, i], kb, Xd, i)
        if ev[i] < np.inf:
            output_at(work, d, i, ev[i], yi)
            for r in range(p):
                Ye[i, r] = yi[r]
    for a in range(count):  # each reads its links at its sample, and updates
        i = order[a]
        s = ev[i]
        graph = active_graph(starts, rd[0], s)
        # zeta_bar = iota y_i(s) + sum_j a_ij (y_i - y_j)(s - tau_ij),
        # zeta_hat = sum_j a_ij (xi_i - xi_j)(s - tau_ij)
        for r in range(p):
            zb[r] = iota[i] * Ye[i, r]
        for r in range(g):
            zh[r] = 0.0
        last = np.nan
        for e in range(ptr[graph, i], ptr[graph, i + 1]):
            if failing > 0.0 and uniform(rng[d], i, 2) < failing:
                continue  # the link is down at this sample
            j = indices[e]
            w = data[e]
            at = s - tau_e[e]
            if at != last:  # its own side of the links with this delay
                last = at
                output_at(work, d, i, at, yi)
                message_at(work, d, i, at, gi)
            output_at(work, d, j, at, yj)
            message_at(work, d, j, at, gj)
            for r in range(p):
                zb[r] += w * (yi[r] - yj[r])
            for r in range(g):
                zh[r] += w * (gi[r] - gj[r])
        read_done(work, Cx, S, Q, Nz, kc, tn, rng, zb, zh, d, i)


@njit(cache=True)
def first_samples(work):
    """The first sample times (offsets and jitter) and the samples at t = 0."""
    first_times(work[0][4], work[0][6], work[3][4], work[4][1])
    sample_window(work, 0, 0, 0.0, 0.0)


@njit(cache=True)
def attempt(work, st, ctl, h, PR):
    """The step's samples and input switches, exactly (see :func:`sample_window`)."""
    X, Cx, Q, S, tn, kc, rng, cnt = work[0]
    c = int(st[CUR])
    d = 1 - c
    t = work[5][0]
    for a in (Cx, Q, S, rng, cnt):
        carry(a, c, d)
    carry(tn, c, d)
    carry(kc, c, d)
    sample_window(work, c, d, t, t + h)
    big = 0.0
    for i in range(X.shape[1]):
        for q in range(X.shape[2]):
            big = max(big, abs(X[d, i, q]))
        for q in range(Q.shape[2]):
            big = max(big, abs(Q[d, i, q]))
    return (0.0 if big < 1e300 else np.inf), big


@njit(cache=True)
def rows_at(work, st, x, h, out, PR):
    """The rows at fraction x of the step: each agent's plant from its latest base point,
    its controller held since its last sample (a time within rounding of its sample is
    after it)."""
    X, Cx = work[0][0], work[0][1]
    cnt = work[0][7]
    indptr, indices, data = work[3][0], work[3][1], work[3][2]
    partial = work[4][2] != 0.0
    ev = work[6][0]
    Cs, Xs = work[6][12], work[6][13]
    phi, gam, aug = work[1]
    prm, term = work[4], work[6][4]
    tb, Xb, Vs, Vw = work[8][0], work[8][1], work[8][2], work[8][3]
    c = int(st[CUR])
    d = 1 - c
    if x >= 1.0:
        to_rows(X[d], Cx[d], partial, indptr, indices, data, out)
        return
    tm = work[5][0] + x * h
    slack = 1e-12 * max(1.0, abs(tm))
    K = tb.shape[0]
    for i in range(X.shape[1]):
        k = max(latest(tb, cnt[d, i, 1], i, tm), int(cnt[d, i, 1]) - K, 0) % K
        plant_at(phi, gam, aug, prm, Vs, Vw, term, Xb, k, i, max(tm - tb[k, i], 0.0), k, Xs, i)
        b = d if ev[i] <= tm + slack else c
        for q in range(Cx.shape[2]):
            Cs[i, q] = Cx[b, i, q]
    to_rows(Xs, Cs, partial, indptr, indices, data, out)
