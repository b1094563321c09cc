"""The per-agent controller in the general form of Problem 1.

    x_c' = A_c x_c + B_c σ(u) + C_c ζ̄ + D_c ζ̂,     u = F_c x_c,
    ξ    = H_c x_c + E_c σ(u),                      ζ̂ = Σ_j a_ij (ξ_i - ξ_j),

where ``ζ̄ = Σ_j ℓ̄_ij (y_j - y_r)`` is what the network measures. The paper's ξ of the
partial-state protocols contains the agent's own saturated input ``σ(u)``; ``E_c`` carries
that part (it is zero for full-state coupling). Root agents (``ι_i = 1``) get different
``A_c``/``B_c``: every protocol contains ``ι_i`` terms.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._checks import Matrix
from ._form import ControllerForm
from ._protocol import ProtocolSpec

if TYPE_CHECKING:
    from ._discrete import DiscreteController

__all__ = ["Controller", "build_controller"]

_MATRICES = ("A_c", "B_c", "C_c", "D_c", "F_c", "H_c", "E_c")


@dataclass(frozen=True)
class Controller(ControllerForm):
    """One agent's protocol as matrices, implementable without scalesync.

    Attributes
    ----------
    protocol : ProtocolSpec
        Which of the six protocols.
    root : bool
        Whether this is the controller of a root agent (``ι_i = 1``).
    A_c, B_c, C_c, D_c, F_c, H_c, E_c : ndarray
        The general form above.
    state : tuple of str
        The blocks of ``x_c`` in order, with sizes (``("χ[n]",)`` or ``("x̂[n]", "χ[n]")``).
    exchanged : tuple of str
        The blocks of ξ sent to neighbours.
    saturation : float
        Saturation level of ``σ`` (1 in the paper).
    """

    protocol: ProtocolSpec
    root: bool
    A_c: Matrix
    B_c: Matrix
    C_c: Matrix
    D_c: Matrix
    F_c: Matrix
    H_c: Matrix
    E_c: Matrix
    state: tuple[str, ...]
    exchanged: tuple[str, ...]
    saturation: float = 1.0

    _matrices: ClassVar[tuple[str, ...]] = _MATRICES

    def derivative(
        self, x_c: ArrayLike, zeta_bar: ArrayLike, zeta_hat: ArrayLike
    ) -> NDArray[np.float64]:
        """``x_c'`` given the measured ``ζ̄`` and the exchanged ``ζ̂``."""
        return self._affine(x_c, zeta_bar, zeta_hat)

    def discretize(self, period: float) -> DiscreteController:
        """This controller on a digital clock: the exact zero-order-hold discretization.

        Parameters
        ----------
        period : float
            The sampling period ``h > 0``.

        Returns
        -------
        DiscreteController
            ``x_c[k+1] = A_d x_c[k] + B_d σ(u[k]) + C_d ζ̄[k] + D_d ζ̂[k]`` with
            ``A_d = exp(A_c h)`` and the input matrices integrated exactly over the period
            with ``σ(u[k])``, ``ζ̄[k]`` and ``ζ̂[k]`` held: what
            ``simulate(sampling=Sampling(period=h))`` runs on each agent.
        """
        from ._discrete import discretize

        return discretize(self, period)

    def to_control(self, *, name: str | None = None, saturation: bool = True) -> Any:
        """This controller as a python-control system, with the paper's signal names.

        Parameters
        ----------
        name : str, optional
            The system's name (default ``"controller"`` or ``"root_controller"``).
        saturation : bool, default True
            Include the controller's own saturation (the protocols use ``σ(u)``): a
            ``control.InterconnectedSystem`` with inputs ``zeta_bar[k]``, ``zeta_hat[k]``
            and outputs ``u[k]``, ``sat_u[k]``, ``xi[k]``. ``False``: the linear part, a
            ``control.StateSpace`` with ``sat_u[k]`` as an input too.

        Returns
        -------
        control.InterconnectedSystem or control.StateSpace
            Its states are named after :attr:`state` (``x_hat[k]``, ``chi[k]``).

        Raises
        ------
        ImportError
            Without python-control (extra ``control``).
        """
        from .._control import controller_to_control

        return controller_to_control(self, name=name, saturation=saturation)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable description (matrices as nested lists)."""
        out: dict[str, Any] = {
            "form": "x_c' = A_c x_c + B_c sat(u) + C_c zeta_bar + D_c zeta_hat; u = F_c x_c; "
            "xi = H_c x_c + E_c sat(u); zeta_hat_i = sum_j a_ij (xi_i - xi_j); "
            "zeta_bar_i = sum_j lbar_ij (y_j - y_r)",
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


def build_controller(
    protocol: ProtocolSpec,
    *,
    A: Matrix,
    B: Matrix,
    C: Matrix,
    F: Matrix | None,
    feedback: Matrix,
    root: bool,
    coupling_gain: float = 1.0,
) -> Controller:
    """Assemble the general form of ``protocol`` for one agent (``feedback`` includes ρ).

    ``coupling_gain`` ``c`` multiplies the network terms of the χ equation (1 in the paper).
    """
    n, m = B.shape
    iota = 1.0 if root else 0.0
    c = coupling_gain
    I, Z = np.eye(n), np.zeros((n, n))
    if protocol.coupling == "full":
        # χ' = Aχ + Bσ(u) + c(ζ̄ - ζ̂ - ιχ),  ξ = χ
        return Controller(
            protocol=protocol,
            root=root,
            A_c=A - c * iota * I,
            B_c=B,
            C_c=c * I,
            D_c=-c * I,
            F_c=feedback,
            H_c=I,
            E_c=np.zeros((n, m)),
            state=(f"chi[{n}]",),
            exchanged=(f"chi[{n}]",),
        )
    assert F is not None
    p = C.shape[0]
    # x̂' = A x̂ + B ζ̂2 + F(ζ̄ - C x̂) + ι B σ(u);  χ' = Aχ + Bσ(u) + c(x̂ - ζ̂1 - ιχ)
    A_c = np.block([[A - F @ C, Z], [c * I, A - c * iota * I]])
    B_c = np.vstack([iota * B, B])
    C_c = np.vstack([F, np.zeros((n, p))])
    D_c = np.block([[np.zeros((n, n)), B], [-c * I, np.zeros((n, m))]])
    H_c = np.block([[Z, I], [np.zeros((m, n)), np.zeros((m, n))]])
    E_c = np.vstack([np.zeros((n, m)), np.eye(m)])
    return Controller(
        protocol=protocol,
        root=root,
        A_c=A_c,
        B_c=B_c,
        C_c=C_c,
        D_c=D_c,
        F_c=np.hstack([np.zeros((m, n)), feedback]),
        H_c=H_c,
        E_c=E_c,
        state=(f"x_hat[{n}]", f"chi[{n}]"),
        exchanged=(f"chi[{n}]", f"sat(u)[{m}]"),
    )
