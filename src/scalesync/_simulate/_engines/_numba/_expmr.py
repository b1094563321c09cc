"""``"EMR"``: exponential multirate, for stiff small and medium networks.

The network rows ``W = [ε(, ξ)]`` obey a linear system ``W' = M W`` that never sees the
saturation, so they are advanced exactly: ``W(t + h) = exp(M h) W(t)``, whatever the
stiffness of ``M``. The steps are powers of two of the horizon, ``h_j = t_final 2^-j``,
so that a few matrices serve every step, each kept as ``exp(M h_j) - I`` (which keeps a
slow mode's small entries accurate). Within a step the rows are sampled exactly at its
eighths; the forcing of each agent's ``χ`` is the degree-8 polynomial through those
samples, and the step's error is that polynomial's distance from the exact rows at the
16ths next to its ends (it falls like ``h^9``, so a step is doubled or quadrupled, halved
or quartered). Each agent's ``χ`` then takes its own steps through the
switches of its saturation, as in the multirate method (:mod:`._agents`).

``M = I ⊗ M1 + L̄ ⊗ M2`` (:mod:`._linear`): where ``L̄`` has well-conditioned eigenvectors
(always when the network is undirected), ``exp(M h)`` is block diagonal in its modes, one
``S × S`` block per eigenvalue (``2S × 2S`` per complex pair), every level computed
directly on the host (:func:`._linear.expm1_blocks`), and a step costs about ``11 N² S`` to
bring the samples and the error back to the rows. Otherwise (a directed tree's ``L̄`` is
often defective) ``exp(M h)`` is dense: its finest level from Taylor's series, each coarser
one squared in the kernel when first needed (``D³``), and ``10 D²`` per step for
``D = N S`` states, up to :data:`._linear.DENSE_MAX`. Records inside a step come from the
polynomial and from ``χ`` integrated again to them. Everything after the ``kernel`` line
is kernel code (see :mod:`._cache`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from ._agents import agent_work, all_chi, largest, pair_error
from ._linear import (
    DENSE_MAX,
    MODES_MAX,
    expm1_blocks,
    network_blocks,
    network_matrix,
    network_modes,
)
from ._loop import ADAPTIVE, ATOL, KINKS, LEVEL, RTOL, exchange, put, put1
from ._method import CompiledMethod, Setup
from ._system import N_STATE, derivative

__all__ = ["ExpMultirate"]

#: The finest step is at most 1/16 of ``1 / ||M||`` (``FINEST`` finer still for the
#: samples and the check): there the degree-8 polynomial is exact to rounding.
FINEST = 2.0**-8


class ExpMultirate(
    CompiledMethod,
    name="EMR",
    part="network",
    generated=("chi_f",),
    kernels=("_sums", "_dopri5", "_agents", "_expmr"),
):
    """Exponential multirate: the network rows exactly, each agent's ``χ`` on its own steps."""

    def work(self, setup: Setup, module: Any, params: Any, rtol: float, atol: float) -> Any:
        n = setup.n
        network = np.ascontiguousarray(setup.rows[:, n:])
        N, S = network.shape
        D = N * S
        parts = network_blocks(setup, module, params)
        modes = None if parts is None else network_modes(*parts)
        if modes is None:
            if D > DENSE_MAX:
                raise ValueError(
                    f"method='EMR' needs exp(M h) densely for this network (its Laplacian "
                    f"has no well-conditioned eigenvectors, or it has more than {MODES_MAX} "
                    f"agents), and holds it for at most {DENSE_MAX} network states; this one "
                    f"has {D} ({N} agents × {S}): use method='MR' or 'RKC'"
                )
            M = network_matrix(setup, module, params)
            norm = float(np.abs(M).sum(axis=1).max())
            V, blocks = np.eye(1), [M]
        else:
            assert parts is not None  # modes come from parts
            M1, M2, L = parts
            V, blocks = modes
            norm = float(np.abs(M1).sum(axis=1).max() + np.abs(L).sum(axis=1).max()
                         * np.abs(M2).sum(axis=1).max())  # fmt: skip
        T0 = float(setup.t_final)
        jf = max(math.ceil(math.log2(T0 * max(norm, 1.0 / T0) / FINEST)), 8)
        sizes = np.array([b.shape[0] for b in blocks], dtype=np.int64)
        soff = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
        moff = np.concatenate([[0], np.cumsum(sizes**2)[:-1]]).astype(np.int64)
        phi = np.empty((jf + 1, int((sizes**2).sum())))
        # exp(M h_l) - I: each level of the modes directly (small blocks; squaring from
        # the finest would double the rounding at every level), the dense one at the
        # finest level only (Taylor: exp(M h) - I would round a slow mode's small
        # entries), the kernel squaring the others when first needed
        if modes is None:
            first = jf
            phi[jf] = expm1_blocks([M], math.ldexp(T0, -jf))[0].ravel()
        else:
            first = 0
            for level in range(jf + 1):
                E = expm1_blocks(blocks, math.ldexp(T0, -level))
                for e, o in zip(E, moff, strict=True):
                    phi[level, o : o + e.size] = e.ravel()
        top = np.array([first], dtype=np.int64)
        # the current rows and the step's samples, and the same in the modes (dense: the
        # same arrays, the rows are their own modes)
        Wcur, Wn = network.ravel().copy(), np.empty((NODES, D))
        if modes is None:
            Xt, Xn = Wcur, Wn
        else:
            Xt, Xn = (np.linalg.inv(V) @ network).ravel(), np.empty((NODES, D))
        modal = (np.ascontiguousarray(V), Xt, Xn, sizes, soff, moff, np.empty(D), np.empty(D))
        c = setup.csr
        G = np.empty((N, setup.exchange))
        f0, f1, Y = np.empty((N, S)), np.empty((N, S)), np.empty((N, S))
        module.exchange(network, G, params)
        module.derivative(network, G, c.indptr, c.indices, c.data, f0, params)
        h0 = module.initial_step(
            network, f0, G, Y, f1, c.indptr, c.indices, c.data, rtol, atol, params
        )
        j0 = min(max(math.ceil(math.log2(T0 / h0)), 0), jf - 4)
        h0 = math.ldexp(T0, -j0)
        nodes = np.linspace(0.0, 1.0, NODES)
        coef = np.ascontiguousarray(np.linalg.inv(np.vander(nodes, NODES, increasing=True)))
        ex = (
            phi, top, T0, jf, Wcur, Wn,
            np.empty((NODES, N, n)), np.empty((NODES - 1, N, n)),
            np.arange(NODES - 1, dtype=np.int64), np.eye(NODES - 1), coef,
            np.stack([node_weights(1.0 / 16.0), node_weights(15.0 / 16.0)]),
            G, f1, c.indptr, c.indices, c.data, modes is not None, *modal,
        )  # fmt: skip
        return (ex, agent_work(setup, network, h0, NODES - 1, rtol, atol)), h0

    def rows(self, work: Any, st: Any) -> Any:
        ex, chi = work
        return np.hstack([chi[0], ex[4].reshape(chi[0].shape[0], -1)])

    def kinks(self, st: Any) -> int | None:
        return int(st[KINKS])

    def nfev(self, st: Any, n_steps: int, n_rejected: int) -> int:
        return 2 + NODES * n_steps


