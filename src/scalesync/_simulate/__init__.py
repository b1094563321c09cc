"""Simulation of the networked closed loop: the engines, their registry and the results."""

from ._batch import Batch, simulate_batch
from ._choose import StiffnessWarning
from ._delay import Delay
from ._engines._registry import ENGINES
from ._model import ClosedLoop
from ._noise import Noise
from ._result import Band, Simulation
from ._sampling import Sampling
from ._simulate import simulate
from ._switching import Switching

__all__ = [
    "ENGINES",
    "Band",
    "Batch",
    "ClosedLoop",
    "Delay",
    "Noise",
    "Sampling",
    "Simulation",
    "StiffnessWarning",
    "Switching",
    "simulate",
    "simulate_batch",
]
