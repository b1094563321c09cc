"""The held plant: an agent's state after an interval with its input held, exactly.

Between samples an agent is linear with a constant input, ``x̃(t + τ) = exp(A τ) x̃(t) +
Γ(τ) u`` with ``Γ(τ) = ∫_0^τ exp(A s) ds B``. The maps of the intervals a clock repeats
(the period; with fixed offsets, each agent's offset and the rest of its period, and the
gap between two neighbours' samples) are computed once on the host (the period's by
:func:`scalesync._linalg.zoh`, the others by :func:`hold_maps` and :func:`fixed_maps`);
any other interval is summed by Taylor's series to rounding. A jittered clock repeats no
interval; there each agent keeps, from its last sample, the Taylor coefficients of its
state and output in the time since (:func:`series_degree`, ``build_series``), valid until
its next sample, so that every read of it in between is a polynomial's value. Everything
after the ``kernel`` line is kernel code (see :mod:`._cache`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["fixed_maps", "hold_maps", "series_degree"]

#: The largest ``||[A, B]||`` times the longest interval between two samples for which an
#: agent's state is kept as one polynomial in the time since its sample.
SERIES_SPAN = 1.0


def hold_maps(aug: NDArray[np.float64], taus: NDArray[np.float64], n: int) -> tuple:
    """``exp(A τ)`` and ``Γ(τ)`` for each τ of ``taus`` (arrays of shape (k, n, n) and
    (k, n, m)), from the exponentials of ``aug = [[A, B], [0, 0]]`` times τ: for each
    distinct τ at once, Taylor's series of degree 18 on the matrices scaled to norm at
    most 1/2 (remainder below 1e-22), then squared back."""
    taus = np.asarray(taus, dtype=np.float64)
    values, where = np.unique(taus, return_inverse=True)
    k = aug.shape[0]
    M = aug[None, :, :] * values[:, None, None]
    norm = float(np.abs(M).sum(axis=2).max(initial=0.0))
    squarings = max(0, int(np.ceil(np.log2(norm / 0.5)))) if norm > 0.5 else 0
    M = M / 2.0**squarings
    E = np.broadcast_to(np.eye(k), M.shape).copy()
    for j in range(18, 0, -1):  # Horner: I + M (I + M/2 (I + ...))
        E = np.eye(k) + (M @ E) / j
    for _ in range(squarings):
        E = E @ E
    E = E[where.ravel()]
    return np.ascontiguousarray(E[:, :n, :n]), np.ascontiguousarray(E[:, :n, n:])


def fixed_maps(aug: Any, n: int, C: Any, h: float, sampling: Any, graphs: list) -> tuple:
    """A clock without jitter repeats its intervals in every full period ``(k h, (k+1) h]``:
    agent ``i`` samples at ``k h + o_i`` (``o_i = h`` for offset 0), so it is advanced by
    ``o_i`` to its sample and by ``h - o_i`` to the period's end, and it reads a
    neighbour ``j`` that sampled before it ``o_i - o_j`` after that sample. Returns the
    maps of those intervals, per agent and, times ``C``, per edge of every graph (one
    placeholder each with jitter)."""
    m = aug.shape[0] - n
    if sampling.jitter > 0:
        one = (np.zeros((1, n, n)), np.zeros((1, n, m)))
        return (*one, *one, np.zeros((1, C.shape[0], n)), np.zeros((1, C.shape[0], m)))
    o = np.where(sampling.offsets > 0, sampling.offsets, h)
    rows = np.concatenate([np.repeat(np.arange(a.shape[0]), np.diff(a.indptr)) for a in graphs])
    cols = np.concatenate([a.indices for a in graphs])
    Pe, Ge = hold_maps(aug, o[rows] - o[cols], n)
    return (*hold_maps(aug, o, n), *hold_maps(aug, h - o, n),
            np.ascontiguousarray(C @ Pe), np.ascontiguousarray(C @ Ge))  # fmt: skip


def series_degree(A: NDArray[np.float64], norm: float, span: float) -> int:
    """The degree ``K`` at which ``x̃(s + τ) = Σ_k τ^k T_k`` (``T_0 = x̃(s)``, ``T_1 = A x̃(s)
    + B u``, ``T_k = A T_{k-1} / k``) is exact to rounding for every ``τ <= span``, or 0
    when ``norm · span`` (``norm = ||[A, B]||``) exceeds :data:`SERIES_SPAN`. The rest
    after ``K`` is at most ``e^x x^{K+1} / (K+1)!`` of the terms' scale (``x = norm ·
    span``); when ``A^q = 0`` exactly, the terms after ``q`` vanish and ``K <= q``."""
    x = float(norm) * float(span)
    if not x <= SERIES_SPAN:
        return 0
    K, bound = 1, math.e * x * x / 2.0
    while bound > SERIES_TOL and K < 40:
        K += 1
        bound *= x / (K + 1)
    power = np.eye(A.shape[0])
    for q in range(1, A.shape[0] + 1):
        power = power @ A
        if not power.any():
            return min(K, q)
    return K


# --- kernel ---

#: A polynomial's terms stop where the rest of the series is below this, relatively
#: (kernel code: the host's :func:`series_degree` and the kernel's ``build_series``).
SERIES_TOL = 1e-17


@njit(cache=True, inline="always")
def held(P, Gm, S, Wd, X0, b, i, ub, out, k):
    """out[k] = P X0[b, i] + Gm (S + Wd)[ub, i]: agent i's x̃ after a hold with the
    interval's maps ``P = exp(A τ)`` and ``Gm``."""
    n, m = X0.shape[2], S.shape[2]
    for r in range(n):
        v = 0.0
        for q in range(n):
            v += P[r, q] * X0[b, i, q]
        for q in range(m):
            v += Gm[r, q] * (S[ub, i, q] + Wd[ub, i, q])
        out[k, r] = v