# --- kernel ---

LANDS_ON_RECORDS = False
#: Samples of the rows per step (its eighths, both ends included): the forcing's degree + 1.
NODES = 9


@njit(cache=True)
def node_weights(x):
    """The Lagrange weights of the step's eighths at fraction x: p(x) = sum_q w[q] p(q/8)."""
    w = np.ones(NODES)
    for q in range(NODES):
        for m in range(NODES):
            if m != q:
                w[q] *= (x - m / (NODES - 1)) / ((q - m) / (NODES - 1))
    return w


@njit(cache=True)
def level_of(T0, h):
    """The level j of the largest step T0 2^-j at most h (0 < h)."""
    j = 0
    s = T0
    while s > h:
        s *= 0.5
        j += 1
    return j


@njit(cache=True)
def ensure(phi, top, j, sizes, moff):
    """exp(M h_l) - I for every level l >= j, block by block: each coarser one from the
    next, (I + E)^2 - I = 2 E + E E. Kept less the identity, the fine levels keep their
    relative accuracy (squaring exp(M h) itself would double the rounding of I + E at
    every level: about 1e-10 after the 20-odd levels of a stiff run)."""
    while top[0] > j:
        t = top[0]
        for k in range(sizes.size):
            b, o = sizes[k], moff[k]
            for r in range(b):
                for c in range(b):
                    acc = 2.0 * phi[t, o + r * b + c]
                    for q in range(b):
                        acc += phi[t, o + r * b + q] * phi[t, o + q * b + c]
                    phi[t - 1, o + r * b + c] = acc
        top[0] = t - 1


