"""The simulation engines: their contract, their registry and the engines themselves.

:func:`scalesync.simulate` takes ``engine=`` as a registered name (the keys of
:data:`ENGINES`) or as an instance of an :class:`Engine`, such as
``NumbaEngine(values="literal")``. Each engine's methods, default tolerances and
capabilities (events, threads, batch, GPU) are in :data:`ENGINES`; the contract an engine
fulfils is :class:`Engine`'s, and the one a compiled method fulfils is described in
docs/simulation.md ("Adding a method").
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from ._simulate._engines._base import Engine, Start
from ._simulate._engines._registry import ENGINES, EngineInfo, MethodInfo, register
from ._simulate._options import RunOptions
from ._simulate._outcome import DIVERGENCE, EVENT_SCAN, EVENT_TOL, Outcome, Status

if TYPE_CHECKING:
    from ._simulate._engines._jax import JaxEngine
    from ._simulate._engines._numba._engine import NumbaEngine
    from ._simulate._engines._scipy import ScipyEngine

__all__ = [
    "DIVERGENCE",
    "ENGINES",
    "EVENT_SCAN",
    "EVENT_TOL",
    "Engine",
    "EngineInfo",
    "JaxEngine",
    "MethodInfo",
    "NumbaEngine",
    "Outcome",
    "RunOptions",
    "ScipyEngine",
    "Start",
    "Status",
    "register",
]

_LAZY = {
    "NumbaEngine": "scalesync._simulate._engines._numba._engine",
    "ScipyEngine": "scalesync._simulate._engines._scipy",
    "JaxEngine": "scalesync._simulate._engines._jax",
}


def __getattr__(name: str) -> Any:
    """The engine classes, imported when first named (Numba and JAX load only then)."""
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'scalesync.engines' has no attribute {name!r}")
