"""The conditions a gain must meet, each returned as a :class:`~scalesync.Check`.

Each function measures one defining inequality of the paper and says by how much it
holds or fails, so that user-supplied gains are checked exactly like designed ones.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .._classify import Check

__all__ = [
    "check_hurwitz",
    "check_negative_definite",
    "check_negative_semidefinite",
    "check_positive_definite",
    "check_small",
    "check_symmetric",
]

Matrix = NDArray[np.float64]

#: Relative tolerance for equalities and semidefinite inequalities of gains.
GAIN_RTOL = 1e-8


def _scale(*mats: Matrix) -> float:
    return max([1.0, *(float(np.linalg.norm(m, 2)) for m in mats if m.size)])


def check_symmetric(name: str, M: Matrix) -> Check:
    """``M = Mᵀ`` up to ``GAIN_RTOL``."""
    dev = float(np.max(np.abs(M - M.T))) if M.size else 0.0
    ok = dev <= GAIN_RTOL * _scale(M)
    return Check(f"{name}_symmetric", ok, f"max |{name} - {name}ᵀ| = {dev:.2e}")


def check_positive_definite(name: str, M: Matrix) -> Check:
    """Symmetric part of ``M`` positive definite; reports its smallest eigenvalue."""
    if M.size == 0:
        return Check(f"{name}_positive_definite", True, f"{name} is empty")
    lam = float(np.linalg.eigvalsh(0.5 * (M + M.T)).min())
    ok = lam > GAIN_RTOL * _scale(M)
    return Check(
        f"{name}_positive_definite",
        ok,
        f"smallest eigenvalue of {name} is {lam:.3e}" + ("" if ok else f"; {name} must be > 0"),
    )


def check_negative_definite(name: str, M: Matrix, *, what: str | None = None) -> Check:
    """Symmetric part of ``M`` negative definite; reports its largest eigenvalue."""
    label = what or name
    if M.size == 0:
        return Check(f"{name}_negative_definite", True, f"{label} is empty")
    lam = float(np.linalg.eigvalsh(0.5 * (M + M.T)).max())
    ok = lam < -GAIN_RTOL * _scale(M)
    return Check(
        f"{name}_negative_definite",
        ok,
        f"largest eigenvalue of {label} is {lam:.3e}" + ("" if ok else " (must be < 0)"),
    )


def check_negative_semidefinite(name: str, M: Matrix, *, scale: float, what: str) -> Check:
    """Symmetric ``M ≤ 0`` up to ``GAIN_RTOL * scale``."""
    lam = float(np.linalg.eigvalsh(0.5 * (M + M.T)).max())
    ok = lam <= GAIN_RTOL * scale
    return Check(
        name,
        ok,
        f"largest eigenvalue of {what} is {lam:.3e}"
        + ("" if ok else f" (must be <= 0; exceeds by {lam:.3e})"),
    )


def check_small(name: str, residual: Matrix, *, scale: float, what: str) -> Check:
    """An equality ``residual = 0`` up to ``GAIN_RTOL * scale`` (max-abs entry)."""
    dev = float(np.max(np.abs(residual))) if residual.size else 0.0
    ok = dev <= GAIN_RTOL * max(scale, 1.0)
    return Check(
        name,
        ok,
        f"max |{what}| = {dev:.2e}"
        + ("" if ok else f" (must be 0; tolerance {GAIN_RTOL * max(scale, 1.0):.1e})"),
    )


def check_hurwitz(name: str, M: Matrix, *, what: str) -> Check:
    """Every eigenvalue of ``M`` has negative real part; reports the spectral abscissa."""
    ev = np.linalg.eigvals(M)
    abscissa = float(ev.real.max())
    ok = abscissa < 0
    bad = tuple(complex(z) for z in ev if z.real >= 0)
    return Check(
        name,
        ok,
        f"{what} has spectral abscissa {abscissa:.4g}" + ("" if ok else " (must be < 0)"),
        bad,
    )
