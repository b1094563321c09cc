"""The per-agent controller on a digital clock: the exact zero-order-hold discretization.

A controller sampled every ``h`` reads ``ζ̄`` and ``ζ̂`` at its sample instants ``t_k``,
applies ``σ(u[k])`` to its agent until the next one (a zero-order hold) and updates its
state by the exact discretization of its continuous dynamics with those inputs held::

    x_c[k+1] = A_d x_c[k] + B_d σ(u[k]) + C_d ζ̄[k] + D_d ζ̂[k],    u[k] = F_c x_c[k],
    ξ[k]     = H_c x_c[k] + E_c σ(u[k]),

with ``A_d = exp(A_c h)`` and ``[B_d C_d D_d] = ∫_0^h exp(A_c s) ds [B_c C_c D_c]``. The
held ``σ(u[k])`` is exactly what its agent receives, so the observer of the partial-state
protocols models its agent's input without error. This is what ``simulate(sampling=...)``
runs, agent by agent.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._linalg import zoh
from .._validation import as_positive_float
from ._checks import Matrix
from ._form import ControllerForm
from ._protocol import ProtocolSpec

if TYPE_CHECKING:
    from ._controller import Controller

__all__ = ["DiscreteController", "discretize"]

_MATRICES = ("A_d", "B_d", "C_d", "D_d", "F_c", "H_c", "E_c")


@dataclass(frozen=True)
class DiscreteController(ControllerForm):
    """One agent's protocol on a digital clock of period :attr:`period` (see the module).

    Attributes
    ----------
    protocol : ProtocolSpec
    root : bool
        Whether this is the controller of a root agent (``ι_i = 1``).
    period : float
        The sampling period ``h``.
    A_d, B_d, C_d, D_d : ndarray
        The update ``x_c[k+1] = A_d x_c[k] + B_d σ(u[k]) + C_d ζ̄[k] + D_d ζ̂[k]``.
    F_c, H_c, E_c : ndarray
        ``u[k] = F_c x_c[k]`` and ``ξ[k] = H_c x_c[k] + E_c σ(u[k])``, as in continuous time.
    state, exchanged : tuple of str
        The blocks of ``x_c`` and of ``ξ`` (as :class:`~scalesync.Controller`'s).
    saturation : float
        Saturation level of ``σ``.
    """

    protocol: ProtocolSpec
    root: bool
    period: float
    A_d: Matrix
    B_d: Matrix
    C_d: Matrix
    D_d: Matrix
    F_c: Matrix
    H_c: Matrix
    E_c: Matrix
    state: tuple[str, ...]
    exchanged: tuple[str, ...]
    saturation: float = 1.0

    _matrices: ClassVar[tuple[str, ...]] = _MATRICES

    def step(
        self, x_c: ArrayLike, zeta_bar: ArrayLike, zeta_hat: ArrayLike
    ) -> NDArray[np.float64]:
        """``x_c[k+1]`` from ``x_c[k]`` and the ``ζ̄[k]``, ``ζ̂[k]`` read at the sample."""
        return self._affine(x_c, zeta_bar, zeta_hat)

    def to_control(self, *, name: str | None = None) -> Any:
        """The linear part as a discrete-time ``control.StateSpace`` (``dt = period``).

        Inputs ``sat_u[k]``, ``zeta_bar[k]``, ``zeta_hat[k]``; outputs ``u[k]`` and
        ``xi[k]``; the caller closes the saturation ``sat_u = σ(u)``. Its states are named
        after :attr:`state`.

        Raises
        ------
        ImportError
            Without python-control (extra ``control``).
        """
        from .._control import discrete_controller_to_control

        return discrete_controller_to_control(self, name=name)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable description (matrices as nested lists)."""
        out: dict[str, Any] = {
            "form": "x_c[k+1] = A_d x_c[k] + B_d sat(u[k]) + C_d zeta_bar[k] + D_d zeta_hat[k]; "
            "u[k] = F_c x_c[k]; xi[k] = H_c x_c[k] + E_c sat(u[k]); sat(u[k]) held until "
            "the next sample",
            "period": self.period,
            "protocol": self.protocol.number,
            "kind": self.protocol.kind,
            "coupling": self.protocol.coupling,
            "root": self.root,
            "state": list(self.state),
            "exchanged": list(self.exchanged),
            "saturation": self.saturation,
        }
        out.update({name: getattr(self, name).tolist() for name in _MATRICES})
        return out


def discretize(ctrl: Controller, period: Any) -> DiscreteController:
    """The exact zero-order-hold discretization of ``ctrl`` over ``period``."""
    h = as_positive_float(period, "period")
    Phi, Gam = zoh(ctrl.A_c, np.hstack([ctrl.B_c, ctrl.C_c, ctrl.D_c]), h)
    m, p = ctrl.B_c.shape[1], ctrl.C_c.shape[1]
    return DiscreteController(
        protocol=ctrl.protocol,
        root=ctrl.root,
        period=h,
        A_d=Phi,
        B_d=Gam[:, :m],
        C_d=Gam[:, m : m + p],
        D_d=Gam[:, m + p :],
        F_c=ctrl.F_c,
        H_c=ctrl.H_c,
        E_c=ctrl.E_c,
        state=ctrl.state,
        exchanged=ctrl.exchanged,
        saturation=ctrl.saturation,
    )
