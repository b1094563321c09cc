"""Protocol design for the six protocols of the paper (one module per agent class)."""

from ._controller import Controller
from ._design import DESIGNERS, Design, design
from ._discrete import DiscreteController
from ._protocol import PROTOCOLS, Designer, Gains, ProtocolSpec

__all__ = [
    "DESIGNERS",
    "PROTOCOLS",
    "Controller",
    "Design",
    "Designer",
    "DiscreteController",
    "Gains",
    "ProtocolSpec",
    "design",
]
