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
