"""The hooks every sampled-data method shares: its steps are set by the agents' clocks.

A sampled-data loop is exact between samples, so a step is never rejected and carries no
error norm; its size is at most the shortest time between two samples of one agent (the
period less the jitter), so that each agent samples at most once in a step. The
schedule's graph active at a sample is read here too. Everything after the ``kernel``
line is kernel code (see :mod:`._cache`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._loop import CUR
from ._streams import draw

__all__: list[str] = []

# --- kernel ---

LANDS_ON_RECORDS = False


@njit(cache=True, inline="always")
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
def fit(work, t, h):
    """At most the shortest time between two samples of one agent (period - jitter), so
    that each agent samples at most once in a step (``work[4]``: period, jitter, ...;
    ``work[5]``: the step's start)."""
    clock = work[5]
    clock[0] = t
    return min(h, work[4][0] - work[4][1])


@njit(cache=True, inline="always")
def accept(work, st, ctl, h, PR):
    """Nothing to add: the step was exact."""
    return 0.0


@njit(cache=True)
def new_error(work, st):
    """max_i ||x̃_i|| at the step's end (``work[0][0]``: x̃ in two buffers)."""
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
    """The step's end becomes the current point."""
    st[CUR] = 1 - int(st[CUR])


@njit(cache=True, inline="always")
def grow(err, rejected):
    """Steps are set by the clocks, not by an error norm."""
    return 1.0


@njit(cache=True, inline="always")
def shrink(err):
    """Never rejected."""
    return 0.5


@njit(cache=True, inline="always")
def due(tn, c, i, t_end, slack):
    """Agent i's sample time in the step ending at t_end (inf: none); one within rounding
    of the end is at the end."""
    if tn[c, i] > t_end + slack:
        return np.inf
    return t_end if tn[c, i] >= t_end - slack else tn[c, i]


@njit(cache=True, inline="always")
def publish(Fc, Hc, Ec, lev, Q, Cx, S, G, d, i, slot):
    """Agent i samples: the controller state its last read computed (``Q``) becomes its
    ``x_c[k]``, with its input ``σ(F_c x_c[k])`` and its message ``H_c x_c[k] + E_c σ``
    (into ``G[slot, i]``)."""
    nc, m, g = Cx.shape[2], S.shape[2], Hc.shape[0]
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
        G[slot, i, r] = v


@njit(cache=True, inline="always")
def update(gains, Cx, S, zb, zh, Q, d, i, root):
    """Agent i's ``x_c[k+1]`` (into ``Q``) from what it read, by its exact discretization
    (``gains``: A_d, B_d, C_d, D_d of the non-root and root controllers, ...)."""
    Ad, Bd, Cd, Dd = gains[0], gains[1], gains[2], gains[3]
    k = 1 if root else 0
    nc, m = Cx.shape[2], S.shape[2]
    for r in range(nc):
        v = 0.0
        for q in range(nc):
            v += Ad[k, r, q] * Cx[d, i, q]
        for q in range(m):
            v += Bd[k, r, q] * S[d, i, q]
        for q in range(zb.size):
            v += Cd[k, r, q] * zb[q]
        for q in range(zh.size):
            v += Dd[k, r, q] * zh[q]
        Q[d, i, r] = v


@njit(cache=True, inline="always")
def read_done(work, Cx, S, Q, Nz, kc, tn, rng, zb, zh, d, i):
    """Agent i has read its links (``ζ̄`` in zb, ``ζ̂`` in zh): its measurement noise is
    added, its ``x_c[k+1]`` computed, and its next sample time drawn (``work``'s gains,
    network, numbers and reads at the places every sampled loop keeps them)."""
    if work[7][4][2] > 0.0:
        for r in range(zb.size):
            zb[r] += Nz[i, r]
    update(work[2], Cx, S, zb, zh, Q, d, i, work[3][3][i] > 0.0)
    kc[d, i] += 1.0
    tn[d, i] = work[3][4][i] + kc[d, i] * work[4][0] + draw(rng[d], i, work[4][1])


@njit(cache=True)
def first_times(tn, rng, offs, jitter):
    """Each agent's first sample time: its offset and its first jitter."""
    for i in range(tn.shape[1]):
        tn[0, i] = offs[i] + draw(rng[0], i, jitter)


@njit(cache=True)
def carry(a, c, d):
    """a[d] = a[c] for a state kept in two buffers (written out: see ``put``)."""
    b = a.reshape((2, a.size // 2))
    for q in range(b.shape[1]):
        b[d, q] = b[c, q]
