"""Each agent's ``χ`` on its own Dormand-Prince steps, through the saturation's switches.

The part of the multirate methods (``"MR"``, ``"EMR"``) that the network rows never see:
after each accepted global step, every agent's ``χ`` is integrated over it, driven by a
polynomial of the step's fraction (the forcing ``c ξ`` or ``A ε - ε'``, from the global
step's dense output), to a hundredth of the tolerances (:data:`CHI_TOL`). Each agent's
steps hold its saturation in the regions its inputs are in and end on every switch between
them (:func:`kink`), so that no step spans a kink; a switch costs that agent one or two
short steps and nobody else anything. Everything after the ``kernel`` line is kernel code
(see :mod:`._cache`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit, prange
from scipy import integrate

from ..._outcome import (
    EVENT_ITERATIONS,
    EVENT_SCAN,
    bracket_done,
    bracket_next,
    bracket_start,
    bracket_update,
)
from ._dopri5 import TABLEAU, dp_grow, dp_shrink
from ._method import Setup
from ._system import N_STATE, PARALLEL, chi_f, chi_hold, chi_v

__all__ = ["CHI_TOL", "agent_work"]

#: The agents' own steps (``χ``) are taken to this fraction of ``rtol`` and ``atol``. Their
#: local errors are what the saturated transients amplify (the network rows are linear
#: and decay). At ``rtol = 1e-8`` on random models of every class, with the switches
#: located, the worst global error (over max |x(0)|) was 5.8e-6 with the agents at
#: ``rtol`` itself, 9.2e-7 at a tenth and 3.0e-7 at a hundredth, the network's steps the
#: same; a run at 10⁴ agents took 2.1 s against 1.8 s at ``rtol`` (``benchmarks/accuracy.py``).
CHI_TOL = 0.01


def agent_work(setup: Setup, network: Any, h0: float, order: int,
               rtol: float, atol: float) -> tuple[Any, ...]:  # fmt: skip
    """The agents' part of a multirate method's ``work`` (``ch`` in the kernel): their
    ``χ`` (a copy of the rows' first n columns), its copy at the step's start, each
    agent's next step (``h0`` at first), scratch of the network rows' shape, the system,
    the tableau and one agent's scratch, for a forcing polynomial of degree ``order``."""
    n, m = setup.n, setup.m
    X = np.ascontiguousarray(setup.rows[:, :n])
    N = X.shape[0]
    tab_a, tab_b, tab_c, tab_e = TABLEAU
    P = np.ascontiguousarray(integrate.RK45.P)
    ns = tab_b.size
    return (
        X, np.empty_like(X), np.full(N, h0), np.empty(N), np.empty_like(X), np.empty(N),
        np.empty_like(network), np.ascontiguousarray(setup.A, dtype=np.float64),
        float(setup.coupling_gain), bool(setup.partial),
        tab_a, tab_b, tab_c, tab_e,
        np.zeros((n, order + 1)), np.zeros((n, order + 1)), np.zeros((ns + 1, n)),
        np.zeros(n), np.zeros(n), np.zeros(n), float(rtol) * CHI_TOL, float(atol) * CHI_TOL,
        np.zeros(m), np.zeros(m), np.zeros(2 * m), np.zeros((ns + 1, m)),
        np.zeros((m, P.shape[1] + 1)), P,
    )  # fmt: skip


# --- kernel ---

#: Switches of the saturation: the fraction of a local step within which an exit counts
#: as the step's end (or start), and the most times one step is taken again to reach one.
KINK_END = 1e-7
KINK_TRIES = 4


@njit(cache=True)
def force(fc, x, fv):
    """fv = the forcing polynomial fc (n, order + 1) at fraction x of the global step."""
    top = fc.shape[1] - 1
    for k in range(fc.shape[0]):
        acc = fc[k, top]
        for q in range(top - 1, -1, -1):
            acc = acc * x + fc[k, q]
        fv[k] = acc


@njit(cache=True)
def forcing(WE, K, slot, P, h, i, Amat, cgain, partial, direct, fc, ec):
    """The forcing of agent i's chi over the last global step, as a polynomial in the
    fraction x of the step, from a dense output ``WE[i] + h sum_j (sum_r P[j, r] x^(r+1))
    K[slot[j], i]`` (Dormand-Prince's: its stages and P): c xi(x) (partial-state) or
    A eps(x) - eps'(x) (full-state, = c (L eps)_i) from the rows' dense output, or, when
    ``direct``, c times the polynomial of the first n columns (the forcing over c itself)."""
    n = fc.shape[0]
    ns, order = P.shape
    off = n if (partial and not direct) else 0
    for k in range(n):
        ec[k, 0] = WE[i, off + k]
        for r in range(order):
            acc = 0.0
            for j in range(ns):
                acc += P[j, r] * K[slot[j], i, off + k]
            ec[k, r + 1] = h * acc
    if partial or direct:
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
def poly(vc, r, x):
    """Row r of the polynomial coefficients vc at x (Horner)."""
    acc = 0.0
    for q in range(vc.shape[1] - 1, -1, -1):
        acc = acc * x + vc[r, q]
    return acc


@njit(cache=True)
def inside(v, p, side):
    """Positive while the argument v (over its level) stays in region p: for p = 0 the
    distance to the level on `side` (+1 or -1), for p = +-1 the distance past it."""
    if p == 0.0:
        return 1.0 - v if side > 0.0 else v + 1.0
    return p * v - 1.0


@njit(cache=True)
def kink(pat, vs, kk, d, P, vk, vc, PR):
    """Where in a local step of length d an input first leaves its region pat, from the
    dense output of the step taken with the saturation held in pat: (fraction, input,
    region entered), the fraction 1.0 when none does (-1, 0.0).

    Held in pat the right-hand side is smooth (affine), so its dense output is accurate
    up to and past the switch; the arguments over their levels are linear in chi, so on
    it they are polynomials of the fraction (coefficients vc). They are sampled at every
    EVENT_SCAN-th of the step and the first exit is located by Illinois; the end of the
    bracket past the exit is returned."""
    m = vs.size
    ns1, order = P.shape
    for j in range(ns1):
        chi_v(kk[j], vk[j], PR)
    near = False
    for r in range(m):
        vc[r, 0] = vs[r]
        reach = 0.0
        for q in range(order):
            acc = 0.0
            for j in range(ns1):
                acc += P[j, q] * vk[j, r]
            vc[r, q + 1] = d * acc
            reach += abs(vc[r, q + 1])
        # |v(x) - vs| <= reach on the step: no exit unless a level is within reach
        if (1.0 - abs(vs[r]) if pat[r] == 0.0 else pat[r] * vs[r] - 1.0) <= reach:
            near = True
    if not near:
        return 1.0, -1, 0.0
    lo = 0.0
    for s in range(1, EVENT_SCAN + 1):
        hi = s / EVENT_SCAN
        best, which, enters = 1.0, -1, 0.0
        for r in range(m):
            for side in (1.0, -1.0):
                if pat[r] != 0.0 and side != pat[r]:
                    continue
                fb = inside(poly(vc, r, hi), pat[r], side)
                if fb > 0.0:
                    continue
                new = side if pat[r] == 0.0 else 0.0
                fa = inside(poly(vc, r, lo), pat[r], side)
                if fa <= 0.0:  # already out at the start of the scan interval
                    if lo < best:
                        best, which, enters = lo, r, new
                    continue
                br = bracket_start(lo, fa, hi, fb)
                for _ in range(EVENT_ITERATIONS):
                    if bracket_done(br):
                        break
                    x = bracket_next(br)
                    bracket_update(br, x, inside(poly(vc, r, x), pat[r], side))
                if br[2] < best:
                    best, which, enters = br[2], r, new
        if which >= 0:
            return best, which, enters
        lo = hi
    return 1.0, -1, 0.0


@njit(cache=True)
def chi_agent(X, i, fc, h, t_end, delta, rtol, atol, tab_a, tab_b, tab_c, tab_e, P,
              kk, xs, ys, fv, vs, pat, hold, vk, vc, PR):  # fmt: skip
    """Agent i's chi over [0, t_end] of the global step (length h), Dormand-Prince with
    its own steps (delta[i] on entry: the proposed step; on exit: the next proposal).

    Each step holds the saturation in the regions the inputs are in (pat); a step in
    which one leaves its region (:func:`kink`) is taken again up to the exit, where the
    region changes, so that no step spans a kink of the right-hand side. Returns the
    number of switches stepped to."""
    n = X.shape[1]
    m = vs.size
    ns = tab_b.size
    for k in range(n):
        xs[k] = X[i, k]
    tau = 0.0
    d = delta[i]
    chi_v(xs, vs, PR)
    for r in range(m):
        pat[r] = 1.0 if vs[r] > 1.0 else (-1.0 if vs[r] < -1.0 else 0.0)
    chi_hold(pat, hold, PR)
    force(fc, 0.0, fv)
    chi_f(xs, fv, hold, kk[0], PR)
    rejected = False
    prop = d
    tries = 0  # steps taken again to reach the current switch
    kinks = 0
    while t_end - tau > 1e-13 * max(1.0, h):
        if not rejected and tries == 0:
            prop = d
        d = min(d, t_end - tau)
        for st in range(1, ns):
            for k in range(n):
                acc = 0.0
                for j in range(st):
                    acc += tab_a[st, j] * kk[j, k]
                ys[k] = xs[k] + d * acc
            force(fc, (tau + tab_c[st] * d) / h, fv)
            chi_f(ys, fv, hold, kk[st], PR)
        for k in range(n):
            acc = 0.0
            for j in range(ns):
                acc += tab_b[j] * kk[j, k]
            ys[k] = xs[k] + d * acc
        force(fc, (tau + d) / h, fv)
        chi_f(ys, fv, hold, kk[ns], PR)
        err = 0.0
        for k in range(n):
            e = 0.0
            for j in range(ns + 1):
                e += tab_e[j] * kk[j, k]
            r = d * e / (atol + rtol * max(abs(xs[k]), abs(ys[k])))
            err += r * r
        err = math.sqrt(err / n)
        if err >= 1.0:
            d = d * dp_shrink(err)
            rejected = True
            continue
        x, which, enters = kink(pat, vs, kk, d, P, vk, vc, PR)
        if which >= 0 and tries < KINK_TRIES:
            if x <= KINK_END:  # out at the start: switch, step again
                pat[which] = enters
                chi_hold(pat, hold, PR)
                chi_f(xs, fv_at(fc, tau / h, fv), hold, kk[0], PR)
                kinks += 1
                tries += 1
                continue
            if x < 1.0 - KINK_END:  # step to the exit instead
                d = x * d
                tries += 1
                continue
        factor = dp_grow(err, rejected)
        clipped = d < prop
        tau += d
        for k in range(n):
            xs[k] = ys[k]
            kk[0, k] = kk[ns, k]
        chi_v(xs, vs, PR)
        if which >= 0:  # the step ends on the exit: the input enters its new region
            pat[which] = enters
            chi_hold(pat, hold, PR)
            chi_f(xs, fv_at(fc, tau / h, fv), hold, kk[0], PR)
            kinks += 1
        tries = 0
        d = prop if clipped else d * factor
        rejected = False
    for k in range(n):
        X[i, k] = xs[k]
    delta[i] = d
    return kinks


@njit(cache=True)
def fv_at(fc, x, fv):
    """The forcing at fraction x of the global step (into fv, which is returned)."""
    force(fc, x, fv)
    return fv


@njit(cache=True, parallel=PARALLEL)
def all_chi(X, WE, K, slot, Pf, direct, h, t_end, delta, ch, PR):
    """Every agent's chi over [0, t_end] of the global step (length h), its forcing from
    the dense output (WE, K, slot, Pf) (see :func:`forcing`), in blocks of agents that each
    have their own scratch arrays (the blocks run on Numba's threads in the parallel
    kernel). Returns the number of kinks stepped to."""
    Amat, cgain, partial = ch[7], ch[8], ch[9]
    tab_a, tab_b, tab_c, tab_e = ch[10], ch[11], ch[12], ch[13]
    fc, ec, kk, xs, ys, fv = ch[14], ch[15], ch[16], ch[17], ch[18], ch[19]
    rtol, atol = ch[20], ch[21]
    vs, pat, hold, vk, vc = ch[22], ch[23], ch[24], ch[25], ch[26]
    P = ch[27]
    N = X.shape[0]
    nblk = (N + 4095) // 4096
    kinks = np.zeros(nblk, dtype=np.int64)
    for blk in prange(nblk):
        fcb, ecb, kkb = np.empty_like(fc), np.empty_like(ec), np.empty_like(kk)
        xsb, ysb, fvb = np.empty_like(xs), np.empty_like(ys), np.empty_like(fv)
        vsb, patb, holdb = np.empty_like(vs), np.empty_like(pat), np.empty_like(hold)
        vkb, vcb = np.empty_like(vk), np.empty_like(vc)
        for i in range(blk * 4096, min(N, (blk + 1) * 4096)):
            forcing(WE, K, slot, Pf, h, i, Amat, cgain, partial, direct, fcb, ecb)
            kinks[blk] += chi_agent(X, i, fcb, h, t_end, delta, rtol, atol, tab_a, tab_b,
                                    tab_c, tab_e, P, kkb, xsb, ysb, fvb, vsb, patb,
                                    holdb, vkb, vcb, PR)  # fmt: skip
    return kinks.sum()


@njit(cache=True)
def largest(X):
    """The largest |entry| of X; inf when one is NaN (a later finite entry must not hide
    it)."""
    big = 0.0
    for i in range(X.shape[0]):
        for k in range(X.shape[1]):
            v = abs(X[i, k])
            if not (v <= big):
                if v != v:
                    return np.inf
                big = v
    return big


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
