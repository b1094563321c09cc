"""The agent model ``x' = A x + B sat(u)``, ``y = C x`` and its class."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._classify import ClassificationReport, Tolerances, check_shapes, classify

__all__ = ["Agent"]


def _frozen(a: NDArray[np.float64]) -> NDArray[np.float64]:
    a = np.array(a, dtype=np.float64)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, init=False, eq=False)
class Agent:
    """An agent ``x' = A x + B σ(u)``, ``y = C x`` of one of the paper's classes.

    Parameters
    ----------
    A : array_like, shape (n, n)
        System matrix.
    B : array_like, shape (n, m)
        Input matrix.
    C : array_like, shape (p, n), optional
        Output matrix. Omitted (or the identity) means full-state coupling.
    tolerances : Tolerances, optional
        Thresholds of the classification's rank decisions.

    Attributes
    ----------
    A, B, C : ndarray
        The model (read-only copies).
    kind : str
        ``"neutrally_stable"``, ``"double_integrator"`` or ``"mixed"``.
    report : ClassificationReport
        Every check behind :attr:`kind`.

    Raises
    ------
    DimensionError
        If a matrix is not 2-D or the shapes do not match.
    ValueError
        If an entry is complex, NaN or infinite.
    AssumptionError
        If the model is in none of the paper's classes; the message lists the conditions
        that failed and the offending eigenvalues.

    Examples
    --------
    >>> import scalesync as ss
    >>> agent = ss.Agent([[0, 1], [0, 0]], [[0], [1]], [[1, 0]])
    >>> agent.kind, agent.n, agent.m, agent.p, agent.full_state
    ('double_integrator', 2, 1, 1, False)
    """

    A: NDArray[np.float64]
    B: NDArray[np.float64]
    C: NDArray[np.float64]
    report: ClassificationReport = field(repr=False)

    def __init__(
        self, A: Any, B: Any, C: Any | None = None, *, tolerances: Tolerances | None = None
    ) -> None:
        A, B, C = check_shapes(A, B, C)
        report = classify(A, B, C, tolerances=tolerances)
        report.require()
        object.__setattr__(self, "A", _frozen(A))
        object.__setattr__(self, "B", _frozen(B))
        object.__setattr__(self, "C", _frozen(C))
        object.__setattr__(self, "report", report)

    @classmethod
    def from_control(
        cls, sys: Any, *, full_state: bool = False, tolerances: Tolerances | None = None
    ) -> Agent:
        """An agent from a continuous-time python-control ``StateSpace`` with ``D = 0``.

        Parameters
        ----------
        sys : control.StateSpace
            The model ``x' = A x + B u``, ``y = C x`` (before saturation).
        full_state : bool, default False
            Ignore ``sys.C``: full-state coupling (``C = I``).
        tolerances : Tolerances, optional
            As for :class:`Agent`.

        Raises
        ------
        TypeError
            For a transfer function (pass ``control.ss(sys)``) or a nonlinear system.
        ValueError
            For a discrete-time system or a direct feedthrough ``D != 0``.
        ImportError
            Without python-control (extra ``control``).
        """
        from ._control import matrices_from_control

        A, B, C = matrices_from_control(sys, full_state=full_state)
        return Agent(A, B, C, tolerances=tolerances)

    @property
    def kind(self) -> str:
        """The agent's class: the first of ``KINDS`` whose checks all pass."""
        kind = self.report.kind
        assert kind is not None  # guaranteed by the constructor
        return kind

    @property
    def n(self) -> int:
        """Number of states."""
        return int(self.A.shape[0])

    @property
    def m(self) -> int:
        """Number of inputs."""
        return int(self.B.shape[1])

    @property
    def p(self) -> int:
        """Number of outputs."""
        return int(self.C.shape[0])

    @property
    def full_state(self) -> bool:
        """True when ``C`` is the identity (full-state coupling is possible)."""
        return self.C.shape == self.A.shape and bool(np.array_equal(self.C, np.eye(self.n)))

    def __repr__(self) -> str:
        return f"Agent(kind={self.kind!r}, n={self.n}, m={self.m}, p={self.p})"
