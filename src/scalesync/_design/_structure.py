"""Coordinate changes that bring an agent into the paper's normal forms.

``double_integrator_form`` finds ``T`` with ``T A T⁻¹ = [[0, I], [0, 0]]`` and
``T B = [0; I]``. ``mixed_form`` finds the ``Γ_x`` of Protocol 5 with
``Γ_x A Γ_x⁻¹ = blockdiag(A_S, A_F, A_ω)``. Both use SVD null spaces and ranges of ``A``
and ``A²`` (never eigenvectors of the defective zero eigenvalue); eigenvectors are used
only for the simple, purely imaginary eigenvalues of ``A_ω``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._errors import AssumptionError
from .._linalg import null_space, range_basis

__all__ = ["MixedForm", "double_integrator_form", "mixed_form"]

Matrix = NDArray[np.float64]


def double_integrator_form(A: Matrix, B: Matrix) -> Matrix:
    """Return ``T = [AB, B]⁻¹``, so that ``T A T⁻¹`` and ``T B`` are the double integrator.

    With ``n = 2m`` and ``A² = 0``, ``A T⁻¹ = [A²B, AB] = [0, AB]`` and ``T B`` picks the
    second block column, hence the normal form. The caller has checked controllability.
    """
    return np.linalg.inv(np.hstack([A @ B, B]))


@dataclass(frozen=True)
class MixedForm:
    """The block structure of an Assumption-2 agent in the coordinates ``Γ_x x``.

    Attributes
    ----------
    Gamma_x : ndarray, shape (n, n)
        The transformation; ``A_tilde = Γ_x A Γ_x⁻¹``.
    q : int
        Number of Jordan blocks of size 2 at zero (``A_S`` is ``2q × 2q``).
    m : int
        Number of inputs; ``A_F`` is ``(m - q) × (m - q)``.
    n_omega : int
        Size of the oscillatory block ``A_ω``.
    A_tilde, B_tilde : ndarray
        ``Γ_x A Γ_x⁻¹`` and ``Γ_x B``.
    """

    Gamma_x: Matrix
    q: int
    m: int
    n_omega: int
    A_tilde: Matrix
    B_tilde: Matrix

    @property
    def slices(self) -> dict[str, slice]:
        """Row/column ranges of the blocks S1, S2, F and ω in the new coordinates."""
        q, m = self.q, self.m
        return {
            "S1": slice(0, q),
            "S2": slice(q, 2 * q),
            "F": slice(2 * q, q + m),
            "omega": slice(q + m, q + m + self.n_omega),
        }

    def structure_residual(self) -> float:
        """Largest deviation of ``A_tilde`` from the exact block form (0 for exact)."""
        return float(np.max(np.abs(self.A_tilde - block_form(self.A_tilde, self.q, self.m))))


def block_form(A_tilde: Matrix, q: int, m: int) -> Matrix:
    """The exact normal form with the ω block taken skew part of ``A_tilde``'s ω block."""
    n = A_tilde.shape[0]
    out = np.zeros((n, n))
    out[0:q, q : 2 * q] = np.eye(q)
    w = slice(q + m, n)
    Aw = A_tilde[w, w]
    out[w, w] = 0.5 * (Aw - Aw.T)
    return out


def _orth_complement_in(space: Matrix, sub: Matrix, dim: int) -> Matrix:
    """Orthonormal basis of ``dim`` directions of ``space`` orthogonal to ``sub``."""
    if dim == 0:
        return np.zeros((space.shape[0], 0))
    proj = space - sub @ (sub.T @ space) if sub.size else space
    u, _, _ = np.linalg.svd(proj, full_matrices=False)
    return u[:, :dim]


