"""The sums of a Dormand-Prince step on a whole state (method ``"DDE"``, :mod:`._delayed`;
the dense output's weights also for :mod:`._dopri5`).

Each sum is contiguous passes over the state, one a stage: Numba vectorizes such a pass,
where a loop over the stages within each entry is several times slower. Everything after
the ``kernel`` line is kernel code (see :mod:`._cache`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__: list[str] = []

# --- kernel ---


@njit(cache=True)
def combine(W, K, weights, s, h, out):
    """out = W + h Σ_{j < s} weights[j] K[j] (a stage's point or the step's end): the sum
    in contiguous passes, one a stage."""
    weighted(K, weights, s, out)
    M = W.size
    w, o = W.reshape(M), out.reshape(M)
    for x in range(M):
        o[x] = w[x] + h * o[x]


@njit(cache=True)
def weighted(K, weights, s, out):
    """out = Σ_{j < s} weights[j] K[j], in contiguous passes, one a stage."""
    M = out.size
    o, k = out.reshape(M), K.reshape(K.shape[0], M)
    c = weights[0]
    for x in range(M):
        o[x] = c * k[0, x]
    for j in range(1, s):
        c = weights[j]
        for x in range(M):
            o[x] += c * k[j, x]


@njit(cache=True)
def dense_weights(P, x):
    """The weights of the stages in Dormand-Prince's dense output at fraction x of the
    step (``P``, SciPy's ``RK45.P``): y(t + x h) = y + h Σ_j b_j K_j, y' = Σ_j v_j K_j."""
    b, v = np.zeros(P.shape[0]), np.zeros(P.shape[0])
    for j in range(P.shape[0]):
        power = 1.0  # x^k
        for k in range(P.shape[1]):
            v[j] += (k + 1) * P[j, k] * power
            power *= x
            b[j] += P[j, k] * power
    return b, v


@njit(cache=True, inline="always")
def scale(w, y, rtol, atol):
    """The error norm's scale of one entry, from its value at the step's start and end."""
    return atol + rtol * max(abs(w), abs(y))


@njit(cache=True)
def error_norm(W, new, err, h, rtol, atol):
    """The RMS of h err scaled by atol + rtol max(|W|, |new|), and max |new| (both inf
    where new is not finite)."""
    M = W.size
    w, y, e = W.reshape(M), new.reshape(M), err.reshape(M)
    errsq = 0.0
    big = 0.0
    for x in range(M):
        wn = abs(y[x])
        if not (wn <= big):
            big = wn
        r = h * e[x] / scale(w[x], y[x], rtol, atol)
        errsq += r * r
    if not (big < 1e300):
        return np.inf, big
    return math.sqrt(errsq / M), big


@njit(cache=True)
def step_error(W, new, K, E, h, rtol, atol, err):
    """The error norm of a step of h from W to ``new`` with the stages ``K`` and the
    error weights ``E`` (``err``: scratch), and max |new| (:func:`error_norm`)."""
    weighted(K, E, K.shape[0], err)
    return error_norm(W, new, err, h, rtol, atol)


@njit(cache=True)
def moved(W, new, P, rtol, atol):
    """The RMS of new - P scaled by atol + rtol max(|W|, |new|); P becomes new."""
    M = W.size
    w, y, p = W.reshape(M), new.reshape(M), P.reshape(M)
    change = 0.0
    for x in range(M):
        r = (y[x] - p[x]) / scale(w[x], y[x], rtol, atol)
        change += r * r
        p[x] = y[x]
    return math.sqrt(change / M)
