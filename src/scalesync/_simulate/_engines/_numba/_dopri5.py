"""One Dormand-Prince 5(4) step on rows, with SciPy's step-size control and dense output.

Shared by the methods that step with it (RK45 on the whole state, the multirate method on
the network rows). Its part of the kernel's ``work`` is ``work[0]``, the tuple of
:func:`dp_work`, so that these functions serve as either method's hooks; the current
point is ``Wb[cur]`` and the candidate ``Wb[1 - cur]`` (``cur = st[CUR]``), so accepting a
step swaps no arrays. Everything after the ``kernel``
line is kernel code (see :mod:`._cache`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray
from scipy import integrate

from ._loop import ATOL, CUR, RTOL, put, row_error
from ._method import Setup
from ._sums import dense_weights
from ._system import (
    PARALLEL,
    exchange_row,
    stage1,
    stage2,
    stage3,
    stage4,
    stage5,
    stage6,
)

__all__ = ["dp_work"]

#: SciPy's RK45 tableau.
TABLEAU = (integrate.RK45.A, integrate.RK45.B, integrate.RK45.C, integrate.RK45.E)


def dp_work(setup: Setup, rows: NDArray[np.float64], module: Any, params: Any,
            rtol: float, atol: float) -> tuple[tuple[Any, ...], float]:  # fmt: skip
    """The ``dp`` tuple for ``rows`` (a copy is integrated) and the first step."""
    N, S = rows.shape
    Wb = np.empty((2, N, S))
    Wb[0] = rows
    K = np.empty((7, N, S))
    G = np.empty((2, N, setup.exchange))
    c = setup.csr
    module.exchange(Wb[0], G[0], params)
    module.derivative(Wb[0], G[0], c.indptr, c.indices, c.data, K[0], params)
    h0 = module.initial_step(
        Wb[0], K[0], G[0], Wb[1], K[1], c.indptr, c.indices, c.data, rtol, atol, params
    )
    dp = (
        Wb, K, np.arange(7, dtype=np.int64), G, c.indptr, c.indices, c.data,
        np.array([0, N], dtype=np.int64), np.zeros(1), np.zeros(2),
        np.ascontiguousarray(integrate.RK45.P), float(integrate.RK45.A[1, 0]),
    )  # fmt: skip
    return dp, float(h0)


# --- kernel ---


@njit(cache=True, parallel=PARALLEL)
def first(W, K, slot, a10, h, Y, G, PR):
    """Y = W + h a10 K[slot[0]] and its exchange."""
    N, S = W.shape
    D = K[slot[0]]
    for i in prange(N):
        for q in range(S):
            Y[i, q] = W[i, q] + h * a10 * D[i, q]
        exchange_row(Y, G, i, PR)


@njit(cache=True)
def dense(W, K, slot, P, x, h, out):
    """Dormand-Prince dense output at fraction x of the last step."""
    ns = P.shape[0]
    wts = dense_weights(P, x)[0]
    N, S = W.shape
    for i in range(N):
        for q in range(S):
            acc = 0.0
            for j in range(ns):
                acc += wts[j] * K[slot[j], i, q]
            out[i, q] = W[i, q] + h * acc


@njit(cache=True)
def dp_grow(err, rejected):
    """SciPy's step factor after an accepted Dormand-Prince step (error norm err < 1)."""
    factor = 10.0 if err == 0.0 else min(10.0, 0.9 * err**-0.2)
    return min(1.0, factor) if rejected else factor


@njit(cache=True)
def dp_shrink(err):
    """SciPy's step factor after a rejected Dormand-Prince step (error norm err >= 1)."""
    return max(0.2, 0.9 * err**-0.2)


@njit(cache=True, inline="always")
def dp_attempt(work, st, ctl, h, PR):
    """One Dormand-Prince step of size h from the current point W into the candidate Y,
    the stages in K[slot[0..6]]: (error norm, largest entry of Y)."""
    Wb, K, slot, G, indptr, indices, data, gstart, errsq, status, _, a10 = work[0]
    cur = int(st[CUR])
    W, Y = Wb[cur], Wb[1 - cur]
    first(W, K, slot, a10, h, Y, G[1], PR)
    k0, k1, k2, k3 = K[slot[0]], K[slot[1]], K[slot[2]], K[slot[3]]
    k4, k5, k6 = K[slot[4]], K[slot[5]], K[slot[6]]
    G0, G1 = G[0], G[1]
    csr = (indptr, indices, data, ctl[ATOL], ctl[RTOL], gstart, errsq, status, PR)
    stage1(Y, G1, G0, W, k0, k1, h, *csr)
    stage2(Y, G0, G1, W, k0, k1, k2, h, *csr)
    stage3(Y, G1, G0, W, k0, k1, k2, k3, h, *csr)
    stage4(Y, G0, G1, W, k0, k1, k2, k3, k4, h, *csr)
    # Y becomes the new point; then its derivative and the error estimate
    stage5(Y, G1, G0, W, k0, k1, k2, k3, k4, k5, h, *csr)
    stage6(Y, G0, G1, W, k0, k1, k2, k3, k4, k5, k6, h, *csr)
    if status[1] != 0.0:
        return np.inf, np.inf
    return math.sqrt(errsq[0]), status[0]


@njit(cache=True, inline="always")
def dp_rows_at(work, st, x, h, out, PR):
    """The rows at fraction x of the tried step (x == 1: the candidate itself)."""
    Wb, K, slot, _, _, _, _, _, _, _, P, _ = work[0]
    cur = int(st[CUR])
    if x == 1.0:
        put(out, Wb[1 - cur], 0)
    else:
        dense(Wb[cur], K, slot, P, x, h, out)


@njit(cache=True, inline="always")
def dp_commit(work, st):
    """The candidate becomes the current point; its derivative, the last stage, becomes
    the next step's first (FSAL)."""
    slot = work[0][2]
    st[CUR] = 1.0 - st[CUR]
    k0 = slot[0]
    slot[0] = slot[6]
    slot[6] = k0


@njit(cache=True, inline="always")
def dp_error(work, st):
    """The sync error of the candidate (full rows)."""
    return row_error(work[0][0][1 - int(st[CUR])])
