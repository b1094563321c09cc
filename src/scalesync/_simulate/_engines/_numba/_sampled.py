"""``"ZOH"``: the sampled-data loop, exactly: digital controllers and zero-order holds.

Each agent samples every ``period`` from its own offset (plus a random jitter when asked):
at a sample it publishes its message ``ξ[k]`` and applies ``σ(u[k])`` to its agent until
the next one, then reads ``ζ̄[k]`` and ``ζ̂[k]`` and updates its controller by the exact
discretization (:class:`scalesync.DiscreteController`). Agents sampling at the same instant
all publish before any of them reads. What an agent reads comes from the schedule's graph
active at its sample (:class:`scalesync.Switching`), without the links that are down at
that sample, and with its measurement noise (:class:`scalesync.Noise`); each agent draws
its jitter, noise and link failures from its own three streams of Park-Miller's
generator, seeded by the host (:mod:`._streams`). Between samples every agent is
linear with a held input, so its state is advanced exactly, ``x̃(t + τ) = exp(A τ) x̃(t)
+ ∫_0^τ exp(A s) ds B σ`` (:mod:`._hold`), nothing integrated.

A step of the shared loop is a period less the jitter, so that each agent samples at most
once in it. Each agent due in the step is advanced to its own sample only, and publishes;
then each reads, at its instant, every neighbour's state (from the neighbour's own sample
in the step where that came first, else from the step's start) and latest message; at
the step's end every agent is advanced to it. Since every sample time in the step is
known at its start, neither pass needs the samples in time order. With a common clock
every agent samples at the step's end; with fixed offsets the intervals repeat every
period and their maps are computed once per run (per agent, and per edge for the gap
between two neighbours' samples); with jitter each agent keeps, from its sample, the
Taylor coefficients of its state and output until its next one (:func:`series_parts`),
so that every read of it is a short polynomial's value (where the interval is too long
for one polynomial, each read is summed by Taylor's series on its own). A step costs
``O(N)``, whatever the offsets; the agents are kept in the order of their offsets,
so that neighbours' samples are near in memory. Records between samples are exact too
(the controllers hold their state between samples). Nothing is rejected: the error norm
is 0. States are kept as ``x̃ = x - x_r`` and ``x_c`` per agent, and turned into the
engine's error-coordinate rows for records. Everything after the ``kernel`` line is
kernel code (see :mod:`._cache`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit
from scipy import sparse

from ...._design._discrete import discretize
from ...._linalg import zoh
from ...._memory import fits
from ._clocked import active_graph, carry, due, first_times, publish, read_done
from ._hold import (
    build_series,
    fixed_maps,
    held_k,
    output_series,
    plant_at,
    series_degree,
    state_series,
)
from ._loop import CUR
from ._method import CompiledMethod, Setup
from ._natural import natural_states, to_rows
from ._streams import normal, uniform

__all__ = ["ClockedParts", "Sampled", "clocked_parts"]


def two(a: Any) -> Any:
    """``a`` in two buffers (the current point, and the step's end)."""
    return np.ascontiguousarray(np.stack([a, a]))


@dataclass(frozen=True, eq=False)
class ClockedParts:
    """What every sampled loop's ``work`` holds: each agent's ``x̃`` and ``x_c`` at the
    start, its first input ``σ(F_c x_c)`` and message, its streams' seeds, the period's
    maps, the discrete controllers' gains, the network and clocks, the loop's numbers
    and the schedule's graphs as read at the samples."""

    x0: Any
    xc0: Any
    S0: Any
    G0: Any
    rng: Any
    maps: tuple  # exp(A h), Γ(h), [[A, B], [0, 0]]
    gains: tuple  # A_d, B_d, C_d, D_d (non-root, root), F_c, H_c, E_c, C, levels
    net: tuple  # L̄ (CSR), ι, the clocks' offsets
    prm: Any  # period, jitter, partial, ||[A, B]||
    graphs: list
    reads: tuple  # the graphs' CSR (rows offset per graph), starts, [cycle, links, noise]


def clocked_parts(setup: Setup) -> ClockedParts:
    """The parts of ``work`` every sampled loop shares, from ``setup``."""
    sampling, design = setup.sampling, setup.design
    assert sampling is not None and design is not None and setup.iota is not None
    n, m = setup.n, setup.m
    A, B, C = design.agent.A, design.agent.B, design.agent.C
    csr = setup.csr
    x0, xc0 = natural_states(setup)
    h = float(sampling.period)
    ctrl = [discretize(design.controller(root=r), h) for r in (False, True)]
    aug = np.zeros((n + m, n + m))
    aug[:n, :n], aug[:n, n:] = A, B
    lev = np.asarray(setup.levels, dtype=np.float64)
    S0 = np.clip(xc0 @ ctrl[0].F_c.T, -lev, lev)
    G0 = xc0 @ ctrl[0].H_c.T + S0 @ ctrl[0].E_c.T
    stack = [np.ascontiguousarray(np.stack([getattr(c, k) for c in ctrl]))
             for k in ("A_d", "B_d", "C_d", "D_d")]  # fmt: skip
    gains = (*stack, ctrl[0].F_c.copy(), ctrl[0].H_c.copy(), ctrl[0].E_c.copy(), C.copy(), lev)
    net = (csr.indptr, csr.indices, csr.data, np.asarray(setup.iota, dtype=np.float64),
           np.asarray(sampling.offsets, dtype=np.float64))  # fmt: skip
    # Taylor's series runs on parts of an interval where ||[A, B]|| times the part is <= 1/2
    prm = np.array([h, float(sampling.jitter), float(setup.partial),
                    float(np.abs(aug).sum(axis=1).max())])  # fmt: skip
    graphs = [sparse.csr_array(a) for a in sampling.graphs]
    for a in graphs:
        a.sort_indices()
    ptr = np.ascontiguousarray(np.stack([a.indptr.astype(np.int64) for a in graphs]))
    ptr += np.cumsum([0] + [a.nnz for a in graphs])[:-1].astype(np.int64)[:, None]
    reads = (ptr, np.concatenate([a.indices for a in graphs]).astype(np.int64),
             np.concatenate([a.data for a in graphs]).astype(np.float64),
             np.asarray(sampling.starts, dtype=np.float64),
             np.array([sampling.cycle, sampling.link_failure, sampling.noise,
                       sampling.process]))  # fmt: skip
    rng = np.ascontiguousarray(sampling.seeds, dtype=np.float64)  # (N, 3)
    return ClockedParts(x0, xc0, S0, G0, rng, (*zoh(A, B, h), aug), gains, net, prm, graphs,
                        reads)  # fmt: skip


def series_parts(k: ClockedParts, N: int, n: int, p: int) -> tuple:
    """With jitter, each agent's Taylor coefficients since its last sample (state and
    output, in two slots: before and after its sample in a step), their base times,
    degrees and current slot (in two buffers), and ``[span, K]``: the longest interval
    between two samples, and the degree (:func:`._hold.series_degree`). Without jitter,
    or where the series would not be short or its arrays not fit in memory: placeholders
    and ``K = 0``, and each read is summed by Taylor's series on its own."""
    h, jitter, norm = float(k.prm[0]), float(k.prm[1]), float(k.prm[3])
    span = h + jitter
    K = series_degree(k.maps[2][:n, :n], norm, span) if jitter > 0.0 else 0
    if K and not fits(8.0 * N * 2 * (K + 1) * (n + p)):
        K = 0
    rows = N if K else 1
    return (np.zeros((rows, 2, K + 1, n)), np.zeros((rows, 2, K + 1, p)),
            np.zeros((rows, 2)), np.zeros((rows, 2), dtype=np.int64),
            np.zeros((2, rows), dtype=np.int64), np.array([span, float(K)]))  # fmt: skip


class Sampled(
    CompiledMethod,
    name="ZOH",
    generated=(),
    kernels=("_natural", "_hold", "_streams", "_clocked", "_sampled"),
):
    """The sampled-data loop with zero-order holds, exactly."""

    def work(self, setup: Setup, module: Any, params: Any, rtol: float, atol: float) -> Any:
        k = clocked_parts(setup)
        N, n, m = k.x0.shape[0], setup.n, setup.m
        p, g, nc = k.gains[7].shape[0], k.G0.shape[1], k.xc0.shape[1]
        zero = np.zeros(N)
        state = (two(k.x0), two(k.xc0), two(k.xc0), two(k.S0), two(k.G0),
                 two(zero), two(zero), two(k.rng), two(np.zeros((N, m))))  # fmt: skip
        # each agent's sample time in the step (inf: none), the samples' order, its state
        # and output there, Taylor's terms, ζ̄, ζ̂, a neighbour's state, records' scratch,
        # each agent's measurement noise at its sample
        scr = (np.full(N, np.inf), np.zeros(N, dtype=np.int64), np.zeros((1, N, n)),
               np.zeros((N, p)), np.zeros((3, n)), np.zeros(p), np.zeros(g), np.zeros((1, n)),
               np.zeros((N, nc)), np.zeros((N, n)), np.zeros((N, p)))  # fmt: skip
        fixed = fixed_maps(k.maps[2], n, k.gains[7], k.prm[0], setup.sampling, k.graphs)
        work = (state, k.maps, k.gains, k.net, k.prm, np.zeros(1), scr, k.reads, fixed,
                series_parts(k, N, n, p))  # fmt: skip
        module.first_samples(work)
        return work, float(setup.t_final)

    def rows(self, work: Any, st: Any) -> Any:
        state, net, prm = work[0], work[3], work[4]
        c = int(st[CUR])
        X, xc = state[0][c], state[1][c]
        n = X.shape[1]
        chi = xc[:, -n:]
        out = [chi, X - chi]
        if prm[2]:
            N = X.shape[0]
            Lbar = sparse.csr_array((net[2], net[1], net[0]), shape=(N, N))
            out.append(xc[:, :n] - Lbar @ chi)
        return np.ascontiguousarray(np.hstack(out))

    def order(self, options: Any) -> Any:
        """Agents that sample at different times are kept in the order of their offsets,
        so that a step's samples run through memory in order."""
        offsets = options.sampling.offsets
        if offsets.size > 1 and np.ptp(offsets) > 0:
            return np.argsort(offsets, kind="stable").astype(np.int64)
        return None

    def nfev(self, st: Any, n_steps: int, n_rejected: int) -> int:
        return 0


# --- kernel ---


@njit(cache=True, inline="always")
def full_period(prm, t, t_end):
    """Whether (t, t_end] is a full period ``(k h, (k + 1) h]`` of a clock without jitter,
    whose intervals' maps are fixed (see :func:`._hold.fixed_maps`)."""
    period = prm[0]
    k = round(t / period)
    return (prm[1] == 0.0 and abs(t - k * period) <= 1e-9 * period
            and abs(t_end - t - period) <= 1e-12 * period)  # fmt: skip


@njit(cache=True)
def sample_window(work, c, d, t, t_end):
    """Every sample in (t, t_end] (from t = 0: in [0, 0]), in two passes over the agents
    due, in any order. First each is advanced to its own sample and publishes (into
    buffer d), and draws its noise there and its disturbance (process noise) for the
    interval that starts. Then each reads and updates: it sees every neighbour at its
    own instant, from the neighbour's sample where that came before it (the ``Xe`` row,
    and its new message; agents sampling at one instant all publish before any of them
    reads), else from the step's start in buffer c (and its old message)."""
    X, Cx, Q, S, G, tn, kc, rng, Wd = work[0]
    Fc, Hc, Ec, Cout, lev = work[2][4:]
    iota = work[3][3]
    ptr, indices, data, starts, rd = work[7]
    failing, sigma, process = rd[1], rd[2], rd[3]
    ev, order, _, Ye, term, zb, zh, xj, _, _, Nz = work[6]
    Xe = work[6][2][0]
    mp, prm = work[1], work[4]
    phi, gam, aug = mp[0], mp[1], mp[2]
    Po, Go, _, _, CPe, CGe = work[8]
    Zp, Yp, Tb, Dg, slot, sp = work[9]
    series = sp[1] > 0.0
    E3 = work[6][2]
    N = X.shape[1]
    fixed = full_period(prm, t, t_end)
    n, m, g, p = X.shape[2], S.shape[2], G.shape[2], Cout.shape[0]
    slack = 1e-12 * max(1.0, abs(t_end))
    count = 0
    for i in range(N):
        ev[i] = due(tn, c, i, t_end, slack)
        if ev[i] < np.inf:
            order[count] = i
            count += 1
    for a in range(count):  # each at its sample: its state, output and message
        i = order[a]
        s = ev[i]
        if fixed:
            held_k(Po, Go, i, S, Wd, X, c, i, c, Xe, i)
        elif series:
            sl = slot[c, i]
            state_series(Zp, Dg, i, sl, s - Tb[i, sl], Xe, i)
        else:
            plant_at(phi, gam, aug, prm, S, Wd, term, X, c, i, s - t, c, Xe, i)
        for r in range(p):
            v = 0.0
            for q in range(n):
                v += Cout[r, q] * Xe[i, q]
            Ye[i, r] = v
        publish(Fc, Hc, Ec, lev, Q, Cx, S, G, d, i, d)
        if sigma > 0.0:
            for r in range(p):
                Nz[i, r] = sigma * normal(rng[d], i)
        if process > 0.0:
            for r in range(m):
                Wd[d, i, r] = process * normal(rng[d], i)
        if series:  # its coefficients from this sample, in its other slot
            sl = 1 - slot[c, i]
            build_series(aug, Cout, Xe[i], S, Wd, d, i, sp[0], Zp.shape[2] - 1, Zp, Yp, Dg, sl)
            Tb[i, sl] = s
            slot[d, i] = sl
    for a in range(count):  # each reads its neighbours at its sample, and updates
        i = order[a]
        s = ev[i]
        tie = 1e-12 * max(1.0, abs(s))
        graph = active_graph(starts, rd[0], s)
        # zeta_bar = iota y_i + sum_j a_ij (y_i - y_j), zeta_hat = sum_j a_ij (xi_i - xi_j)
        for r in range(p):
            zb[r] = iota[i] * Ye[i, r]
        for r in range(g):
            zh[r] = 0.0
        for e in range(ptr[graph, i], ptr[graph, i + 1]):
            if failing > 0.0 and uniform(rng[d], i, 2) < failing:
                continue  # the link is down at this sample
            j = indices[e]
            w = data[e]
            sj = ev[j]
            b = d
            if abs(sj - s) <= tie:
                for r in range(p):
                    zb[r] += w * (Ye[i, r] - Ye[j, r])
            elif fixed and sj < s:  # y_j = C (P x_j + G u_j) after j's sample
                for r in range(p):
                    v = 0.0
                    for q in range(n):
                        v += CPe[e, r, q] * Xe[j, q]
                    for q in range(m):
                        v += CGe[e, r, q] * (S[d, j, q] + Wd[d, j, q])
                    zb[r] += w * (Ye[i, r] - v)
            elif series:  # from j's sample where it came first, else from its last
                b = d if sj < s else c
                sl = slot[b, j]
                for r in range(p):
                    zb[r] += w * (Ye[i, r] - output_series(Yp, Dg, j, sl, s - Tb[j, sl], r))
            else:
                if sj < s:
                    plant_at(phi, gam, aug, prm, S, Wd, term, E3, 0, j, s - sj, d, xj, 0)
                else:  # j samples later: from the step's start
                    b = c
                    if fixed:  # as agent i
                        held_k(Po, Go, i, S, Wd, X, c, j, c, xj, 0)
                    else:
                        plant_at(phi, gam, aug, prm, S, Wd, term, X, c, j, s - t, c, xj, 0)
                for r in range(p):
                    v = 0.0
                    for q in range(n):
                        v += Cout[r, q] * xj[0, q]
                    zb[r] += w * (Ye[i, r] - v)
            for r in range(g):
                zh[r] += w * (G[d, i, r] - G[b, j, r])
        read_done(work, Cx, S, Q, Nz, kc, tn, rng, zb, zh, d, i)


@njit(cache=True)
def first_samples(work):
    """The first sample times (offsets and jitter) and the samples at t = 0."""
    first_times(work[0][5], work[0][7], work[3][4], work[4][1])
    Zp, Yp, _, Dg, _, sp = work[9]  # base times and slots start at 0
    if sp[1] > 0.0:  # every agent's coefficients from t = 0, its first input held
        X, S, Wd = work[0][0], work[0][3], work[0][8]
        aug, Cout, K = work[1][2], work[2][7], Zp.shape[2] - 1
        for i in range(X.shape[1]):
            build_series(aug, Cout, X[0, i], S, Wd, 0, i, sp[0], K, Zp, Yp, Dg, 0)
    sample_window(work, 0, 0, 0.0, 0.0)


@njit(cache=True)
def attempt(work, st, ctl, h, PR):
    """The samples in the step, each agent advanced exactly to its own (two passes, see
    :func:`sample_window`); then every agent at the step's end."""
    X, Cx, Q, S, G, tn, kc, rng, Wd = work[0]
    ev, term = work[6][0], work[6][4]
    mp, prm = work[1], work[4]
    phi, gam, aug = mp[0], mp[1], mp[2]
    c = int(st[CUR])
    d = 1 - c
    t = work[5][0]
    N = X.shape[1]
    for a in (Cx, Q, S, G, Wd, rng):
        carry(a, c, d)
    carry(tn, c, d)
    carry(kc, c, d)
    Zp, Tb, Dg, slot, series = work[9][0], work[9][2], work[9][3], work[9][4], work[9][5][1] > 0
    if series:
        carry(slot, c, d)
    sample_window(work, c, d, t, t + h)
    E3 = work[6][2]
    Xd = X[d]
    Pend, Gend = work[8][2], work[8][3]
    fixed = full_period(prm, t, t + h)
    big = 0.0
    for i in range(N):
        if fixed:  # every agent sampled, o_i before the end
            held_k(Pend, Gend, i, S, Wd, E3, 0, i, d, Xd, i)
        elif series:
            sl = slot[d, i]
            state_series(Zp, Dg, i, sl, t + h - Tb[i, sl], Xd, i)
        elif ev[i] <= t + h:
            plant_at(phi, gam, aug, prm, S, Wd, term, E3, 0, i, t + h - ev[i], d, Xd, i)
        else:
            plant_at(phi, gam, aug, prm, S, Wd, term, X, c, i, h, c, Xd, i)
        for q in range(X.shape[2]):
            big = max(big, abs(X[d, i, q]))
        for q in range(Q.shape[2]):
            big = max(big, abs(Q[d, i, q]))
    return (0.0 if big < 1e300 else np.inf), big


@njit(cache=True)
def rows_at(work, st, x, h, out, PR):
    """The rows at fraction x of the step: each agent exact from its last sample (in the
    step, or before it), its controller held since. A time within rounding of an agent's
    sample is after it (where its controller has jumped)."""
    X, Cx, S, Wd = work[0][0], work[0][1], work[0][3], work[0][8]
    indptr, indices, data = work[3][0], work[3][1], work[3][2]
    partial = work[4][2] != 0.0
    ev, term, Cs, Xs = work[6][0], work[6][4], work[6][8], work[6][9]
    mp, prm = work[1], work[4]
    phi, gam, aug = mp[0], mp[1], mp[2]
    c = int(st[CUR])
    d = 1 - c
    t = work[5][0]
    if x >= 1.0:
        to_rows(X[d], Cx[d], partial, indptr, indices, data, out)
        return
    tm = t + x * h
    slack = 1e-12 * max(1.0, abs(tm))
    E3 = work[6][2]
    Zp, Tb, Dg, slot, series = work[9][0], work[9][2], work[9][3], work[9][4], work[9][5][1] > 0
    for i in range(X.shape[1]):
        if series:
            b = d if ev[i] <= tm + slack else c
            sl = slot[b, i]
            state_series(Zp, Dg, i, sl, max(tm - Tb[i, sl], 0.0), Xs, i)
        elif ev[i] <= tm + slack:
            plant_at(phi, gam, aug, prm, S, Wd, term, E3, 0, i, max(tm - ev[i], 0.0), d, Xs, i)
            b = d
        else:
            plant_at(phi, gam, aug, prm, S, Wd, term, X, c, i, x * h, c, Xs, i)
            b = c
        for q in range(Cx.shape[2]):
            Cs[i, q] = Cx[b, i, q]
    to_rows(Xs, Cs, partial, indptr, indices, data, out)
