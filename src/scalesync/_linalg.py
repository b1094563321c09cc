"""Numerically careful linear algebra used by classification and design.

Every rank decision is made from singular values with a relative tolerance, and returns
the singular-value gap behind it so that callers can report it and refuse ambiguous cases.
Eigenvectors of defective eigenvalues are never used.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "RankDecision",
    "cluster_eigenvalues",
    "null_space",
    "power_ranks",
    "range_basis",
    "rank_decision",
    "zoh",
]

#: A singular value within this factor of the threshold makes a rank decision ambiguous.
AMBIGUITY_FACTOR = 10.0


@dataclass(frozen=True)
class RankDecision:
    """The numerical rank of a matrix and the evidence for it.

    Attributes
    ----------
    rank : int
        Number of singular values above ``threshold``.
    threshold : float
        Absolute threshold used: ``rtol * scale``.
    smallest_kept : float
        Smallest singular value counted in the rank (``inf`` if the rank is 0).
    largest_dropped : float
        Largest singular value below the threshold (``0.0`` if the rank is full).
    """

    rank: int
    threshold: float
    smallest_kept: float
    largest_dropped: float

    @property
    def gap(self) -> float:
        """Ratio ``smallest_kept / largest_dropped`` (``inf`` when either side is empty)."""
        if self.largest_dropped == 0.0 or not np.isfinite(self.smallest_kept):
            return float("inf")
        return self.smallest_kept / self.largest_dropped

    @property
    def ambiguous(self) -> bool:
        """True when a singular value is within ``AMBIGUITY_FACTOR`` of the threshold."""
        lo = self.threshold / AMBIGUITY_FACTOR
        hi = self.threshold * AMBIGUITY_FACTOR
        return bool(lo < self.smallest_kept < hi or lo < self.largest_dropped < hi)

    def describe(self) -> str:
        """One line: rank, threshold and the singular values on either side of it."""
        return (
            f"rank {self.rank} (threshold {self.threshold:.2e}; smallest kept singular value "
            f"{self.smallest_kept:.2e}, largest dropped {self.largest_dropped:.2e})"
        )


def rank_decision(
    matrix: NDArray[np.complexfloating] | NDArray[np.floating],
    *,
    rtol: float,
    scale: float | None = None,
) -> RankDecision:
    """Numerical rank of ``matrix`` with threshold ``rtol * scale``.

    ``scale`` defaults to the largest singular value (and to 1 for a zero matrix). Pass the
    norm of the matrix the quantity was computed from (for example ``||A||**k`` for ``A**k``)
    so that a matrix that should be zero is not measured against its own rounding errors.
    """
    s = np.linalg.svd(matrix, compute_uv=False)
    if scale is None:
        scale = float(s[0]) if s.size and s[0] > 0 else 1.0
    threshold = rtol * max(scale, np.finfo(float).tiny)
    kept = s[s > threshold]
    dropped = s[s <= threshold]
    return RankDecision(
        rank=int(kept.size),
        threshold=float(threshold),
        smallest_kept=float(kept[-1]) if kept.size else float("inf"),
        largest_dropped=float(dropped[0]) if dropped.size else 0.0,
    )


def null_space(
    matrix: NDArray[np.floating], *, rtol: float, scale: float | None = None
) -> tuple[NDArray[np.float64], RankDecision]:
    """Orthonormal basis of the numerical null space of ``matrix`` and the rank decision."""
    decision = rank_decision(matrix, rtol=rtol, scale=scale)
    _, _, vh = np.linalg.svd(matrix)
    basis = vh[decision.rank :].conj().T
    return basis, decision


def range_basis(
    matrix: NDArray[np.floating], *, rtol: float, scale: float | None = None
) -> tuple[NDArray[np.float64], RankDecision]:
    """Orthonormal basis of the numerical range (column space) of ``matrix``."""
    decision = rank_decision(matrix, rtol=rtol, scale=scale)
    u, _, _ = np.linalg.svd(matrix, full_matrices=False)
    return u[:, : decision.rank], decision


def power_ranks(
    matrix: NDArray[np.floating] | NDArray[np.complexfloating],
    k: int,
    *,
    rtol: float,
    scale: float,
    stop_when_stable: bool = False,
) -> list[RankDecision]:
    """Rank decisions for ``M, M², ..., M^k``, each made at the scale of ``M``.

    With ``stop_when_stable``, stop at the first power whose rank equals the previous
    one's (every higher power then has that rank too), so the list may be shorter.

    ``rank M^j = rank(M U)`` where ``U`` is an orthonormal basis of ``range M^(j-1)``, so no
    power is formed: forming ``M^j`` would measure its singular values against
    ``||M||^j``, far too coarse for a non-normal ``M``.
    """
    out: list[RankDecision] = []
    basis = np.eye(matrix.shape[0], dtype=matrix.dtype)
    for _ in range(k):
        image = matrix @ basis
        if image.shape[1] == 0:
            out.append(RankDecision(0, rtol * scale, float("inf"), 0.0))
            continue
        decision = rank_decision(image, rtol=rtol, scale=scale)
        u, _, _ = np.linalg.svd(image, full_matrices=False)
        basis = u[:, : decision.rank]
        out.append(decision)
        if stop_when_stable and len(out) > 1 and out[-1].rank == out[-2].rank:
            break
    return out


def cluster_eigenvalues(
    eigenvalues: NDArray[np.complexfloating], *, tol: float
) -> list[NDArray[np.intp]]:
    """Group eigenvalues closer than ``tol`` (single linkage); return index arrays.

    A defective eigenvalue of multiplicity k is returned by ``eig`` as a cluster of radius
    about ``eps**(1/k)``; clustering gathers it back so callers work with the cluster mean.
    """
    n = eigenvalues.size
    parent = list(range(n))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i in range(n):
        close = np.nonzero(np.abs(eigenvalues[i + 1 :] - eigenvalues[i]) <= tol)[0] + i + 1
        for j in close:
            parent[find(int(j))] = find(i)
    groups: dict[int, list[int]] = {}
    for i in range(n):
        groups.setdefault(find(i), []).append(i)
    order = sorted(
        groups.values(), key=lambda g: (eigenvalues[g].real.mean(), eigenvalues[g].imag.mean())
    )
    return [np.array(g, dtype=np.intp) for g in order]


def zoh(
    A: NDArray[np.float64], B: NDArray[np.float64], h: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The exact zero-order-hold discretization of ``x' = A x + B w`` over a period ``h``:
    ``(Φ, Γ)`` with ``Φ = exp(A h)`` and ``Γ = ∫_0^h exp(A s) ds B``, so that
    ``x(t + h) = Φ x(t) + Γ w`` for ``w`` held over the period.

    Both come from one exponential of the block matrix ``[[A, B], [0, 0]] h`` (Van Loan),
    which stays accurate where ``A`` is singular (the integrators of every agent class).
    """
    from scipy import linalg

    n, k = B.shape
    M = np.zeros((n + k, n + k))
    M[:n, :n] = A
    M[:n, n:] = B
    E = linalg.expm(M * h)
    return np.ascontiguousarray(E[:n, :n]), np.ascontiguousarray(E[:n, n:])
