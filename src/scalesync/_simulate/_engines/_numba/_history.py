"""The history of a delayed run: accepted points with their derivatives, in a ring buffer.

``hist = (Ht, Hy, Hf, info)``: times, states and derivatives of the newest ``info[1]``
points, the newest at ``info[0]``; ``info[2]`` is set once an entry was dropped. A past
state is read by cubic Hermite interpolation, the initial state before ``t = 0``.
Everything after the ``kernel`` line is kernel code (see :mod:`._cache`).
"""

from __future__ import annotations

from numba import njit

__all__: list[str] = []

# --- kernel ---


@njit(cache=True, inline="always")
def hermite_weights(x):
    """The cubic Hermite basis at fraction x: weights of y0, h f0, y1 and h f1."""
    x2 = x * x
    x3 = x2 * x
    return 2.0 * x3 - 3.0 * x2 + 1.0, x3 - 2.0 * x2 + x, -2.0 * x3 + 3.0 * x2, x3 - x2


@njit(cache=True)
def hermite(hist, s, i, z0, out):
    """Agent i's state at time s: the initial state before 0, else the cubic Hermite
    interpolant of the history's entries around s (the newest one past them)."""
    Ht, Hy, Hf, info = hist
    S = out.size
    count = info[1]
    if s <= 0.0 or count == 0:
        for q in range(S):
            out[q] = z0[i, q]
        return
    L = Ht.size
    head = info[0]  # the newest entry
    oldest = (head - count + 1) % L
    if s >= Ht[head] or s <= Ht[oldest]:  # the newest point, or a lost entry (flagged)
        at = head if s >= Ht[head] else oldest
        for q in range(S):
            out[q] = Hy[at, i, q]
        return
    lo, hi = 0, count - 1  # positions from the oldest: Ht[pos lo] <= s < Ht[pos hi]
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if Ht[(oldest + mid) % L] <= s:
            lo = mid
        else:
            hi = mid
    a = (oldest + lo) % L
    b = (oldest + hi) % L
    h = Ht[b] - Ht[a]
    h00, h10, h01, h11 = hermite_weights((s - Ht[a]) / h)
    for q in range(S):
        out[q] = (
            h00 * Hy[a, i, q] + h10 * h * Hf[a, i, q] + h01 * Hy[b, i, q] + h11 * h * Hf[b, i, q]
        )


@njit(cache=True)
def push(hist, t, Y, F):
    """Keep the point (t, Y, F) as the history's newest entry; flag a lost needed one."""
    Ht, Hy, Hf, info = hist
    L = Ht.size
    head = (info[0] + 1) % L if info[1] > 0 else 0
    if info[1] == L:
        info[2] = 1  # the oldest entry is dropped: history incomplete from here
    info[0] = head
    info[1] = min(info[1] + 1, L)
    Ht[head] = t
    for i in range(Y.shape[0]):
        for q in range(Y.shape[1]):
            Hy[head, i, q] = Y[i, q]
            Hf[head, i, q] = F[i, q]


@njit(cache=True)
def needed(hist, t, largest):
    """Entries the history must keep at time t: those within the largest delay, and one
    before."""
    Ht, _, _, info = hist
    L = Ht.size
    count = info[1]
    keep = 0
    for pos in range(count):
        idx = (info[0] - pos) % L
        keep += 1
        if Ht[idx] <= t - largest:
            break
    return keep
