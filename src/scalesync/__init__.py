"""scalesync: scale-free synchronization of linear agents with input saturation.

Design and verification of the scale-free linear observer-based protocols of Liu,
Nojavanzadeh, Saberi and Stoorvogel for homogeneous networks of non-introspective agents
``x_i' = A x_i + B sat(u_i)``, ``y_i = C x_i`` tracking an exosystem ``x_r' = A x_r``.

Public API
----------
Agents
    :class:`Agent`, :func:`classify`, :class:`ClassificationReport`, :class:`Check`,
    :class:`Tolerances`, :data:`KINDS`
Networks
    :class:`Network` and the generators in :mod:`scalesync.networks`
Design
    :func:`design`, :class:`Design`, :class:`Gains`, :class:`Controller`,
    :data:`PROTOCOLS`, :class:`ProtocolSpec`
Tuning
    :func:`tune`, :class:`Tuning` (also ``design(..., tune="fast")``), :func:`input_floor`
Simulation
    :func:`simulate`, :class:`Simulation`, :func:`simulate_batch`, :class:`Batch`,
    :class:`ClosedLoop`, :data:`ENGINES`, :class:`StiffnessWarning`; the engines'
    contract and registry in :mod:`scalesync.engines`
Deployment
    :class:`Sampling`, :class:`Noise`, :class:`Switching`, :class:`Delay`
    (``simulate(sampling=..., noise=..., switching=..., delay=...)``), :class:`Band`,
    :class:`DiscreteController`
    (``Controller.discretize``), :func:`margin`, :class:`Margin`, :class:`MarginRow`,
    :func:`linear_sampling_margin`, :class:`LinearMargin`, :func:`linear_delay_margin`,
    :class:`LinearDelayMargin`
The paper
    :func:`example`, :class:`PaperExample`
Errors
    :class:`ScalesyncError`, :class:`DimensionError`, :class:`AssumptionError`,
    :class:`NetworkError`, :class:`GainError`, :class:`MemoryLimitError`
"""

from . import engines, networks
from ._agent import Agent
from ._classify import KINDS, Check, ClassificationReport, Tolerances, classify
from ._design import (
    PROTOCOLS,
    Controller,
    Design,
    DiscreteController,
    Gains,
    ProtocolSpec,
    design,
)
from ._errors import (
    AssumptionError,
    DimensionError,
    GainError,
    MemoryLimitError,
    NetworkError,
    ScalesyncError,
)
from ._examples import PaperExample, example
from ._files import package_version
from ._floor import input_floor
from ._linear_delay import LinearDelayMargin, linear_delay_margin
from ._linear_margin import LinearMargin, linear_sampling_margin
from ._margin import Margin, MarginRow, margin
from ._network import Network
from ._saturation import saturate
from ._simulate import (
    ENGINES,
    Band,
    Batch,
    ClosedLoop,
    Delay,
    Noise,
    Sampling,
    Simulation,
    StiffnessWarning,
    Switching,
    simulate,
    simulate_batch,
)
from ._tuning import Tuning, tune

__version__ = package_version()

__all__ = [
    "ENGINES",
    "KINDS",
    "PROTOCOLS",
    "Agent",
    "AssumptionError",
    "Band",
    "Batch",
    "Check",
    "ClassificationReport",
    "ClosedLoop",
    "Controller",
    "Delay",
    "Design",
    "DimensionError",
    "DiscreteController",
    "GainError",
    "Gains",
    "LinearDelayMargin",
    "LinearMargin",
    "Margin",
    "MarginRow",
    "MemoryLimitError",
    "Network",
    "NetworkError",
    "Noise",
    "PaperExample",
    "ProtocolSpec",
    "Sampling",
    "ScalesyncError",
    "Simulation",
    "StiffnessWarning",
    "Switching",
    "Tolerances",
    "Tuning",
    "classify",
    "design",
    "engines",
    "example",
    "input_floor",
    "linear_delay_margin",
    "linear_sampling_margin",
    "margin",
    "networks",
    "saturate",
    "simulate",
    "simulate_batch",
    "tune",
]
