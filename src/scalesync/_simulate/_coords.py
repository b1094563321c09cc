"""Error coordinates: the rows the compiled and JAX engines integrate, to and from states.

Rows ``[χ, ε]`` (full-state) or ``[χ, ε, ξ]`` (partial-state), one per agent, with
``ε = x - x_r - χ`` and ``ξ = x̂ - L̄ χ`` (see :mod:`._engines._numba._codegen`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import linalg, sparse

from ._model import ClosedLoop

__all__ = ["from_error", "rows_to_states", "to_error"]

Array = NDArray[np.float64]


def to_error(x: Array, xc: Array, xr: Array, Lbar: sparse.csr_array, partial: bool) -> Array:
    """Rows ``[χ, ε]`` or ``[χ, ε, ξ]`` from agents ``(N, n)``, controllers and ``x_r``.

    ``xr`` is ``(n,)`` or one row per agent ``(N, n)`` (batches of networks).
    """
    n = x.shape[1]
    chi = xc[:, -n:]
    eps = x - xr - chi
    if not partial:
        return np.ascontiguousarray(np.hstack([chi, eps]))
    xi = xc[:, :n] - Lbar @ chi
    return np.ascontiguousarray(np.hstack([chi, eps, xi]))


def from_error(W: Array, xr: Array, Lbar: sparse.csr_array, partial: bool) -> tuple[Array, Array]:
    """Agents ``x`` and controllers from rows ``W`` (inverse of :func:`to_error`)."""
    n = xr.shape[-1]
    chi, eps = W[:, :n], W[:, n : 2 * n]
    x = xr + chi + eps
    if not partial:
        return x, chi.copy()
    xhat = W[:, 2 * n :] + Lbar @ chi
    return x, np.hstack([xhat, chi])


def rows_to_states(
    loop: ClosedLoop, Lbar: sparse.csr_array, t: Array, rows: Array, xr0: Array
) -> Array:
    """The loop's states ``z`` (T, size) from recorded rows (T, N, S) at times ``t``; the
    exosystem is ``expm(A t) x_r(0)``."""
    A = loop.design.agent.A
    z = np.empty((t.size, loop.size))
    for r, (tr, Wr) in enumerate(zip(t, rows, strict=True)):
        xr = linalg.expm(A * tr) @ xr0
        x, xc = from_error(Wr, xr, Lbar, loop.partial)
        z[r] = loop.pack(x, xc, xr)
    return z
