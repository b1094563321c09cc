"""Simulation of the networked closed loop: the engines, their registry and the results."""

from ._batch import Batch, simulate_batch
from ._choose import StiffnessWarning
from ._engines._registry import ENGINES
from ._model import ClosedLoop
from ._result import Simulation
from ._sampling import Sampling
from ._simulate import simulate

__all__ = [
    "ENGINES",
    "Batch",
    "ClosedLoop",
    "Sampling",
    "Simulation",
    "StiffnessWarning",
    "simulate",
    "simulate_batch",
]
