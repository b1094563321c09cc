"""The network rows' linear system ``W' = M W`` on the host: ``M`` itself, its form
``I ⊗ M1 + L̄ ⊗ M2`` and its blocks in the modes of ``L̄``, all read from a kernel's own
right-hand side (so they are what the kernel integrates). Used by the exponential
multirate method (:mod:`._expmr`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import linalg, sparse

from ._method import Setup

__all__ = [
    "DENSE_MAX",
    "MODES_MAX",
    "expm1_blocks",
    "network_blocks",
    "network_matrix",
    "network_modes",
]

#: The most network states ``D = N × (n or 2n)`` for which ``exp(M h)`` is held densely:
#: one ``D × D`` matrix per level of step size (about 30 levels in a run: 0.5 GB at this
#: size, though only the levels a run reaches are touched), a ``D³`` product to square
#: each.
DENSE_MAX = 1500
#: The most agents for which the rows are advanced in the modes of ``L̄`` (``V`` is dense;
#: each step costs about ``9 N² S`` to bring the samples back to the rows).
MODES_MAX = 1000
#: The largest condition number of ``L̄``'s eigenvectors for which the rows are advanced in
#: its modes (per mode, ``S × S`` blocks) rather than with a dense ``exp(M h)``.
MODES_COND = 1e4
Array = NDArray[np.float64]


def _apply(setup: Setup, module: Any, params: Any, W: Array) -> Array:
    """``M W``: the network rows' right-hand side, from the kernel's own code."""
    c = setup.csr
    G = np.empty((W.shape[0], setup.exchange))
    f = np.empty_like(W)
    module.exchange(W, G, params)
    module.derivative(W, G, c.indptr, c.indices, c.data, f, params)
    return f


def network_matrix(setup: Setup, module: Any, params: Any) -> Array:
    """The network rows' matrix ``M`` (``W' = M W``, the rows flattened agent by agent),
    column by column."""
    N, S = setup.rows.shape[0], setup.rows.shape[1] - setup.n
    M = np.empty((N * S, N * S))
    E = np.zeros((N, S))
    for k in range(N * S):
        E.flat[k] = 1.0
        M[:, k] = _apply(setup, module, params, E).ravel()
        E.flat[k] = 0.0
    return M


def network_blocks(setup: Setup, module: Any, params: Any) -> tuple[Array, Array, Array] | None:
    """``(M1, M2, L̄)`` with ``M = I ⊗ M1 + L̄ ⊗ M2`` (each agent's rows ``W_i' = M1 W_i +
    sum_j L̄_ij M2 W_j``), read from one edge's columns and checked on two random rows;
    None without an edge (or were the rows not of that form)."""
    N, S = setup.rows.shape[0], setup.rows.shape[1] - setup.n
    c = setup.csr
    L = sparse.csr_array((c.data, c.indices, c.indptr), shape=(N, N))
    off = sparse.csr_array(L - sparse.diags_array(L.diagonal()))
    off.eliminate_zeros()
    if N < 2 or off.nnz == 0:
        return None
    rows, cols = off.nonzero()
    i, j = int(rows[0]), int(cols[0])
    M2, M1 = np.empty((S, S)), np.empty((S, S))
    E = np.zeros((N, S))
    for s in range(S):
        E[j, s] = 1.0
        f = _apply(setup, module, params, E)
        E[j, s] = 0.0
        M2[:, s] = f[i] / L[i, j]
        M1[:, s] = f[j] - L[j, j] * M2[:, s]
    rng = np.random.default_rng(0)
    for _ in range(2):
        W = rng.standard_normal((N, S))
        f = _apply(setup, module, params, W)
        if np.abs(f - W @ M1.T - L @ W @ M2.T).max() > 1e-12 * max(np.abs(f).max(), 1.0):
            return None
    return M1, M2, L.toarray()


def network_modes(M1: Array, M2: Array, L: Array) -> tuple[Array, list[Array]] | None:
    """The modes of ``L̄ = V B V⁻¹`` (B real block diagonal): ``V`` and the blocks
    ``I ⊗ M1 + B_k ⊗ M2`` of ``M`` in them (one per real eigenvalue, one per complex
    pair), or None when ``V`` is ill-conditioned (:data:`MODES_COND`) or there are more
    than :data:`MODES_MAX` agents."""
    N = L.shape[0]
    if N > MODES_MAX:
        return None
    if np.array_equal(L, L.T):
        lam, V = linalg.eigh(L)
        B = np.diag(lam)
    else:
        lam, Vc = linalg.eig(L)
        if not np.linalg.cond(Vc) <= MODES_COND:
            return None
        B, V = linalg.cdf2rdf(lam, Vc)
        if not np.linalg.cond(V) <= MODES_COND:
            return None
    blocks = []
    k = 0
    while k < N:
        w = 2 if k + 1 < N and B[k + 1, k] != 0.0 else 1
        blocks.append(np.kron(np.eye(w), M1) + np.kron(B[k : k + w, k : k + w], M2))
        k += w
    return V, blocks


def expm1_blocks(blocks: list[Array], h: float) -> list[Array]:
    """``exp(B h) - I`` for every block, those of one size together: Taylor's series of
    ``B h / 2^s`` (norm at most 1/4), up to the first term below ``2^-60`` of the sum (at
    most degree 12: exact to rounding), and ``s`` squarings of ``I + E`` kept as ``E``
    (``2 E + E E``), as few as the largest norm needs. Unlike ``expm(B h) - I``, it keeps
    the relative accuracy of a small ``E`` (a slow mode's ``λ h``), which the squarings
    to coarser levels then carry."""
    out: list[Array] = [np.empty(0)] * len(blocks)
    for size in {b.shape[0] for b in blocks}:
        which = [k for k, b in enumerate(blocks) if b.shape[0] == size]
        X = np.stack([blocks[k] for k in which]) * h
        norm = float(np.abs(X).sum(axis=1).max())
        s = max(0, math.ceil(math.log2(4.0 * norm))) if norm > 0.0 else 0
        X /= 2.0**s
        E = X.copy()
        term = X
        for k in range(2, 13):
            term = term @ X / k
            E += term
            if np.abs(term).max() <= 2.0**-60 * np.abs(E).max():
                break
        for _ in range(s):
            E = 2.0 * E + E @ E
        for k, e in zip(which, E, strict=True):
            out[k] = e
    return out
