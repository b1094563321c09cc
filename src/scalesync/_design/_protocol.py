"""The contract every agent class's designer fulfils, and the protocol table.

A designer knows the gains of its class, designs the ones the user did not supply, checks
all of them against the paper's conditions, and returns the state feedback
``u = ρ · feedback · χ``. :func:`scalesync.design` validates the inputs, picks the
designer from the agent's class and runs it; it never needs to know a class's details.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from .._agent import Agent
from .._classify import Check
from ._checks import Matrix

__all__ = ["PROTOCOLS", "Designer", "Gains", "ProtocolSpec"]

GAIN_NAMES: tuple[str, ...] = ("P", "K", "Gamma_x", "P_d", "F")


@dataclass(frozen=True)
class ProtocolSpec:
    """One of the paper's six protocols.

    Attributes
    ----------
    number : int
        The paper's protocol number, 1 to 6.
    kind : str
        Agent class it is for.
    coupling : str
        ``"full"`` or ``"partial"``.
    feedback : str
        The control law, as the paper writes it.
    """

    number: int
    kind: str
    coupling: str
    feedback: str

    @property
    def name(self) -> str:
        """For example ``"Protocol 4 (double_integrator, partial-state coupling)"``."""
        return f"Protocol {self.number} ({self.kind}, {self.coupling}-state coupling)"


PROTOCOLS: dict[int, ProtocolSpec] = {
    1: ProtocolSpec(1, "neutrally_stable", "full", "u = -ρ Bᵀ P χ"),
    2: ProtocolSpec(2, "neutrally_stable", "partial", "u = -ρ Bᵀ P χ"),
    3: ProtocolSpec(3, "double_integrator", "full", "u = ρ K χ"),
    4: ProtocolSpec(4, "double_integrator", "partial", "u = ρ K χ"),
    5: ProtocolSpec(5, "mixed", "full", "u = ρ K Γ_x χ"),
    6: ProtocolSpec(6, "mixed", "partial", "u = ρ K Γ_x χ"),
}


def protocol_for(kind: str, coupling: str) -> ProtocolSpec:
    """The protocol of class ``kind`` and coupling ``coupling``."""
    for spec in PROTOCOLS.values():
        if spec.kind == kind and spec.coupling == coupling:
            return spec
    raise ValueError(f"no protocol for kind={kind!r}, coupling={coupling!r}")


@dataclass(frozen=True)
class Gains:
    """The gains of a protocol, named as in the paper; unused ones are ``None``.

    Attributes
    ----------
    P : ndarray or None
        Lyapunov weight of Protocols 1-2 (``P > 0``, ``PA + AᵀP ≤ 0``).
    K : ndarray or None
        Feedback of Protocols 3-6 in the coordinates ``Γ_x x``.
    Gamma_x : ndarray or None
        Coordinate change to the normal form (Protocols 3-6; the identity when ``A`` is
        already in it).
    P_d : ndarray or None
        The weight ``P_d > 0`` of Protocols 3-6 (``-K1`` for the double integrator).
    F : ndarray or None
        Observer gain of the partial-state protocols (``A - FC`` Hurwitz).
    """

    P: Matrix | None = None
    K: Matrix | None = None
    Gamma_x: Matrix | None = None
    P_d: Matrix | None = None
    F: Matrix | None = None

    def __post_init__(self) -> None:
        for name in GAIN_NAMES:
            value = getattr(self, name)
            if value is not None:
                arr = np.array(value, dtype=np.float64)
                arr.flags.writeable = False
                object.__setattr__(self, name, arr)

    def as_dict(self) -> dict[str, Matrix]:
        """The gains that are set, by name."""
        return {k: getattr(self, k) for k in GAIN_NAMES if getattr(self, k) is not None}

    def __getitem__(self, name: str) -> Matrix:
        value = getattr(self, name, None) if name in GAIN_NAMES else None
        if value is None:
            raise KeyError(
                f"gain {name!r} is not part of this protocol; it has {list(self.as_dict())}"
            )
        return value


class Designer(ABC):
    """Designs and checks the gains of one agent class (the state-feedback part).

    Subclasses set ``kind``, ``gain_names`` and ``tuning_names`` and implement
    :meth:`_design`, :meth:`check`, :meth:`feedback` and the class's tuning space
    (:meth:`tuning_start`, :meth:`tuning_gains`). The observer gain ``F`` is common to all
    classes and handled by :func:`scalesync.design`; so are the coupling gain and the
    observer's decay, which every class tunes too.
    """

    kind: ClassVar[str]
    gain_names: ClassVar[tuple[str, ...]]
    #: The class's free parameters, as :func:`scalesync.tune` searches them (all > 0).
    tuning_names: ClassVar[tuple[str, ...]]

    @abstractmethod
    def tuning_start(self, base: Any) -> dict[str, float]:
        """The values of :attr:`tuning_names` that give the design ``base`` back."""

    @abstractmethod
    def tuning_gains(self, base: Any, values: dict[str, float]) -> dict[str, Any]:
        """The gains and ``rho`` (keywords of :func:`scalesync.design`) of the candidate
        ``values`` of :attr:`tuning_names`, within the family the class's theorem covers
        around the design ``base``."""

    @abstractmethod
    def _design(
        self, agent: Agent, supplied: dict[str, Matrix], options: dict[str, Any]
    ) -> tuple[dict[str, Matrix], dict[str, str]]:
        """Return every gain of the class (supplied ones kept) and how each was chosen."""

    @abstractmethod
    def check(self, agent: Agent, gains: dict[str, Matrix]) -> list[Check]:
        """Evaluate the paper's conditions on ``gains``."""

    @abstractmethod
    def feedback(self, agent: Agent, gains: dict[str, Matrix]) -> Matrix:
        """The matrix ``M`` of ``u = ρ M χ`` in the agent's own coordinates."""
