"""Simulation of the networked closed loop (reference engine: SciPy's ODE solvers)."""

from ._model import ClosedLoop
from ._result import Simulation
from ._simulate import ENGINES, StiffnessWarning, simulate

__all__ = ["ENGINES", "ClosedLoop", "Simulation", "StiffnessWarning", "simulate"]