@njit(cache=True, inline="always")
def held_k(P3, G3, e, S, Wd, X0, b, i, ub, out, k):
    """:func:`held` with the ``e``-th maps of ``P3`` and ``G3`` (an agent's or an edge's)."""
    n, m = X0.shape[2], S.shape[2]
    for r in range(n):
        v = 0.0
        for q in range(n):
            v += P3[e, r, q] * X0[b, i, q]
        for q in range(m):
            v += G3[e, r, q] * (S[ub, i, q] + Wd[ub, i, q])
        out[k, r] = v


@njit(cache=True)
def plant_at(phi, gam, aug, prm, S, Wd, term, X0, b, i, tau, ub, out, k):
    """out[k] = agent i's x̃ a time tau after the point X0[b, i], its input and
    disturbance of buffer ub held: itself at 0, the period's exact maps at one period,
    else Taylor's series summed to rounding on each of the ``2^s`` equal parts of tau
    on which ``||[A, B]||`` times the part is at most 1/2. ``prm``: ``work[4]`` (the
    period, and ``||[A, B]||`` at 3), ``term``: scratch (3, n)."""
    n, m = X0.shape[2], S.shape[2]
    if tau == 0.0:
        for q in range(n):
            out[k, q] = X0[b, i, q]
        return
    if abs(tau - prm[0]) <= 1e-12 * prm[0]:
        held(phi, gam, S, Wd, X0, b, i, ub, out, k)
        return
    parts = 1
    while prm[3] * tau / parts > 0.5:
        parts *= 2
    dt = tau / parts
    for q in range(n):
        out[k, q] = X0[b, i, q]
    for _ in range(parts):
        big = 0.0
        for r in range(n):  # the first term: (A x + B u) dt
            v = 0.0
            for q in range(n):
                v += aug[r, q] * out[k, q]
            for q in range(m):
                v += aug[r, n + q] * (S[ub, i, q] + Wd[ub, i, q])
            term[0, r] = v * dt
        for r in range(n):
            term[2, r] = out[k, r] + term[0, r]
            big = max(big, abs(term[2, r]))
        for j in range(2, 40):
            small = True
            for r in range(n):
                v = 0.0
                for q in range(n):
                    v += aug[r, q] * term[0, q]
                term[1, r] = v * (dt / j)
            for r in range(n):
                term[0, r] = term[1, r]
                term[2, r] += term[0, r]
                if abs(term[0, r]) > 1e-17 * big:
                    small = False
            if small:
                break
        for r in range(n):
            out[k, r] = term[2, r]


@njit(cache=True, inline="always")
def build_series(aug, Cout, x0, S, Wd, ub, i, span, K, Zp, Yp, Dg, sl):
    """Agent i's Taylor coefficients from the state ``x0`` (a row) with the input and
    disturbance of buffer ub held: ``Zp[i, sl, k]`` the state's (``k <= K``), ``Yp[i, sl,
    k]`` its output's, ``Dg[i, sl]`` the last term kept (the next is exactly 0, or below
    rounding over ``span``, the longest interval it serves)."""
    n, m, p = Zp.shape[3], S.shape[2], Yp.shape[3]
    big = 0.0
    for q in range(n):
        Zp[i, sl, 0, q] = x0[q]
        big = max(big, abs(x0[q]))
    top = 0.0
    for r in range(n):
        v = 0.0
        for q in range(n):
            v += aug[r, q] * x0[q]
        for q in range(m):
            v += aug[r, n + q] * (S[ub, i, q] + Wd[ub, i, q])
        Zp[i, sl, 1, r] = v
        top = max(top, abs(v))
    scale = span
    big += top * span
    deg = 1 if top > 0.0 else 0
    for k in range(2, K + 1):
        if top * scale <= SERIES_TOL * big:
            break
        top = 0.0
        for r in range(n):
            v = 0.0
            for q in range(n):
                v += aug[r, q] * Zp[i, sl, k - 1, q]
            Zp[i, sl, k, r] = v / k
            top = max(top, abs(v / k))
        scale *= span
        if top > 0.0:
            deg = k
    Dg[i, sl] = deg
    for k in range(deg + 1):
        for r in range(p):
            v = 0.0
            for q in range(n):
                v += Cout[r, q] * Zp[i, sl, k, q]
            Yp[i, sl, k, r] = v


@njit(cache=True, inline="always")
def state_series(Zp, Dg, i, sl, tau, out, k):
    """out[k] = agent i's state a time tau after its coefficients' base (Horner)."""
    deg = Dg[i, sl]
    for r in range(Zp.shape[3]):
        v = Zp[i, sl, deg, r]
        for kk in range(deg - 1, -1, -1):
            v = v * tau + Zp[i, sl, kk, r]
        out[k, r] = v


@njit(cache=True, inline="always")
def output_series(Yp, Dg, j, sl, tau, r):
    """Output r of agent j a time tau after its coefficients' base (Horner)."""
    deg = Dg[j, sl]
    v = Yp[j, sl, deg, r]
    for kk in range(deg - 1, -1, -1):
        v = v * tau + Yp[j, sl, kk, r]
    return v
