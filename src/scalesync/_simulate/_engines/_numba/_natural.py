"""Natural coordinates: each agent's ``[x̃, x_c]`` (``x̃ = x - x_r``), to and from rows.

The methods that keep the agents' own states (``"ZOH"``, ``"DDE"``) hand the shared loop
the engine's error-coordinate rows ``[χ, ε(, ξ)]`` for its records and its ``until``
event. Everything after the ``kernel`` line is kernel code (see :mod:`._cache`).
"""

from __future__ import annotations

from numba import njit

__all__ = ["to_rows"]

# --- kernel ---


@njit(cache=True)
def to_rows(X, xc, partial, indptr, indices, data, out):
    """Rows [χ, ε(, ξ)] from x̃ and x_c, with ξ = x̂ - L̄ χ."""
    N, n = X.shape
    off = xc.shape[1] - n
    for i in range(N):
        for q in range(n):
            out[i, q] = xc[i, off + q]
            out[i, n + q] = X[i, q] - xc[i, off + q]
        if partial:
            for q in range(n):
                v = xc[i, q]
                for e in range(indptr[i], indptr[i + 1]):
                    v -= data[e] * xc[indices[e], off + q]
                out[i, 2 * n + q] = v
