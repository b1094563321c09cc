"""The observer gain ``F`` of the partial-state protocols (``A - F C`` Hurwitz).

The default ``F`` solves the filter Riccati equation of the shifted pair ``(A + dI, C)``
with a vanishing state weight. That is the least-effort gain for the decay ``d``: an
eigenvalue ``λ`` of ``A`` with ``Re λ <= -d`` is left where it is, and every other one is
reflected, ``λ -> -conj(λ) - 2d``, so imaginary-axis modes end at real part ``-2d`` with
their frequency kept. The observer is thus exactly as fast as asked and no faster: fast
observer poles make the networked closed loop stiff.
"""

from __future__ import annotations

import numpy as np
from scipy import linalg

from .._classify import Check
from ._checks import Matrix, check_hurwitz

__all__ = ["check_observer", "design_observer"]

#: State weight of the Riccati equation relative to ``||C||²``; small but keeps it regular.
_STATE_WEIGHT = 1e-9


def design_observer(A: Matrix, C: Matrix, *, decay: float) -> Matrix:
    """Return ``F`` with every eigenvalue of ``A - F C`` at real part ``<= -decay``.

    Parameters
    ----------
    A, C : ndarray
        The model; ``(C, A)`` must be observable.
    decay : float
        Required decay rate of the estimation error.
    """
    n = A.shape[0]
    shifted = A + decay * np.eye(n)
    weight = _STATE_WEIGHT * max(1.0, float(np.linalg.norm(C, 2)) ** 2)
    Y = linalg.solve_continuous_are(shifted.T, C.T, weight * np.eye(n), np.eye(C.shape[0]))
    return Y @ C.T


def check_observer(A: Matrix, C: Matrix, F: Matrix) -> Check:
    """Check ``A - F C`` is Hurwitz (the partial-state protocols' condition on ``F``)."""
    return check_hurwitz("A_minus_FC_hurwitz", A - F @ C, what="A - F C")
