"""``"MR"``: multirate Dormand-Prince, the compiled engine's default.

Global Dormand-Prince steps on the linear network rows ``W = [ε(, ξ)]``, error-controlled
on them alone (they never see the saturation); after each accepted step every agent's
``χ`` is integrated on its own Dormand-Prince steps, driven by the step's dense output
(the forcing ``c ξ`` or ``A ε - ε'``, a polynomial in the step's fraction). Interpolating
``χ`` would mean integrating it again, so steps end on record times; the event is located
by integrating ``χ`` to each trial point. Everything after the ``kernel`` line is kernel
code (see :mod:`._cache`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit, prange

from ._dopri5 import (
    TABLEAU,
    dense,
    dp_attempt,
    dp_commit,
    dp_grow,
    dp_shrink,
    dp_work,
)
from ._loop import CUR, LEVEL, put, put1
from ._method import CompiledMethod, Setup
from ._system import N_STATE, PARALLEL, chi_f

__all__ = ["Multirate"]


class Multirate(
    CompiledMethod,
    name="MR",
    part="network",
    generated=("stages", "chi_f"),
    kernels=("_dopri5", "_multirate"),
):
    """Multirate Dormand-Prince: network rows and each agent's ``χ`` on their own steps."""

    def work(self, setup: Setup, module: Any, params: Any, rtol: float, atol: float) -> Any:
        n = setup.n
        X = np.ascontiguousarray(setup.rows[:, :n])
        network = np.ascontiguousarray(setup.rows[:, n:])
        dp, h0 = dp_work(setup, network, module, params, rtol, atol)
        N = X.shape[0]
        tab_a, tab_b, tab_c, tab_e = TABLEAU
        order = dp[10].shape[1] + 1  # coefficients of the forcing polynomial
        ns = tab_b.size
        chi = (
            X, np.empty_like(X), np.full(N, h0), np.empty(N), np.empty_like(X), np.empty(N),
            np.empty_like(network), np.ascontiguousarray(setup.A, dtype=np.float64),
            float(setup.coupling_gain), bool(setup.partial),
            tab_a, tab_b, tab_c, tab_e,
            np.zeros((n, order)), np.zeros((n, order)), np.zeros((ns + 1, n)),
            np.zeros(n), np.zeros(n), np.zeros(n), float(rtol), float(atol),
        )  # fmt: skip
        return (dp, chi), h0

    def rows(self, work: Any, st: Any) -> Any:
        dp, chi = work
        return np.hstack([chi[0], dp[0][int(st[CUR])]])


# --- kernel ---

LANDS_ON_RECORDS = True


@njit(cache=True)
def force(fc, x, fv):
    """fv = the forcing polynomial fc (n, 5) at fraction x of the global step."""
    for k in range(fc.shape[0]):
        fv[k] = fc[k, 0] + x * (fc[k, 1] + x * (fc[k, 2] + x * (fc[k, 3] + x * fc[k, 4])))


@njit(cache=True)
def forcing(WE, K, slot, P, h, i, Amat, cgain, partial, fc, ec):
    """The forcing of agent i's chi over the last global step, as a polynomial in the
    fraction x of the step: c xi(x) (partial-state) or A eps(x) - eps'(x) (full-state,
    = c (L eps)_i), from the step's Dormand-Prince dense output."""
    n = fc.shape[0]
    ns, order = P.shape
    off = n if partial else 0
    for k in range(n):
        ec[k, 0] = WE[i, off + k]
        for r in range(order):
            acc = 0.0
            for j in range(ns):
                acc += P[j, r] * K[slot[j], i, off + k]
            ec[k, r + 1] = h * acc
    if partial:
        for k in range(n):
            for r in range(order + 1):
                fc[k, r] = cgain * ec[k, r]
        return
    for k in range(n):
        for r in range(order + 1):
            acc = 0.0
            for l in range(n):
                acc += Amat[k, l] * ec[l, r]
            if r < order:
                acc -= (r + 1) * ec[k, r + 1] / h
            fc[k, r] = acc


