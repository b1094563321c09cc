"""The contract of a compiled method: the hooks its kernel code defines, and its host side.

A compiled method is one module in this package. Its text after the line ``# --- kernel
---`` is kernel code: Numba functions that :mod:`._cache` assembles, after the system's
generated functions (:mod:`._codegen`) and the shared step loop (:mod:`._loop`), into one
kernel module per system and method, compiled on first use and cached on disk. Above that
line it defines a :class:`CompiledMethod` subclass, the host side, and imports what the
kernel code names so that the module is also plain, linted, type-checked Python.

The shared loop (:func:`._loop.run`) calls the method by these names, on ``work``: the tuple
of arrays the host side allocated (:meth:`CompiledMethod.work`). ``st`` is the run state and
``ctl`` the run's controls (named fields in :mod:`._loop`), ``PR`` the system's parameters.

``attempt(work, st, ctl, h, PR) -> (err, big)``
    Try a step of size ``h`` from the current point: ``err``, the error norm (``inf`` when
    the candidate is not finite), and ``big``, the candidate's largest entry.
``fit(work, t, h) -> float``
    The step the method takes at time ``t`` where the loop would take ``h`` (at most
    ``h``): ``h`` itself for a method that takes steps of any size (``no_fit``).
``accept(work, st, ctl, h, PR) -> big``
    The step was accepted: finish it (the multirate method integrates each agent's own
    part here) and return the largest entry of what it computed (0 when nothing).
``rows_at(work, st, x, h, out, PR)``
    The full rows ``[χ, ε(, ξ)]`` at fraction ``x`` of the accepted step into ``out``;
    ``x == 1`` is the new point itself, exactly.
``new_error(work, st) -> float``
    The absolute synchronization error ``max_i ||χ_i + ε_i||`` at the new point.
``commit(work, st)``
    Make the new point the current one (and the last stage the next first).
``grow(err, rejected) -> float``, ``shrink(err) -> float``
    Step-size factors after an accepted and a rejected step.
``LANDS_ON_RECORDS``
    True when records cannot be interpolated (the loop then ends steps on record times).

A new method: one module here with its hooks and its :class:`CompiledMethod`, and one
entry in :data:`scalesync._simulate._engines._registry.METHODS`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

__all__ = ["CSR", "CompiledMethod", "Setup"]

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class CSR:
    """The network matrix ``L̄`` as the kernels read it (int64 indices, float64 values)."""

    indptr: NDArray[np.int64]
    indices: NDArray[np.int64]
    data: Array


@dataclass(frozen=True, eq=False)
class Setup:
    """What a method's host side gets: the rows, the network and the system."""

    rows: Array  # (N, S) full rows [chi, eps(, xi)] at t = 0
    csr: CSR
    n: int  # states of one agent
    m: int  # inputs of one agent
    A: Array
    coupling_gain: float
    partial: bool
    rho: float  # bound on the spectral radius of the Jacobian
    exchange: int  # exchanged values per agent
    t_final: float  # the run's horizon
    levels: Array | None = None  # saturation levels (m,)
    iota: Array | None = None  # root indicator per row (N,)
    design: Any = None  # the Design
    sampling: Any = None  # the run's resolved sampling (a sampled-data run), else None
    delay: Any = None  # the run's resolved delays (a delayed run), else None


class CompiledMethod(ABC):
    """The host side of a compiled method (see the module's docstring for the kernel side).

    A subclass gives its class attributes as keywords of its class statement:
    ``class M(CompiledMethod, name=..., generated=..., kernels=...)``.

    Attributes
    ----------
    name : str
        The method's name, as in ``simulate(method=...)``.
    part : {"full", "network"}
        The generated code it needs: every row (``"full"``) or the linear network rows
        alone and the per-agent ``χ`` function (``"network"``).
    generated : tuple of str
        The generated pieces it calls (see :mod:`._codegen`).
    kernels : tuple of str
        The fixed kernel modules of this package it needs besides :mod:`._loop`, its own
        last.
    """

    name: ClassVar[str]
    part: ClassVar[str] = "full"
    generated: ClassVar[tuple[str, ...]]
    kernels: ClassVar[tuple[str, ...]]

    def __init_subclass__(
        cls,
        *,
        name: str,
        generated: tuple[str, ...],
        kernels: tuple[str, ...],
        part: str = "full",
        **kwargs: Any,
    ) -> None:
        super().__init_subclass__(**kwargs)
        if part not in ("full", "network"):
            raise ValueError(f"`part` must be 'full' or 'network'; got {part!r}")
        cls.name, cls.part, cls.generated, cls.kernels = name, part, generated, kernels

    @abstractmethod
    def work(self, setup: Setup, module: Any, params: Array, rtol: float, atol: float) -> Any:
        """Allocate the method's arrays (the kernel's ``work``) and evaluate ``f`` at the
        start; returns ``(work, h0)`` with ``h0`` the first step."""

    @abstractmethod
    def rows(self, work: Any, st: Array) -> Array:
        """The full rows at the current point (a new array)."""

    def order(self, options: Any) -> NDArray[np.int64] | None:
        """The agents' order in memory for a run with ``options`` (the engine's
        :class:`RunOptions`); None: the engine's (its locality order on large networks)."""
        return None

    def failure(self, work: Any) -> str | None:
        """Why the method stopped the run itself, when it did (the run then ends as
        ``failed`` with this message); None otherwise."""
        return None

    def kinks(self, st: Array) -> int | None:
        """The saturation's switches the run located and stepped to (None: it does not
        locate them)."""
        return None

    def nfev(self, st: Array, n_steps: int, n_rejected: int) -> int:
        """Right-hand side evaluations of a run (the start's two included)."""
        return 2 + 6 * (n_steps + n_rejected)