def _oscillator_basis(A: Matrix, W: Matrix) -> Matrix:
    """Real basis (columns) of ``range W`` in which ``A`` acts as 2×2 skew blocks."""
    Aw = W.T @ A @ W
    if Aw.size == 0:
        return W
    vals, vecs = np.linalg.eig(Aw)
    cols: list[NDArray[np.float64]] = []
    for k in np.argsort(-vals.imag):
        if vals[k].imag <= 0:
            continue
        v = vecs[:, k]
        # Rotate the phase so that Re v ⟂ Im v: the best-conditioned real basis of the pair.
        theta = 0.5 * np.angle(np.sum(v * v))
        v = v * np.exp(-1j * theta)
        a, b = v.real, v.imag
        norm = np.sqrt(0.5 * (a @ a + b @ b))
        cols.extend([W @ (a / norm), W @ (b / norm)])
    if len(cols) != Aw.shape[0]:
        raise AssumptionError(
            "the non-zero eigenvalues of A do not form conjugate pairs ±iω; "
            f"eigenvalues of the oscillatory part: {np.round(vals, 6).tolist()}"
        )
    return np.column_stack(cols)


def mixed_form(A: Matrix, B: Matrix, *, rtol: float) -> MixedForm:
    """Compute the ``Γ_x`` of Protocol 5 for an Assumption-2 agent.

    The columns of ``Γ_x⁻¹`` are, in order: ``S1 = A S2`` (q columns, in ``ker A``),
    ``S2`` (an orthonormal complement of ``ker A`` in ``ker A²``), ``F`` (an orthonormal
    complement of ``span S1`` in ``ker A``), and for each pair ``±iω`` the real and
    imaginary parts of an eigenvector (phase chosen so they are orthogonal), in which
    ``A`` acts as ``[[0, ω], [-ω, 0]]``.
    """
    n, m = B.shape
    scale = max(1.0, float(np.linalg.norm(A, 2)))
    ker1, _ = null_space(A, rtol=rtol, scale=scale)
    # ker A² = ker A ⊕ {x ⟂ ker A : A x ∈ ker A}; found without forming A².
    comp = null_space(ker1.T, rtol=rtol, scale=1.0)[0] if ker1.size else np.eye(n)
    leaves = A @ comp - ker1 @ (ker1.T @ (A @ comp)) if ker1.size else A @ comp
    S2 = comp @ null_space(leaves, rtol=rtol, scale=scale)[0]
    q = S2.shape[1]
    if ker1.shape[1] != m or q > m:
        raise AssumptionError(
            f"A does not have the zero-eigenvalue structure of Assumption 2: dim ker A = "
            f"{ker1.shape[1]} (needs m = {m}), dim ker A² = {ker1.shape[1] + q}"
        )
    if q:
        S2 = np.linalg.qr(S2)[0]
    S1 = A @ S2
    F = _orth_complement_in(ker1, np.linalg.qr(S1)[0] if q else S1, m - q)
    # range A² = A·range A, the invariant complement of ker A² (blocks are at most 2).
    range1, _ = range_basis(A, rtol=rtol, scale=scale)
    W, _ = range_basis(A @ range1, rtol=rtol, scale=scale)
    Om = _oscillator_basis(A, W)
    inv = np.hstack([S1, S2, F, Om])
    Gamma = np.asarray(np.linalg.inv(inv), dtype=np.float64)
    return MixedForm(
        Gamma_x=Gamma,
        q=q,
        m=m,
        n_omega=Om.shape[1],
        A_tilde=Gamma @ A @ inv,
        B_tilde=Gamma @ B,
    )


def mixed_form_from_gamma(A: Matrix, B: Matrix, Gamma_x: Matrix, *, q: int) -> MixedForm:
    """Wrap a user-supplied ``Γ_x`` (its structure is checked by the caller)."""
    n, m = B.shape
    inv = np.linalg.inv(Gamma_x)
    return MixedForm(
        Gamma_x=Gamma_x,
        q=q,
        m=m,
        n_omega=n - m - q,
        A_tilde=Gamma_x @ A @ inv,
        B_tilde=Gamma_x @ B,
    )