@njit(cache=True)
def ensure_dense(phi, top, j):
    """:func:`ensure` for one dense block (BLAS)."""
    D = int(math.sqrt(phi.shape[1]) + 0.5)
    while top[0] > j:
        t = top[0]
        E = phi[t].reshape((D, D))
        phi[t - 1] = (np.dot(E, E) + 2.0 * E).ravel()
        top[0] = t - 1


@njit(cache=True)
def propagate(E, sizes, soff, moff, x, out):
    """out = exp(M h) x = x + E x, block by block (E: one level of phi)."""
    for k in range(sizes.size):
        b, so, o = sizes[k], soff[k], moff[k]
        for r in range(b):
            acc = x[so + r]
            for q in range(b):
                acc += E[o + r * b + q] * x[so + q]
            out[so + r] = acc


@njit(cache=True)
def to_rows(V, xt, out):
    """out = (V ⊗ I) xt: rows from modes (both flat, (N, S) by agent)."""
    N = V.shape[0]
    S = xt.size // N
    out[:] = np.dot(V, xt.reshape((N, S))).ravel()


@njit(cache=True, inline="always")
def fit(work, t, h):
    """The largest step T0 2^-j at most h and at most what remains of the horizon, none
    finer than the finest level the samples allow. Every step is a multiple of that one,
    so what remains is too: it is counted in whole finest steps, so that the rounding of
    t (a horizon like 0.1 is no binary fraction) neither splits the last steps nor lets
    one pass t_final."""
    ex = work[0]
    T0, jmax = ex[2], ex[3] - 4
    unit = math.ldexp(T0, -jmax)
    left = max(math.floor((T0 - t) / unit + 0.5), 1.0) * unit
    cap = min(h, left) * (1.0 + 1e-9)  # a level a rounding below h or left is still it
    return math.ldexp(T0, -min(level_of(T0, cap), jmax))


@njit(cache=True, inline="always")
def attempt(work, st, ctl, h, PR):
    """The rows exactly at the step's eighths; the error of the degree-8 polynomial through
    them at the 16ths next to the ends: (error norm, largest entry of the new rows)."""
    ex = work[0]
    phi, top, T0, jf, Wn, lag = ex[0], ex[1], ex[2], ex[3], ex[5], ex[11]
    modal, V, Xt, Xn, sizes, soff, moff, ea, eb = ex[17:26]
    j = level_of(T0, h)
    D = Wn.shape[1]
    dense = not modal  # then Xt, Xn are Wcur, Wn themselves
    if dense:
        ensure_dense(phi, top, j)
    else:
        ensure(phi, top, j, sizes, moff)
    E8, E16 = phi[j + 3], phi[j + 4]
    for k in range(D):
        Xn[0, k] = Xt[k]
    for q in range(1, NODES):
        if dense:
            Xn[q] = Xn[q - 1] + np.dot(E8.reshape((D, D)), Xn[q - 1])
        else:
            propagate(E8, sizes, soff, moff, Xn[q - 1], Xn[q])
    if dense:
        a = Xn[0] + np.dot(E16.reshape((D, D)), Xn[0])
        b = Xn[NODES - 2] + np.dot(E16.reshape((D, D)), Xn[NODES - 2])
    else:
        a, b = np.empty(D), np.empty(D)
        propagate(E16, sizes, soff, moff, Xn[0], a)
        propagate(E16, sizes, soff, moff, Xn[NODES - 2], b)
    for k in range(D):
        pa = -a[k]
        pb = -b[k]
        for q in range(NODES):
            pa += lag[0, q] * Xn[q, k]
            pb += lag[1, q] * Xn[q, k]
        ea[k] = pa
        eb[k] = pb
    if modal:
        for q in range(NODES):
            to_rows(V, Xn[q], Wn[q])
        to_rows(V, ea.copy(), ea)
        to_rows(V, eb.copy(), eb)
    rtol, atol = ctl[RTOL], ctl[ATOL]
    sa = 0.0
    sb = 0.0
    for k in range(D):
        sc = atol + rtol * max(abs(Wn[0, k]), abs(Wn[NODES - 1, k]))
        sa += (ea[k] / sc) ** 2
        sb += (eb[k] / sc) ** 2
    err = math.sqrt(max(sa, sb) / D)
    if j == jf - 4:  # the finest level: the polynomial is exact to rounding there
        err = min(err, 0.5)
    return err, largest(Wn[NODES - 1 :])  # a NaN makes err NaN: the loop stops, diverged


