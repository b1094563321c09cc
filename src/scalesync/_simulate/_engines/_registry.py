"""The one registry of engines and their methods, with default tolerances and capabilities.

:func:`scalesync.simulate` and :func:`scalesync.simulate_batch` validate ``engine`` and
``method`` against it, and the campaign specification reads it too. ``ss.ENGINES`` is its
public, read-only view. An engine is named by the import path of its class, so that
registering one imports nothing (JAX and Numba load only when a run needs them).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ._base import Engine

__all__ = ["ENGINES", "EngineInfo", "MethodInfo", "method_names", "register"]


@dataclass(frozen=True)
class MethodInfo:
    """One method of one engine.

    Attributes
    ----------
    name, engine : str
    default_rtol : float
        The relative tolerance when ``rtol`` is not given.
    events : bool
        Locates the ``until`` event.
    threads : bool
        Runs its passes over the agents on several threads (``threads > 1``).
    batch : bool
        Serves :func:`scalesync.simulate_batch`.
    gpu : bool
        Runs on a GPU when one is there.
    implicit : bool
        Uses the Jacobian (for stiff loops).
    sampling : bool
        Runs sampled-data loops (``simulate(sampling=...)``), and only those.
    delay : bool
        Runs loops with delays (``simulate(delay=...)``), and only those. A method with
        both runs sampled-data loops with delays, and only those.
    summary : str
    target : str
        The import path (``"module:Class"``) of a compiled method's host side (see
        :mod:`scalesync._simulate._engines._numba._method`); empty for the others.
    """

    name: str
    engine: str
    default_rtol: float
    summary: str
    events: bool = True
    threads: bool = False
    batch: bool = False
    gpu: bool = False
    implicit: bool = False
    sampling: bool = False
    delay: bool = False
    target: str = ""

    def compiled(self) -> Any:
        """An instance of the compiled method's host side (its module imported now)."""
        module, _, cls = self.target.partition(":")
        return getattr(importlib.import_module(module), cls)()


@dataclass(frozen=True)
class EngineInfo:
    """One engine: its class (by import path), its methods and what it needs."""

    name: str
    target: str  # "module:Class"
    summary: str
    methods: Mapping[str, MethodInfo] = field(default_factory=dict)
    extra: str | None = None  # the optional extra that installs what it needs

    def engine(self) -> Engine:
        """An instance of the engine (its module imported now)."""
        module, _, cls = self.target.partition(":")
        engine: Engine = getattr(importlib.import_module(module), cls)()
        return engine


def _engine(
    name: str, target: str, summary: str, methods: list[MethodInfo], extra: str | None = None
) -> EngineInfo:
    return EngineInfo(name, target, summary, MappingProxyType({m.name: m for m in methods}), extra)


_P = "scalesync._simulate._engines"
_N = f"{_P}._numba"
_ENGINES = [
    _engine(
        "numba",
        f"{_P}._numba._engine:NumbaEngine",
        "compiled for each system with Numba, in error coordinates (the default)",
        [
            MethodInfo("MR", "numba", 1e-8, "multirate Dormand-Prince: global steps on the "
                       "linear network part, each agent's saturated part on its own steps, "
                       "stepping to every switch of its saturation",
                       threads=True, target=f"{_N}._multirate:Multirate"),
            MethodInfo("RK45", "numba", 1e-8, "Dormand-Prince 5(4) on the whole state",
                       threads=True, batch=True, target=f"{_N}._rk45:RK45"),
            MethodInfo("EMR", "numba", 1e-8, "exponential multirate: the linear network part "
                       "exactly (exp(M h), in the Laplacian's modes or dense), each agent's "
                       "saturated part as MR's; for stiff small and medium networks",
                       threads=True,
                       target=f"{_N}._expmr:ExpMultirate"),
            MethodInfo("RKC", "numba", 1e-8, "damped second-order Runge-Kutta-Chebyshev, "
                       "for networks whose in-degrees make them stiff", threads=True,
                       target=f"{_N}._rkc:RKC"),
            MethodInfo("ZOH", "numba", 1e-8, "sampled-data controllers with zero-order "
                       "holds, exactly: each agent's exact discretization at its samples, "
                       "matrix exponentials between them", sampling=True,
                       target=f"{_N}._sampled:Sampled"),
            MethodInfo("ZOHD", "numba", 1e-8, "sampled-data controllers with zero-order "
                       "holds and input and communication delays, exactly: each agent's "
                       "samples, inputs and messages in rings over the largest delay",
                       sampling=True, delay=True,
                       target=f"{_N}._sampled_delayed:SampledDelayed"),
            MethodInfo("DDE", "numba", 1e-10, "input and communication delays: Dormand-Prince "
                       "by the method of steps on a history buffer (cubic Hermite); a step "
                       "past the smallest delay reads its own interpolant, iterated", delay=True,
                       target=f"{_N}._delayed:Delayed"),
        ],
    ),
    _engine(
        "scipy",
        f"{_P}._scipy:ScipyEngine",
        "SciPy's ODE solvers on the loop's states: the reference",
        [
            MethodInfo("RK45", "scipy", 1e-6, "Dormand-Prince 5(4)"),
            MethodInfo("DOP853", "scipy", 1e-6, "Dormand-Prince 8(5,3)"),
            MethodInfo("RK23", "scipy", 1e-6, "Bogacki-Shampine 3(2)"),
            MethodInfo("BDF", "scipy", 1e-6, "backward differentiation, exact sparse Jacobian",
                       implicit=True),
            MethodInfo("Radau", "scipy", 1e-6, "Radau IIA 5, exact sparse Jacobian",
                       implicit=True),
            MethodInfo("LSODA", "scipy", 1e-6, "Adams/BDF switching (dense Jacobian)",
                       implicit=True),
        ],
    ),
    _engine(
        "jax",
        f"{_P}._jax:JaxEngine",
        "Dormand-Prince in error coordinates with JAX, on a GPU when JAX has one",
        [MethodInfo("RK45", "jax", 1e-8, "Dormand-Prince 5(4) on the whole state", gpu=True)],
        extra="gpu",
    ),
]  # fmt: skip

_BY_NAME: dict[str, EngineInfo] = {e.name: e for e in _ENGINES}
#: The registered engines by name (read-only; :func:`register` adds one).
ENGINES: Mapping[str, EngineInfo] = MappingProxyType(_BY_NAME)


def register(info: EngineInfo) -> None:
    """Add an engine of another kind to the registry (its name must be new).

    ``info.target`` is the import path ``"module:Class"`` of its :class:`Engine` subclass,
    whose ``name`` is ``info.name``; ``info.methods`` its :class:`MethodInfo` entries.
    """
    if not isinstance(info, EngineInfo):
        raise TypeError(f"`info` must be an EngineInfo; got {type(info).__name__}")
    if info.name in _BY_NAME or info.name == "auto":
        raise ValueError(f"an engine named {info.name!r} is registered already: pick a new name")
    if not info.methods:
        raise ValueError(f"engine {info.name!r} has no methods: give at least one MethodInfo")
    _BY_NAME[info.name] = info


def method_names() -> list[str]:
    """Every registered method name, each once, in registry order."""
    names: list[str] = []
    for info in ENGINES.values():
        names += [m for m in info.methods if m not in names]
    return names
