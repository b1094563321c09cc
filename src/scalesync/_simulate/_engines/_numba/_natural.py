"""Natural coordinates: each agent's ``[x̃, x_c]`` (``x̃ = x - x_r``), to and from rows.

The methods that keep the agents' own states (``"ZOH"``, ``"DDE"``) hand the shared loop
the engine's error-coordinate rows ``[χ, ε(, ξ)]`` for its records and its ``until``
event. Everything after the ``kernel`` line is kernel code (see :mod:`._cache`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray
from scipy import sparse

__all__ = ["natural_states", "to_rows"]


def natural_states(setup: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Each agent's ``x̃ = χ + ε`` and ``x_c`` (``χ``, or ``(ξ + L̄ χ, χ)``) from the rows
    of ``setup`` (a :class:`._method.Setup`)."""
    n = setup.n
    rows = setup.rows
    N = rows.shape[0]
    csr = setup.csr
    chi, eps = rows[:, :n], rows[:, n : 2 * n]
    if not setup.partial:
        return np.ascontiguousarray(chi + eps), np.ascontiguousarray(chi)
    Lbar = sparse.csr_array((csr.data, csr.indices, csr.indptr), shape=(N, N))
    return np.ascontiguousarray(chi + eps), np.ascontiguousarray(
        np.hstack([rows[:, 2 * n :] + Lbar @ chi, chi])
    )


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
