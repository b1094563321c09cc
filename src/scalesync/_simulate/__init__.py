"""Simulation of the networked closed loop: the compiled engine and SciPy's (reference)."""

from ._batch import Batch, simulate_batch
from ._model import ClosedLoop
from ._result import Simulation
from ._simulate import ENGINES, StiffnessWarning, simulate

__all__ = [
    "ENGINES",
    "Batch",
    "ClosedLoop",
    "Simulation",
    "StiffnessWarning",
    "simulate",
    "simulate_batch",
]
