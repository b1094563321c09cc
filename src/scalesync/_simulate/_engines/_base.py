"""The engine contract: what an engine is given, what it must return, and what it may assume.

An engine integrates one closed loop (:class:`~scalesync.ClosedLoop`) from given initial
states over ``[0, t_final]``. :func:`scalesync.simulate` validates every option (against
the registry, :mod:`._registry`), draws the initial states, picks the method, fills in the
defaults and hands the engine a frozen :class:`~scalesync._simulate._options.RunOptions`;
the engine returns one :class:`~scalesync._simulate._outcome.Outcome`.

The contract is :class:`Engine`'s docstring.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from .._model import ClosedLoop
    from .._options import RunOptions
    from .._outcome import Outcome

__all__ = ["Engine", "Start"]


@dataclass(frozen=True, eq=False)
class Start:
    """The initial states of one run: agents ``x0`` (N, n), protocols ``controller0``
    (N, n_c) and the exosystem ``xr0`` (n,)."""

    x0: NDArray[np.float64]
    controller0: NDArray[np.float64]
    xr0: NDArray[np.float64]

    @property
    def sync_error(self) -> float:
        """``max_i ||x_i - x_r||`` at ``t = 0`` (1 when it is 0, as a scale)."""
        err = float(np.linalg.norm(self.x0 - self.xr0, axis=1).max())
        return err if err > 0 else 1.0


class Engine(ABC):
    """A simulation engine.

    The subclassing contract, as SciPy's ``OdeSolver`` has one: a subclass sets ``name``
    (its registry key) and implements :meth:`Engine.run`, which must

    - integrate with ``options.method`` (one of the engine's registered methods) to
      ``options.rtol`` and ``options.atol``;
    - record at ``options.t_eval`` when given, else at the accepted steps (or evenly spaced
      times), at most ``options.max_points`` of them, thinning by halves (without
      ``t_eval`` the first record is ``t = 0``); a run that stops early (the event, a
      budget, a failure) closes the record with the state it stopped at;
    - stop at the ``until`` event when ``options.until`` is set: the first time the relative
      synchronization error ``max_i ||x_i - x_r|| / (its value at 0)`` falls to it, located
      with :func:`~scalesync._simulate._outcome.locate` on the step's interpolant;
    - stop with ``Status.BUDGET`` when ``options.max_steps`` accepted steps or
      ``options.max_wall_time`` seconds are spent, with ``Status.DIVERGED`` by the one
      divergence rule (:func:`~scalesync._simulate._outcome.divergence_bound`, checked after
      every accepted step), and with ``Status.FAILED`` when the solver cannot go on; messages
      come from :func:`~scalesync._simulate._outcome.status_message`;
    - show progress when ``options.progress`` (:func:`scalesync._progress.time_bar`), run on
      ``options.threads`` threads where it has the ``threads`` capability, and leave no
      process-wide setting changed when it returns or raises.

    An engine may raise :class:`ImportError` from :meth:`Engine.require` when what it needs is
    not installed; it must not validate user input (that is done before it is called).
    """

    #: The engine's key in the registry and in ``simulate(engine=...)``.
    name: ClassVar[str]

    def available(self) -> bool:
        """Whether what the engine needs is installed."""
        return True

    def options(self) -> dict[str, Any]:
        """The engine's own settings (recorded in ``sim.settings["engine_options"]``)."""
        return {}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.options().items())
        return f"{type(self).__name__}({args})"

    def require(self) -> None:
        """Raise :class:`ImportError`, saying what to install, when not :meth:`available`."""
        if not self.available():
            raise ImportError(f"engine {self.name!r} is not available here")

    @abstractmethod
    def run(self, loop: ClosedLoop, start: Start, options: RunOptions) -> Outcome:
        """Integrate ``loop`` from ``start`` as ``options`` say."""
