"""The history of a delayed run: accepted points with their derivatives, in a ring buffer.

``hist = (Ht, Hy, Hf, info)``: times, states and derivatives of the newest ``info[1]``
points, the newest at ``info[0]``, in a ring of the first ``info[4]`` entries (doubled, up
to the buffer's size, when the points within the largest delay fill it: memory follows
what the run needs); ``info[2]`` is set once an entry was dropped; ``info[3]`` when the
history before ``t = 0`` is in the buffer (its first entries, the last of them at ``0⁻``
and the run's start after it at ``0``). A past state is read by
cubic Hermite interpolation; before ``t = 0``, unless ``info[3]``, it is a given constant
state (the initial state, or zero).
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


@njit(cache=True, inline="always")
def hermite_slopes(x):
    """d/dx of the cubic Hermite basis at fraction x (the interpolant's slope is these
    weights of y0, h f0, y1 and h f1, over h)."""
    return 6.0 * (x * x - x), 3.0 * x * x - 4.0 * x + 1.0, 6.0 * (x - x * x), 3.0 * x * x - 2.0 * x


@njit(cache=True)
def seek(hist, s, loc):
    """Where time s lies in the history, for every agent at once: ``loc = [a, b, w0, w1,
    w2, w3]``, the state at s being ``w0 Hy[a] + w1 Hf[a] + w2 Hy[b] + w3 Hf[b]`` (the
    cubic Hermite interpolant of the entries around s; the newest one past them, the
    oldest before them: a lost entry, flagged); ``a = -1``: before ``t = 0``, a constant
    state (see :func:`state_at`). Of two entries at one time (``0⁻`` and ``0``) a time
    before it reads the first and a time at or after it the second."""
    Ht, _, _, info = hist
    count = info[1]
    if (s <= 0.0 and info[3] == 0) or count == 0:
        loc[0] = -1.0
        return
    L = info[4]
    head = info[0]  # the newest entry
    oldest = (head - count + 1) % L
    if s >= Ht[head] or s <= Ht[oldest]:  # the newest point, or a lost entry (flagged)
        at = head if s >= Ht[head] else oldest
        loc[0], loc[1] = at, at
        loc[2], loc[3], loc[4], loc[5] = 1.0, 0.0, 0.0, 0.0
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
    loc[0], loc[1] = a, b
    loc[2], loc[3], loc[4], loc[5] = h00, h10 * h, h01, h11 * h


@njit(cache=True, inline="always")
def state_at(hist, loc, i, z0, out, k):
    """``out[k]`` = agent i's state at the time :func:`seek` put in ``loc`` (``z0[i]``, the
    constant state, before 0)."""
    _, Hy, Hf, _ = hist
    S = out.shape[1]
    if loc[0] < 0.0:
        for q in range(S):
            out[k, q] = z0[i, q]
        return
    a, b = int(loc[0]), int(loc[1])
    w0, w1, w2, w3 = loc[2], loc[3], loc[4], loc[5]
    for q in range(S):
        out[k, q] = w0 * Hy[a, i, q] + w1 * Hf[a, i, q] + w2 * Hy[b, i, q] + w3 * Hf[b, i, q]


@njit(cache=True)
def push(hist, t, Y, F):
    """Keep the point (t, Y, F) as the history's newest entry; flag a lost needed one."""
    Ht, _, _, info = hist
    L = info[4]
    head = (info[0] + 1) % L if info[1] > 0 else 0
    if info[1] == L:
        info[2] = 1  # the oldest entry is dropped: history incomplete from here
    info[0] = head
    info[1] = min(info[1] + 1, L)
    Ht[head] = t
    renew(hist, Y, F)


@njit(cache=True)
def renew(hist, Y, F):
    """The newest entry's state and derivative become (Y, F) (a step's own entry, as its
    iteration goes on)."""
    _, Hy, Hf, info = hist
    head = info[0]
    for i in range(Y.shape[0]):
        for q in range(Y.shape[1]):
            Hy[head, i, q] = Y[i, q]
            Hf[head, i, q] = F[i, q]


@njit(cache=True)
def drop(hist):
    """Forget the newest entry (a rejected step's own)."""
    info = hist[3]
    info[0] = (info[0] - 1 + info[4]) % info[4]
    info[1] -= 1


@njit(cache=True)
def needed(hist, t, largest):
    """Entries the history must keep at time t: those within the largest delay, and one
    before."""
    Ht, _, _, info = hist
    L = info[4]
    count = info[1]
    keep = 0
    for pos in range(count):
        idx = (info[0] - pos) % L
        keep += 1
        if Ht[idx] <= t - largest:
            break
    return keep


@njit(cache=True)
def make_room(hist, t, largest):
    """Before the point at t is pushed: double the ring when the entries needed at t fill
    it (the entries at positions 0 ... head move past the old end, in order); False when
    they fill the whole buffer (a size of the first ring times a power of 2)."""
    Ht, Hy, Hf, info = hist
    L = info[4]
    if needed(hist, t, largest) < L:
        return True
    if 2 * L > Ht.size:
        return False
    for pos in range(info[0] + 1):  # the ring is full: its oldest entry follows the head
        Ht[L + pos] = Ht[pos]
        Hy[L + pos] = Hy[pos]
        Hf[L + pos] = Hf[pos]
    info[0] += L
    info[4] = 2 * L
    return True
