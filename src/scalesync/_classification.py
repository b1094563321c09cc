"""What a classification says: its tolerances, each check with its evidence, the report.

:func:`scalesync.classify` fills these in; every rank decision behind a check carries its
singular-value gap (see :mod:`scalesync._classify`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ._errors import AssumptionError

__all__ = ["KINDS", "Check", "ClassificationReport", "Tolerances"]

#: Agent classes in the order they are tried.
KINDS: tuple[str, ...] = ("neutrally_stable", "double_integrator", "mixed")


@dataclass(frozen=True)
class Tolerances:
    """Tolerances of the classification, all relative to ``max(1, ||A||)``.

    Attributes
    ----------
    rank : float
        Relative threshold of every SVD rank decision (default ``1e-9``); a singular value
        within a factor 10 of the threshold makes the decision ambiguous.
    cluster : float
        Eigenvalues closer than this are one cluster (default ``1e-5``); a defective
        eigenvalue is split by ``eig`` into such a cluster.
    imaginary : float
        A cluster whose mean has ``|Re| <= imaginary`` lies on the imaginary axis
        (default ``1e-7``); one whose ``|Re|`` is within a factor 10 of it is ambiguous.

    Notes
    -----
    Every decision has an ambiguity band: a singular value or a real part within a factor
    10 of its threshold, or an eigenvalue within ``cluster`` of zero that the ranks of the
    powers of ``A`` do not count as zero, makes its check fail as *numerically ambiguous*,
    with the numbers behind it, instead of guessing a side that another machine's
    rounding could flip.
    """

    rank: float = 1e-9
    cluster: float = 1e-5
    imaginary: float = 1e-7

    def __post_init__(self) -> None:
        for name in ("rank", "cluster", "imaginary"):
            value = getattr(self, name)
            if not (np.isfinite(value) and 0 < value < 1):
                raise ValueError(f"tolerance `{name}` must lie in (0, 1); got {value!r}")


@dataclass(frozen=True)
class Check:
    """One condition of one assumption, evaluated.

    Attributes
    ----------
    name : str
        Short identifier, e.g. ``"controllable"`` or ``"zero_geometric_multiplicity"``.
    passed : bool
        Whether the condition holds.
    detail : str
        What was measured, with the numbers behind the decision.
    eigenvalues : tuple of complex
        The offending eigenvalue(s) when the check failed because of them.
    """

    name: str
    passed: bool
    detail: str
    eigenvalues: tuple[complex, ...] = ()

    def __str__(self) -> str:
        mark = "pass" if self.passed else "FAIL"
        return f"[{mark}] {self.name}: {self.detail}"


@dataclass(frozen=True)
class ClassificationReport:
    """The outcome of :func:`classify`: each assumption, passed or failed, and why.

    Attributes
    ----------
    kind : str or None
        The first class in :data:`KINDS` whose checks all pass, or ``None``.
    classes : tuple of str
        Every class whose checks all pass (a double integrator is also ``"mixed"``).
    checks : dict
        For each class name, its tuple of :class:`Check`.
    eigenvalues : ndarray
        Eigenvalues of ``A`` (for information; decisions use clusters and ranks).
    n_states, n_inputs, n_outputs : int
        Dimensions ``n``, ``m`` and ``p`` of the model.
    tolerances : Tolerances
        The tolerances the decisions used.
    """

    kind: str | None
    classes: tuple[str, ...]
    checks: dict[str, tuple[Check, ...]]
    eigenvalues: NDArray[np.complex128] = field(repr=False)
    n_states: int
    n_inputs: int
    n_outputs: int
    tolerances: Tolerances

    def failures(self, kind: str) -> tuple[Check, ...]:
        """The failed checks of class ``kind``."""
        return tuple(c for c in self.checks[kind] if not c.passed)

    def summary(self) -> str:
        """A readable multi-line account of every check."""
        lines = [
            f"model: n={self.n_states} states, m={self.n_inputs} inputs, "
            f"p={self.n_outputs} outputs; class: {self.kind or 'none'}"
        ]
        for kind in KINDS:
            verdict = "holds" if kind in self.classes else "fails"
            lines.append(f"{kind} {verdict}:")
            lines.extend(f"  {c}" for c in self.checks[kind])
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()

    def require(self, kind: str | None = None) -> str:
        """Return the class to use, or raise :class:`AssumptionError` saying why none fits.

        Parameters
        ----------
        kind : str, optional
            Insist on this class (it must hold); default: :attr:`kind`.
        """
        if kind is not None:
            if kind not in KINDS:
                raise ValueError(f"unknown agent class {kind!r}; choose one of {KINDS}")
            if kind not in self.classes:
                reasons = "; ".join(str(c) for c in self.failures(kind))
                raise AssumptionError(
                    f"the model is not in class {kind!r}: {reasons}", report=self
                )
            return kind
        if self.kind is None:
            parts = []
            for k in KINDS:
                parts.append(f"{k}: " + "; ".join(str(c) for c in self.failures(k)))
            raise AssumptionError(
                "the model satisfies none of the paper's assumptions.\n  " + "\n  ".join(parts),
                report=self,
            )
        return self.kind
