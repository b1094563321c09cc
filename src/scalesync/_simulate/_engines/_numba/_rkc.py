"""``"RKC"``: damped second-order Runge-Kutta-Chebyshev (Sommeijer, Shampine & Verwer 1997).

Explicit, with ``s`` stages for a stability interval of about ``0.65 s²``, ``s`` chosen each
step from ``rho``, a bound on the spectral radius of the Jacobian: for networks whose
in-degrees make Dormand-Prince's steps small. Records and the event come from the cubic
Hermite interpolant of each step. Everything after the ``kernel`` line is kernel code (see
:mod:`._cache`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit, prange

from ._loop import ATOL, NFEV, RTOL, STAGES, no_accept, no_fit, put, row_error
from ._method import CompiledMethod, Setup
from ._system import PARALLEL, derivative, exchange_row, rkc_stage

__all__ = ["RKC"]


class RKC(CompiledMethod, name="RKC", generated=("rkc_stage",), kernels=("_rkc",)):
    """Damped second-order Runge-Kutta-Chebyshev on the whole state."""

    def work(self, setup: Setup, module: Any, params: Any, rtol: float, atol: float) -> Any:
        W = np.array(setup.rows)
        N, S = W.shape
        c = setup.csr
        F0, F1 = np.empty_like(W), np.empty_like(W)
        G = np.empty((2, N, setup.exchange))
        Ybuf = np.empty((3, N, S))
        module.exchange(W, G[0], params)
        module.derivative(W, G[0], c.indptr, c.indices, c.data, F0, params)
        h0 = module.initial_step(
            W, F0, G[0], Ybuf[0], F1, c.indptr, c.indices, c.data, rtol, atol, params
        )
        work = (W, F0, Ybuf, F1, G, c.indptr, c.indices, c.data, float(setup.rho),
                np.zeros(1, dtype=np.int64))  # fmt: skip
        return work, float(h0)

    def rows(self, work: Any, st: Any) -> Any:
        return np.array(work[0])

    def nfev(self, st: Any, n_steps: int, n_rejected: int) -> int:
        return 2 + int(st[NFEV])


# --- kernel ---

LANDS_ON_RECORDS = False


@njit(cache=True)
def hermite(W, F0, Z, F1, h, x, out):
    """Cubic Hermite interpolant of a step from (W, F0) to (Z, F1) at fraction x."""
    N, S = W.shape
    for i in range(N):
        for q in range(S):
            d = Z[i, q] - W[i, q]
            out[i, q] = (
                W[i, q]
                + x * d
                + x
                * (x - 1.0)
                * ((1.0 - 2.0 * x) * d + (x - 1.0) * h * F0[i, q] + x * h * F1[i, q])
            )


@njit(cache=True, parallel=PARALLEL)
def rkc_first(W, F0, mut1, h, Y1, G, PR):
    """Y1 = W + mut1 h F0 and its exchange."""
    N, S = W.shape
    for i in prange(N):
        for q in range(S):
            Y1[i, q] = W[i, q] + mut1 * h * F0[i, q]
        exchange_row(Y1, G, i, PR)


@njit(cache=True, inline="always")
def attempt(work, st, ctl, h, PR):
    """s stages from W; the candidate is Ybuf[zi[0]] with its derivative F1."""
    W, F0, Ybuf, F1, G, indptr, indices, data, rho, zi = work
    N, S = W.shape
    s = max(2, 1 + int(math.sqrt(1.0 + 1.54 * h * rho)))
    eps = 2.0 / 13.0
    w0 = 1.0 + eps / (s * s)
    T = np.zeros(s + 1)
    dT = np.zeros(s + 1)
    ddT = np.zeros(s + 1)
    T[0], T[1], dT[1] = 1.0, w0, 1.0
    for j in range(2, s + 1):
        T[j] = 2.0 * w0 * T[j - 1] - T[j - 2]
        dT[j] = 2.0 * T[j - 1] + 2.0 * w0 * dT[j - 1] - dT[j - 2]
        ddT[j] = 4.0 * dT[j - 1] + 2.0 * w0 * ddT[j - 1] - ddT[j - 2]
    w1 = dT[s] / ddT[s]
    b = np.zeros(s + 1)
    for j in range(2, s + 1):
        b[j] = ddT[j] / (dT[j] * dT[j])
    b[0] = b[2]
    b[1] = b[2]
    rkc_first(W, F0, b[1] * w1, h, Ybuf[0], G[0], PR)
    p2 = -1  # index of Y_{j-2} in Ybuf; -1: W
    p1 = 0
    g_in = 0
    for j in range(2, s + 1):
        mu = 2.0 * b[j] * w0 / b[j - 1]
        nu = -b[j] / b[j - 2]
        mut = 2.0 * b[j] * w1 / b[j - 1]
        gt = -(1.0 - b[j - 1] * T[j - 1]) * mut
        o = 0
        while o == p1 or o == p2:
            o += 1
        Yj2 = W if p2 < 0 else Ybuf[p2]
        rkc_stage(Ybuf[p1], G[g_in], Yj2, W, F0, Ybuf[o], G[1 - g_in], mu, nu, mut, gt, h,
                  indptr, indices, data, PR)  # fmt: skip
        g_in = 1 - g_in
        p2, p1 = p1, o
    zi[0] = p1
    Z = Ybuf[p1]
    derivative(Z, G[g_in], indptr, indices, data, F1, PR)
    st[NFEV] += s + 1
    if s > st[STAGES]:
        st[STAGES] = s
    atol, rtol = ctl[ATOL], ctl[RTOL]
    acc = 0.0
    big = 0.0
    for i in range(N):
        for q in range(S):
            e = (12.0 * (W[i, q] - Z[i, q]) + 6.0 * h * (F0[i, q] + F1[i, q])) / 15.0
            wn = abs(Z[i, q])
            if not (wn <= big):
                big = wn
            r = e / (atol + rtol * max(abs(W[i, q]), wn))
            acc += r * r
    if not (big < 1e300):
        return np.inf, np.inf
    return math.sqrt(acc / (N * S)), big


accept = no_accept
fit = no_fit


@njit(cache=True, inline="always")
def rows_at(work, st, x, h, out, PR):
    W, F0, Ybuf, F1, _, _, _, _, _, zi = work
    if x == 1.0:
        put(out, Ybuf[zi[0]], 0)
    else:
        hermite(W, F0, Ybuf[zi[0]], F1, h, x, out)


@njit(cache=True, inline="always")
def new_error(work, st):
    return row_error(work[2][work[9][0]])


@njit(cache=True, inline="always")
def commit(work, st):
    W, F0, Ybuf, F1, _, _, _, _, _, zi = work
    put(W, Ybuf[zi[0]], 0)
    put(F0, F1, 0)


@njit(cache=True, inline="always")
def grow(err, rejected):
    return min(10.0, max(0.1, 0.8 * max(err, 1e-10) ** (-1.0 / 3.0)))


@njit(cache=True, inline="always")
def shrink(err):
    return max(0.1, 0.8 * err ** (-1.0 / 3.0))
