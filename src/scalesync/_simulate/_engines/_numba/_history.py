"""The history of a delayed run: accepted points with their derivatives, in a ring buffer.

``hist = (Ht, Hy, Hf, info)``: times, states and derivatives of the newest ``info[1]``
points, the newest at ``info[0]``, in a ring of the first ``info[4]`` entries (a power
of 2, doubled up to the buffer's size when the points within the largest delay fill it:
memory follows what the run needs); ``info[2]`` is set once an entry was dropped;
``info[3]`` when the history before ``t = 0`` is in the buffer (its first entries, the
last of them at ``0⁻`` and the run's start after it at ``0``). A past state is read by
cubic Hermite interpolation; before ``t = 0``, unless ``info[3]``, it is a constant: the
initial state (the entry at ``0``), or zero when ``info[5]``. Every read is the same
branch-free sum of four entries' rows, which keeps the pass over the agents tight; a
pass whose times differ (a delay per link or per agent) places them through a table of
the few pieces of the history they lie in (:func:`window`, :func:`place`).
Everything after the ``kernel`` line is kernel code (see :mod:`._cache`).
"""

from __future__ import annotations

import os

import numpy as np
from numba import njit

__all__ = ["HISTORY_BYTES"]


def _memory() -> int:
    """This machine's memory in bytes (0 where the system does not say)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return 0


#: The history buffer holds at most this many bytes (its entries: the accepted points
#: within the largest delay, each with its derivative): an eighth of the machine's memory,
#: and at least 512 MiB. Its pages are touched only as entries are written.
HISTORY_BYTES = max(512 * 2**20, _memory() // 8)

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


#: A reader's hint (the entry it found last) is walked forward at most this many entries
#: before the search falls back to bisection.
WALK = 4


@njit(cache=True, inline="always")
def piece(hist, s, hint):
    """The piece of the history that time s lies in: ``(a, b, t0, ih, h, cubic, c)``, the
    state on it being ``w0 Hy[a] + w1 Hf[a] + w2 Hy[b] + w3 Hf[b]`` with the cubic
    Hermite weights at ``x = (s - t0) ih`` times ``cubic`` (and ``h``: the entries' time
    step), plus ``c`` on ``w0`` (see :func:`seek`)."""
    Ht, _, _, info = hist
    count = info[1]
    mask = info[4] - 1  # the ring's size is a power of 2: ``& mask`` is ``% size``
    head = info[0]  # the newest entry
    oldest = (head - count + 1) & mask
    constant = s <= 0.0 and info[3] == 0
    if constant or s >= Ht[head] or s <= Ht[oldest]:  # also the newest point, or a lost
        at = oldest if constant or s < Ht[head] else head  # entry (flagged)
        return at, at, 0.0, 0.0, 0.0, 0.0, 0.0 if constant and info[5] != 0 else 1.0
    # positions from the oldest: Ht[pos lo] <= s < Ht[pos lo + 1]
    lo = -1
    if hint >= 0:
        pos = (hint - oldest) & mask
        if pos < count - 1 and Ht[hint] <= s:
            for _ in range(WALK):
                if s < Ht[(oldest + pos + 1) & mask]:
                    lo = pos
                    break
                pos += 1
    if lo < 0:
        lo, hi = 0, count - 1
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if Ht[(oldest + mid) & mask] <= s:
                lo = mid
            else:
                hi = mid
    a = (oldest + lo) & mask
    b = (oldest + lo + 1) & mask
    h = Ht[b] - Ht[a]
    return a, b, Ht[a], 1.0 / h, h, 1.0, 0.0


@njit(cache=True, inline="always")
def weights(a, b, t0, ih, h, cubic, c, s):
    """The place ``(a, b, w0, w1, w2, w3)`` of time s on the piece that :func:`piece`
    found."""
    h00, h10, h01, h11 = hermite_weights((s - t0) * ih)
    return a, b, cubic * h00 + c, cubic * h10 * h, cubic * h01, cubic * h11 * h


@njit(cache=True)
def seek(hist, s, hint):
    """Where time s lies in the history, for every agent at once: ``(a, b, w0, w1, w2,
    w3)``, the state at s being ``w0 Hy[a] + w1 Hf[a] + w2 Hy[b] + w3 Hf[b]`` (the cubic
    Hermite interpolant of the entries around s; the newest one past them, the oldest
    before them: a lost entry, flagged). Before ``t = 0`` a constant history is the entry
    at ``0`` (the oldest, as every entry is needed until ``t`` passes the largest delay)
    times 1, or times 0 for a zero history. Of two entries at one time (``0⁻`` and
    ``0``) a time before it reads the first and a time at or after it the second. The
    history holds at least the entry at ``0``. ``hint``: an entry found before for an
    earlier time (a reader's last ``a``; -1: none), from which the entries are walked
    forward; a stale one (no longer held, or past s) is ignored."""
    a, b, t0, ih, h, cubic, c = piece(hist, s, hint)
    return weights(a, b, t0, ih, h, cubic, c, s)


#: A pass whose delayed times lie on at most this many pieces of the history reads them
#: through a table of the pieces (:func:`window`); else each time is sought on its own.
PIECES = 8


@njit(cache=True)
def window(hist, s_lo, s_hi, win):
    """Tabulate the pieces of the history that times in ``[s_lo, s_hi]`` lie in:
    ``win[0, k]`` the time from which piece k holds, ``win[1:, k]`` its ``(a, b, t0, ih,
    h, cubic, c)`` (see :func:`piece`). Returns their number, or 0 (the table unusable)
    when they are more than ``PIECES``. A time's piece is then the number of starts after
    the first at or below it (:func:`place`), without a branch."""
    Ht, _, _, info = hist
    mask = info[4] - 1
    oldest = (info[0] - info[1] + 1) & mask
    s = s_lo
    for k in range(PIECES):
        a, b, t0, ih, h, cubic, c = piece(hist, s, -1)
        win[0, k] = -np.inf if k == 0 else s
        win[1, k], win[2, k], win[3, k], win[4, k] = a, b, t0, ih
        win[5, k], win[6, k], win[7, k] = h, cubic, c
        if cubic != 0.0:  # a step between two entries: the next piece starts at the later
            s = Ht[b]
        elif s <= 0.0 and info[3] == 0:  # the constant before 0: the next, just past 0
            s = 5e-324
        elif s < Ht[info[0]]:  # at or before the oldest entry (lost): the next, past it
            s = np.nextafter(Ht[oldest], np.inf)
        else:  # at or past the newest entry: the last piece
            s = np.inf
        if s > s_hi:
            return k + 1
    return 0


@njit(cache=True, inline="always")
def cubic_piece(win, pieces):
    """``(a, b, t0, ih, h)`` of the one cubic piece that the table of :func:`window`
    holds (its state at s: the cubic Hermite interpolant of entries a and b at
    ``x = (s - t0) ih``, their time step h); ``a = -1`` when the table holds more
    pieces, or a constant one."""
    a, b, t0, ih, h, cubic, c = win[1:, 0]
    if pieces == 1 and cubic == 1.0 and c == 0.0:
        return int(a), int(b), t0, ih, h
    return -1, -1, t0, ih, h


@njit(cache=True, inline="always")
def place(win, pieces, s):
    """The place ``(a, b, w0, w1, w2, w3)`` of time s (as :func:`seek`'s) from the table
    of :func:`window` (of ``pieces`` pieces)."""
    k = 0
    for q in range(1, pieces):
        k += win[0, q] <= s
    return weights(int(win[1, k]), int(win[2, k]), win[3, k], win[4, k], win[5, k],
                   win[6, k], win[7, k], s)  # fmt: skip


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