@njit(cache=True)
def chi_agent(X, i, fc, h, t_end, delta, rtol, atol, tab_a, tab_b, tab_c, tab_e,
              kk, xs, ys, fv, PR):  # fmt: skip
    """Agent i's chi over [0, t_end] of the global step (length h), Dormand-Prince with
    its own steps (delta[i] on entry: the proposed step; on exit: the next proposal)."""
    n = X.shape[1]
    ns = tab_b.size
    for k in range(n):
        xs[k] = X[i, k]
    tau = 0.0
    d = delta[i]
    force(fc, 0.0, fv)
    chi_f(xs, fv, kk[0], PR)
    rejected = False
    prop = d
    while t_end - tau > 1e-13 * max(1.0, h):
        if not rejected:
            prop = d
        d = min(d, t_end - tau)
        for st in range(1, ns):
            for k in range(n):
                acc = 0.0
                for j in range(st):
                    acc += tab_a[st, j] * kk[j, k]
                ys[k] = xs[k] + d * acc
            force(fc, (tau + tab_c[st] * d) / h, fv)
            chi_f(ys, fv, kk[st], PR)
        for k in range(n):
            acc = 0.0
            for j in range(ns):
                acc += tab_b[j] * kk[j, k]
            ys[k] = xs[k] + d * acc
        force(fc, (tau + d) / h, fv)
        chi_f(ys, fv, kk[ns], PR)
        err = 0.0
        for k in range(n):
            e = 0.0
            for j in range(ns + 1):
                e += tab_e[j] * kk[j, k]
            r = d * e / (atol + rtol * max(abs(xs[k]), abs(ys[k])))
            err += r * r
        err = math.sqrt(err / n)
        if err < 1.0:
            factor = dp_grow(err, rejected)
            clipped = d < prop
            tau += d
            for k in range(n):
                xs[k] = ys[k]
                kk[0, k] = kk[ns, k]
            d = prop if clipped else d * factor
            rejected = False
        else:
            d = d * dp_shrink(err)
            rejected = True
    for k in range(n):
        X[i, k] = xs[k]
    delta[i] = d


@njit(cache=True, parallel=PARALLEL)
def all_chi(X, WE, K, slot, P, h, t_end, delta, ch, PR):
    """Every agent's chi over [0, t_end] of the step, in blocks of agents that each have
    their own scratch arrays (the blocks run on Numba's threads in the parallel kernel)."""
    Amat, cgain, partial = ch[7], ch[8], ch[9]
    tab_a, tab_b, tab_c, tab_e = ch[10], ch[11], ch[12], ch[13]
    fc, ec, kk, xs, ys, fv = ch[14], ch[15], ch[16], ch[17], ch[18], ch[19]
    rtol, atol = ch[20], ch[21]
    N = X.shape[0]
    for blk in prange((N + 4095) // 4096):
        fcb, ecb, kkb = np.empty_like(fc), np.empty_like(ec), np.empty_like(kk)
        xsb, ysb, fvb = np.empty_like(xs), np.empty_like(ys), np.empty_like(fv)
        for i in range(blk * 4096, min(N, (blk + 1) * 4096)):
            forcing(WE, K, slot, P, h, i, Amat, cgain, partial, fcb, ecb)
            chi_agent(X, i, fcb, h, t_end, delta, rtol, atol, tab_a, tab_b, tab_c, tab_e,
                      kkb, xsb, ysb, fvb, PR)  # fmt: skip


@njit(cache=True)
def pair_error(X, Z):
    """max_i ||chi_i + eps_i|| with the network rows Z = [eps, ...]."""
    n = N_STATE
    worst = 0.0
    for i in range(X.shape[0]):
        acc = 0.0
        for k in range(n):
            v = X[i, k] + Z[i, k]
            acc += v * v
        if acc > worst:
            worst = acc
    return math.sqrt(worst)


attempt = dp_attempt
commit = dp_commit
grow = dp_grow
shrink = dp_shrink


@njit(cache=True, inline="always")
def accept(work, st, ctl, h, PR):
    """Every agent's chi over the accepted step; returns its largest entry."""
    dp, ch = work
    X, Xold, delta, dold = ch[0], ch[1], ch[2], ch[3]
    if ctl[LEVEL] > 0.0:  # the event may need chi inside the step
        put(Xold, X, 0)
        put1(dold, delta)
    Wb, K, slot = dp[0], dp[1], dp[2]
    all_chi(X, Wb[int(st[CUR])], K, slot, dp[10], h, h, delta, ch, PR)
    big = 0.0
    for i in range(X.shape[0]):
        for k in range(X.shape[1]):
            v = abs(X[i, k])
            if not (v <= big):
                if v != v:  # NaN: a later finite entry must not hide it
                    return np.inf
                big = v
    return big


@njit(cache=True, inline="always")
def rows_at(work, st, x, h, out, PR):
    """[chi, network rows] at fraction x of the step: at x == 1 the new point, else chi
    integrated again from the step's start to x."""
    dp, ch = work
    n = N_STATE
    if x == 1.0:
        put(out, ch[0], 0)
        put(out, dp[0][1 - int(st[CUR])], n)
        return
    Xt, dt, Zt = ch[4], ch[5], ch[6]
    put(Xt, ch[1], 0)
    put1(dt, ch[3])
    Wb, K, slot, P = dp[0], dp[1], dp[2], dp[10]
    W = Wb[int(st[CUR])]
    all_chi(Xt, W, K, slot, P, h, x * h, dt, ch, PR)
    dense(W, K, slot, P, x, h, Zt)
    put(out, Xt, 0)
    put(out, Zt, n)


@njit(cache=True, inline="always")
def new_error(work, st):
    return pair_error(work[1][0], work[0][0][1 - int(st[CUR])])
