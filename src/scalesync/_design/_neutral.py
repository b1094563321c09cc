"""Protocols 1 and 2: neutrally stable agents, ``u = -ρ Bᵀ P χ`` with ``PA + AᵀP ≤ 0``.

The default ``P`` works for any Assumption-1 agent, including non-diagonalisable ``A``
with asymptotically stable (even defective) modes. An ordered real Schur form splits
``A`` into its asymptotically stable part ``A11`` and its imaginary-axis part ``A22``; a
Sylvester equation block-diagonalises them. Then

* ``P11`` solves ``P11 A11 + A11ᵀ P11 = -I``;
* ``P22 = V⁻ᴴ V⁻¹``, where ``V`` holds orthonormal bases of the eigenspaces of the
  semisimple ``A22`` (clusters of equal eigenvalues share one basis, conjugate clusters
  conjugate bases), so that ``P22 A22 + A22ᵀ P22 = 0`` exactly.

``P`` is finally scaled so that ``||Bᵀ P|| = 1``: the feedback ``-ρ Bᵀ P χ`` then has gain
exactly ``ρ``, which makes ``ρ`` the one knob of the design.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import linalg

from .._agent import Agent
from .._classify import Check, Tolerances
from .._linalg import cluster_eigenvalues
from ._checks import (
    Matrix,
    check_negative_semidefinite,
    check_positive_definite,
    check_symmetric,
)
from ._protocol import Designer

__all__ = ["NeutralDesigner", "check_P", "design_P"]


def _semisimple_weight(A22: Matrix, tol: Tolerances) -> Matrix:
    k = A22.shape[0]
    if k == 0:
        return np.zeros((0, 0))
    eigs = np.linalg.eigvals(A22).astype(np.complex128)
    scale = max(1.0, float(np.linalg.norm(A22, 2)))
    cols: list[np.ndarray] = []
    for group in cluster_eigenvalues(eigs, tol=tol.cluster * scale):
        omega = float(eigs[group].imag.mean())
        if omega < -tol.cluster * scale:
            continue  # the conjugate of a cluster already handled
        mult = group.size
        if abs(omega) <= tol.cluster * scale:
            # the null space of A22: the last `mult` right singular vectors (rows of vh)
            _, _, vh = np.linalg.svd(A22)
            cols.extend(vh[k - mult :])
            continue
        _, _, vh = np.linalg.svd(A22 - 1j * omega * np.eye(k))
        basis = vh[k - mult :].conj().T
        cols.extend(basis.T)
        cols.extend(basis.conj().T)
    V = np.column_stack(cols)
    Vinv = np.linalg.inv(V)
    P22 = np.real(Vinv.conj().T @ Vinv)
    return 0.5 * (P22 + P22.T)


def design_P(A: Matrix, B: Matrix, *, tolerances: Tolerances | None = None) -> Matrix:
    """Return ``P > 0`` with ``PA + AᵀP ≤ 0`` and ``||BᵀP|| = 1`` for a neutrally stable A."""
    tol = tolerances or Tolerances()
    n = A.shape[0]
    scale = max(1.0, float(np.linalg.norm(A, 2)))
    threshold = tol.imaginary * scale
    T, Z, sdim = linalg.schur(A, output="real", sort=lambda re, im: re < -threshold)
    A11, A12, A22 = T[:sdim, :sdim], T[:sdim, sdim:], T[sdim:, sdim:]
    X = (
        linalg.solve_sylvester(A11, -A22, -A12)
        if sdim and sdim < n
        else np.zeros((sdim, n - sdim))
    )
    P11 = linalg.solve_continuous_lyapunov(A11.T, -np.eye(sdim)) if sdim else np.zeros((0, 0))
    P22 = _semisimple_weight(A22, tol)
    Tinv = np.eye(n)
    Tinv[:sdim, sdim:] = -X
    Winv = Tinv @ Z.T
    P = Winv.T @ linalg.block_diag(P11, P22) @ Winv
    P = 0.5 * (P + P.T)
    return P / float(np.linalg.norm(B.T @ P, 2))


def check_P(A: Matrix, P: Matrix) -> list[Check]:
    """The conditions of Protocols 1-2 on ``P``: symmetric, ``P > 0``, ``PA + AᵀP ≤ 0``."""
    lyap = P @ A + A.T @ P
    scale = max(1.0, float(np.linalg.norm(P, 2)) * max(1.0, float(np.linalg.norm(A, 2))))
    return [
        check_symmetric("P", P),
        check_positive_definite("P", P),
        check_negative_semidefinite("lyapunov_inequality", lyap, scale=scale, what="P A + Aᵀ P"),
    ]


class NeutralDesigner(Designer):
    """Designer of Protocols 1 and 2."""

    kind = "neutrally_stable"
    gain_names = ("P",)

    def _design(
        self, agent: Agent, supplied: dict[str, Matrix], options: dict[str, Any]
    ) -> tuple[dict[str, Matrix], dict[str, str]]:
        if "P" in supplied:
            return {"P": supplied["P"]}, {"P": "supplied"}
        P = design_P(agent.A, agent.B, tolerances=agent.report.tolerances)
        return {"P": P}, {
            "P": "Lyapunov weight from an ordered Schur form: P11 A11 + A11ᵀP11 = -I on the "
            "stable part, eigenspace weight on the imaginary-axis part; scaled to ||BᵀP|| = 1"
        }

    tuning_names = ("rho",)

    def tuning_start(self, base: Any) -> dict[str, float]:
        return {"rho": float(base.rho)}

    def tuning_gains(self, base: Any, values: dict[str, float]) -> dict[str, Any]:
        """The low-gain family: the same ``P``, another ``ρ``."""
        return {"P": base.gains.P, "rho": values["rho"]}

    def check(self, agent: Agent, gains: dict[str, Matrix]) -> list[Check]:
        return check_P(agent.A, gains["P"])

    def feedback(self, agent: Agent, gains: dict[str, Matrix]) -> Matrix:
        return -agent.B.T @ gains["P"]
