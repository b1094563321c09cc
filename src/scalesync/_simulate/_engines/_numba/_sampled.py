"""``"ZOH"``: the sampled-data loop, exactly: digital controllers and zero-order holds.

Each agent samples every ``period`` from its own offset (plus a random jitter when asked):
at a sample it publishes its message ``ξ[k]`` and applies ``σ(u[k])`` to its agent until
the next one, then reads ``ζ̄[k]`` and ``ζ̂[k]`` and updates its controller by the exact
discretization (:class:`scalesync.DiscreteController`). Agents sampling at the same instant
all publish before any of them reads. What an agent reads comes from the schedule's graph
active at its sample (:class:`scalesync.Switching`), without the links that are down at
that sample, and with its measurement noise (:class:`scalesync.Noise`); each agent draws
its jitter, noise and link failures from its own three streams of Park-Miller's
generator, seeded by the host. Between samples every agent is linear with a held
input, so its state is advanced exactly, ``x̃(t + τ) = exp(A τ) x̃(t) + ∫_0^τ exp(A s) ds
B σ``: one small matrix exponential per distinct interval, nothing integrated.

A step of the shared loop runs from one sample instant to the next (of any agent): with a
common clock that is one period, and every agent samples in it; with offsets or jitter
each distinct instant is a step, which costs ``O(N)`` like a period does. Records between
samples are exact too (the controllers hold their state between samples). Nothing is
rejected: the error norm is 0. States are kept as ``x̃ = x - x_r`` and ``x_c`` per agent,
and turned into the engine's error-coordinate rows for records. Everything after the
``kernel`` line is kernel code (see :mod:`._cache`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit
from scipy import sparse

from ...._design._discrete import discretize
from ._loop import CUR
from ._method import CompiledMethod, Setup
from ._natural import natural_states, to_rows

__all__ = ["Sampled"]


class Sampled(CompiledMethod, name="ZOH", generated=(), kernels=("_natural", "_sampled")):
    """The sampled-data loop with zero-order holds, exactly."""

    def work(self, setup: Setup, module: Any, params: Any, rtol: float, atol: float) -> Any:
        sampling, design = setup.sampling, setup.design
        assert sampling is not None and design is not None and setup.iota is not None
        n, m = setup.n, setup.m
        N = setup.rows.shape[0]
        A, B, C = design.agent.A, design.agent.B, design.agent.C
        p = C.shape[0]
        csr = setup.csr
        x0, xc0 = natural_states(setup)
        h = float(sampling.period)
        ctrl = [discretize(design.controller(root=r), h) for r in (False, True)]
        g = ctrl[0].H_c.shape[0]
        aug = np.zeros((n + m, n + m))
        aug[:n, :n], aug[:n, n:] = A, B
        phi, gam = np.empty((n, n)), np.empty((n, m))
        scratch = (np.empty((n + m, n + m)), np.empty((n + m, n + m)), np.empty((n + m, n + m)))
        module.zoh_into(aug, h, phi, gam, *scratch)

        def two(a: Any) -> Any:
            return np.ascontiguousarray(np.stack([a, a]))

        lev = np.asarray(setup.levels, dtype=np.float64)
        S0 = np.clip(xc0 @ ctrl[0].F_c.T, -lev, lev)
        G0 = xc0 @ ctrl[0].H_c.T + S0 @ ctrl[0].E_c.T
        rng = np.ascontiguousarray(sampling.seeds, dtype=np.float64)  # (N, 3)
        state = (two(x0), two(xc0), two(xc0), two(S0), two(G0),
                 two(np.zeros(N)), two(np.zeros(N)), two(rng), two(np.zeros((N, m))))  # fmt: skip
        maps = (phi, gam, aug, np.empty((n, n)), np.empty((n, m)), *scratch)
        stack = [np.ascontiguousarray(np.stack([getattr(c, k) for c in ctrl]))
                 for k in ("A_d", "B_d", "C_d", "D_d")]  # fmt: skip
        gains = (*stack, ctrl[0].F_c.copy(), ctrl[0].H_c.copy(), ctrl[0].E_c.copy(), C.copy(), lev)
        net = (csr.indptr, csr.indices, csr.data, np.asarray(setup.iota, dtype=np.float64),
               np.asarray(sampling.offsets, dtype=np.float64))  # fmt: skip
        prm = np.array([h, float(sampling.jitter), float(setup.partial)])
        clock = np.array([0.0, 0.0, -1.0])
        scr = (np.empty((N, p)), np.empty(N), np.empty(p), np.empty(g), np.empty((N, n)))
        graphs = [sparse.csr_array(a) for a in sampling.graphs]
        for a in graphs:
            a.sort_indices()
        ptr = np.ascontiguousarray(np.stack([a.indptr.astype(np.int64) for a in graphs]))
        base = np.cumsum([0] + [a.nnz for a in graphs])[:-1].astype(np.int64)
        ptr += base[:, None]
        reads = (ptr, np.concatenate([a.indices for a in graphs]).astype(np.int64),
                 np.concatenate([a.data for a in graphs]).astype(np.float64),
                 np.asarray(sampling.starts, dtype=np.float64),
                 np.array([sampling.cycle, sampling.link_failure, sampling.noise,
                           sampling.process]))  # fmt: skip
        work = (state, maps, gains, net, prm, clock, scr, reads)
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

    def nfev(self, st: Any, n_steps: int, n_rejected: int) -> int:
        return 0


# --- kernel ---

LANDS_ON_RECORDS = False
#: Park-Miller's minimal standard generator, for each agent's jitter: its products stay
#: below 2^47, exact in float64, so the compiled kernel and plain Python draw the same.
MODULUS = 2147483647.0
MULTIPLIER = 48271.0


@njit(cache=True)
def matmul_into(P, Q, out):
    """out = P @ Q for small square matrices, written out."""
    k = P.shape[0]
    for r in range(k):
        for c in range(k):
            acc = 0.0
            for q in range(k):
                acc += P[r, q] * Q[q, c]
            out[r, c] = acc


@njit(cache=True)
def zoh_into(aug, tau, phi, gam, E, T1, T2):
    """phi = exp(A tau) and gam = (integral of exp(A s) over [0, tau]) B, from the
    exponential of aug = [[A, B], [0, 0]] times tau: Taylor's series of degree 18 on a
    scaled matrix of norm at most 1/2 (its remainder is below 1e-22), then squarings."""
    k = aug.shape[0]
    n = phi.shape[0]
    norm = 0.0
    for r in range(k):
        acc = 0.0
        for c in range(k):
            acc += abs(aug[r, c])
        norm = max(norm, acc * tau)
    squarings = 0
    while norm > 0.5:
        norm *= 0.5
        squarings += 1
    scale = tau / 2.0**squarings
    for r in range(k):  # E = I, T1 = the current term
        for c in range(k):
            E[r, c] = 1.0 if r == c else 0.0
            T1[r, c] = E[r, c]
    for j in range(1, 19):
        matmul_into(T1, aug, T2)
        for r in range(k):
            for c in range(k):
                T1[r, c] = T2[r, c] * (scale / j)
                E[r, c] += T1[r, c]
    for _ in range(squarings):
        matmul_into(E, E, T2)
        for r in range(k):
            for c in range(k):
                E[r, c] = T2[r, c]
    for r in range(n):
        for c in range(n):
            phi[r, c] = E[r, c]
        for c in range(k - n):
            gam[r, c] = E[r, n + c]


@njit(cache=True)
def uniform(rng, i, k):
    """The next number of agent i's stream k (0: jitter, 1: noise, 2: links), uniform
    on (0, 1)."""
    rng[i, k] = (rng[i, k] * MULTIPLIER) % MODULUS
    return rng[i, k] / MODULUS


@njit(cache=True)
def draw(rng, i, jitter):
    """The next jitter of agent i, uniform on [0, jitter)."""
    if jitter <= 0.0:
        return 0.0
    return jitter * uniform(rng, i, 0)


@njit(cache=True)
def normal(rng, i):
    """A standard normal number from agent i's noise stream (Box-Muller)."""
    u1 = uniform(rng, i, 1)
    u2 = uniform(rng, i, 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@njit(cache=True)
def active_graph(starts, cycle, t):
    """The schedule's graph at time t (pieces from ``starts``, cycling when cycle > 0)."""
    tau = t
    if cycle > 0.0:
        tau = t - cycle * math.floor(t / cycle)
        if cycle - tau <= 1e-12 * max(1.0, abs(t)):
            tau = 0.0
    k = 0
    slack = 1e-12 * max(1.0, abs(t))
    for q in range(starts.size):
        if starts[q] <= tau + slack:
            k = q
    return k


@njit(cache=True)
def sample(work, d, t):
    """Every agent whose sample falls at t (in buffer d) publishes, then reads and updates;
    its plant's disturbance (process noise) is drawn for the interval that starts."""
    X, Cx, Q, S, G, tn, kc, rng, Wd = work[0]
    Ad, Bd, Cd, Dd, Fc, Hc, Ec, Cout, lev = work[2]
    iota, offs = work[3][3], work[3][4]
    ptr, indices, data, starts, rd = work[7]
    failing, sigma, process = rd[1], rd[2], rd[3]
    period, jitter = work[4][0], work[4][1]
    Y, due, zb, zh = work[6][0], work[6][1], work[6][2], work[6][3]
    N = X.shape[1]
    n, nc, m, g, p = X.shape[2], Cx.shape[2], S.shape[2], G.shape[2], Y.shape[1]
    slack = 1e-12 * max(1.0, abs(t))
    count = 0
    for i in range(N):
        due[i] = 0.0
        if tn[d, i] <= t + slack:
            due[i] = 1.0
            count += 1
            for q in range(nc):
                Cx[d, i, q] = Q[d, i, q]
            for r in range(m):
                u = 0.0
                for q in range(nc):
                    u += Fc[r, q] * Cx[d, i, q]
                S[d, i, r] = min(max(u, -lev[r]), lev[r])
            for r in range(g):
                v = 0.0
                for q in range(nc):
                    v += Hc[r, q] * Cx[d, i, q]
                for q in range(m):
                    v += Ec[r, q] * S[d, i, q]
                G[d, i, r] = v
    if count == 0:
        return
    for i in range(N):
        for r in range(p):
            v = 0.0
            for q in range(n):
                v += Cout[r, q] * X[d, i, q]
            Y[i, r] = v
    graph = active_graph(starts, rd[0], t)
    for i in range(N):
        if due[i] == 0.0:
            continue
        # zeta_bar = iota y_i + sum_j a_ij (y_i - y_j), zeta_hat = sum_j a_ij (xi_i - xi_j)
        for r in range(p):
            zb[r] = iota[i] * Y[i, r]
        for r in range(g):
            zh[r] = 0.0
        for e in range(ptr[graph, i], ptr[graph, i + 1]):
            if failing > 0.0 and uniform(rng[d], i, 2) < failing:
                continue  # the link is down at this sample
            j = indices[e]
            w = data[e]
            for r in range(p):
                zb[r] += w * (Y[i, r] - Y[j, r])
            for r in range(g):
                zh[r] += w * (G[d, i, r] - G[d, j, r])
        if sigma > 0.0:
            for r in range(p):
                zb[r] += sigma * normal(rng[d], i)
        if process > 0.0:
            for r in range(m):
                Wd[d, i, r] = process * normal(rng[d], i)
        k = 1 if iota[i] > 0.0 else 0
        for r in range(nc):
            v = 0.0
            for q in range(nc):
                v += Ad[k, r, q] * Cx[d, i, q]
            for q in range(m):
                v += Bd[k, r, q] * S[d, i, q]
            for q in range(p):
                v += Cd[k, r, q] * zb[q]
            for q in range(g):
                v += Dd[k, r, q] * zh[q]
            Q[d, i, r] = v
        kc[d, i] += 1.0
        tn[d, i] = offs[i] + kc[d, i] * period + draw(rng[d], i, jitter)


@njit(cache=True)
def next_sample(work, c):
    """The earliest next sample of any agent (buffer c)."""
    tn = work[0][5]
    first = np.inf
    for i in range(tn.shape[1]):
        first = min(first, tn[c, i])
    return first


@njit(cache=True)
def first_samples(work):
    """The first sample times (offsets and jitter), the samples at t = 0, the next one."""
    tn, rng = work[0][5], work[0][7]
    offs = work[3][4]
    jitter = work[4][1]
    for i in range(tn.shape[1]):
        tn[0, i] = offs[i] + draw(rng[0], i, jitter)
    sample(work, 0, 0.0)
    work[5][1] = next_sample(work, 0)


@njit(cache=True)
def advance_plants(work, c, tau, out):
    """out = the agents' x̃ a time tau after the point in buffer c (inputs held)."""
    X, S, Wd = work[0][0], work[0][3], work[0][8]
    phi, gam, aug, pt, gt, E, T1, T2 = work[1]
    period = work[4][0]
    if abs(tau - period) <= 1e-12 * period:
        P, Gm = phi, gam
    else:
        zoh_into(aug, tau, pt, gt, E, T1, T2)
        P, Gm = pt, gt
    n, m = X.shape[2], S.shape[2]
    for i in range(X.shape[1]):
        for r in range(n):
            v = 0.0
            for q in range(n):
                v += P[r, q] * X[c, i, q]
            for q in range(m):
                v += Gm[r, q] * (S[c, i, q] + Wd[c, i, q])
            out[i, r] = v


@njit(cache=True)
def fit(work, t, h):
    """The step ends at the next sample instant (or earlier, where the loop says)."""
    clock = work[5]
    clock[0] = t
    gap = clock[1] - t
    return min(h, gap) if gap > 0.0 else h


@njit(cache=True)
def attempt(work, st, ctl, h, PR):
    """Hold every input over h, then sample the agents due at the step's end."""
    X, Cx, Q, S, G, tn, kc, rng, Wd = work[0]
    c = int(st[CUR])
    d = 1 - c
    advance_plants(work, c, h, X[d])
    N = X.shape[1]
    for i in range(N):
        for q in range(Cx.shape[2]):
            Cx[d, i, q] = Cx[c, i, q]
            Q[d, i, q] = Q[c, i, q]
        for q in range(S.shape[2]):
            S[d, i, q] = S[c, i, q]
            Wd[d, i, q] = Wd[c, i, q]
        for q in range(G.shape[2]):
            G[d, i, q] = G[c, i, q]
        tn[d, i] = tn[c, i]
        kc[d, i] = kc[c, i]
        for q in range(rng.shape[2]):
            rng[d, i, q] = rng[c, i, q]
    sample(work, d, work[5][0] + h)
    big = 0.0
    for i in range(N):
        for q in range(X.shape[2]):
            big = max(big, abs(X[d, i, q]))
        for q in range(Q.shape[2]):
            big = max(big, abs(Q[d, i, q]))
    return (0.0 if big < 1e300 else np.inf), big


@njit(cache=True, inline="always")
def accept(work, st, ctl, h, PR):
    """Nothing to add: the step was exact."""
    return 0.0


@njit(cache=True)
def rows_at(work, st, x, h, out, PR):
    """The rows at fraction x of the step: exact agents, controllers held. A time within
    rounding of the step's end is its end (where the sampled controllers have jumped)."""
    X, Cx = work[0][0], work[0][1]
    indptr, indices, data = work[3][0], work[3][1], work[3][2]
    partial = work[4][2] != 0.0
    c = int(st[CUR])
    if (1.0 - x) * h <= 1e-12 * max(1.0, abs(work[5][0] + h)):
        to_rows(X[1 - c], Cx[1 - c], partial, indptr, indices, data, out)
        return
    Xs = work[6][4]
    advance_plants(work, c, x * h, Xs)
    to_rows(Xs, Cx[c], partial, indptr, indices, data, out)


@njit(cache=True)
def new_error(work, st):
    """max_i ||x̃_i|| at the step's end."""
    X = work[0][0]
    d = 1 - int(st[CUR])
    worst = 0.0
    for i in range(X.shape[1]):
        acc = 0.0
        for q in range(X.shape[2]):
            acc += X[d, i, q] * X[d, i, q]
        worst = max(worst, acc)
    return math.sqrt(worst)


@njit(cache=True)
def commit(work, st):
    """The step's end becomes the current point; find the next sample instant."""
    c = 1 - int(st[CUR])
    st[CUR] = c
    work[5][1] = next_sample(work, c)


@njit(cache=True, inline="always")
def grow(err, rejected):
    """Steps are set by the clocks, not by an error norm."""
    return 1.0


@njit(cache=True, inline="always")
def shrink(err):
    """Never rejected."""
    return 0.5