@njit(cache=True)
def node_forcing(ex, h, Amat, cgain, PR):
    """The forcing over c, A eps - eps', exactly at the step's eighths (into ex[6]), and
    the coefficients of its degree-8 polynomial in the step's fraction: ex[6][0] and
    ex[7][r - 1] = (coefficient r) / h, the dense output :func:`forcing` reads."""
    Wn, Fn, Kc, Vinv, G, f = ex[5], ex[6], ex[7], ex[10], ex[12], ex[13]
    indptr, indices, data = ex[14], ex[15], ex[16]
    N, n = Fn.shape[1], Fn.shape[2]
    S = f.shape[1]
    for q in range(NODES):
        Y = Wn[q].reshape((N, S))
        exchange(Y, G, PR)
        derivative(Y, G, indptr, indices, data, f, PR)
        for i in range(N):
            for k in range(n):
                acc = 0.0
                for col in range(n):
                    acc += Amat[k, col] * Y[i, col]
                Fn[q, i, k] = (acc - f[i, k]) / cgain
    for r in range(1, NODES):
        for i in range(N):
            for k in range(n):
                acc = 0.0
                for q in range(NODES):
                    acc += Vinv[r, q] * Fn[q, i, k]
                Kc[r - 1, i, k] = acc / h


@njit(cache=True, inline="always")
def accept(work, st, ctl, h, PR):
    """Every agent's chi over the accepted step; returns its largest entry."""
    ex, ch = work
    X, Xold, delta, dold = ch[0], ch[1], ch[2], ch[3]
    if ctl[LEVEL] > 0.0 or ctl[ADAPTIVE] == 0.0:  # records or the event may need chi inside
        put(Xold, X, 0)
        put1(dold, delta)
    node_forcing(ex, h, ch[7], ch[8], PR)
    st[KINKS] += all_chi(X, ex[6][0], ex[7], ex[8], ex[9], True, h, h, delta, ch, PR)
    return largest(X)


@njit(cache=True, inline="always")
def rows_at(work, st, x, h, out, PR):
    """[chi, network rows] at fraction x of the step: at x == 1 the new point; else chi
    integrated again from the step's start to x and the rows' degree-8 polynomial."""
    ex, ch = work
    n = N_STATE
    Wn = ex[5]
    N = ch[0].shape[0]
    if x == 1.0:
        put(out, ch[0], 0)
        put(out, Wn[NODES - 1].reshape((N, Wn.shape[1] // N)), n)
        return
    Xt, dt, Zt = ch[4], ch[5], ch[6]
    put(Xt, ch[1], 0)
    put1(dt, ch[3])
    all_chi(Xt, ex[6][0], ex[7], ex[8], ex[9], True, h, x * h, dt, ch, PR)
    S = Zt.shape[1]
    w = node_weights(x)
    for i in range(N):
        for k in range(S):
            acc = 0.0
            for q in range(NODES):
                acc += w[q] * Wn[q, i * S + k]
            Zt[i, k] = acc
    put(out, Xt, 0)
    put(out, Zt, n)


@njit(cache=True, inline="always")
def new_error(work, st):
    ex, ch = work
    N = ch[0].shape[0]
    Wn = ex[5]
    return pair_error(ch[0], Wn[NODES - 1].reshape((N, Wn.shape[1] // N)))


@njit(cache=True, inline="always")
def commit(work, st):
    """The new rows become the current ones."""
    ex = work[0]
    Wcur, Wn, Xt, Xn = ex[4], ex[5], ex[19], ex[20]
    for k in range(Wcur.size):
        Wcur[k] = Wn[NODES - 1, k]
        Xt[k] = Xn[NODES - 1, k]  # the same again when dense


@njit(cache=True)
def grow(err, rejected):
    """The step after an accepted one: doubled (quadrupled) where the error, which falls
    like h^9, leaves room for it."""
    if rejected:
        return 1.0
    if err < 0.9 * 2.0**-18:
        return 4.0
    return 2.0 if err < 0.9 * 2.0**-9 else 1.0


@njit(cache=True)
def shrink(err):
    """The step after a rejected one: halved, or quartered when the error is far off."""
    return 0.25 if err > 2.0**9 else 0.5
