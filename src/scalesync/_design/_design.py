"""``design``: pick the protocol for an agent and coupling, design or check every gain."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._agent import Agent
from .._classify import Check
from .._errors import DimensionError, GainError
from .._validation import as_matrix, as_positive_float
from ._checks import Matrix
from ._controller import Controller, build_controller
from ._double import DoubleIntegratorDesigner
from ._mixed import MixedDesigner
from ._neutral import NeutralDesigner
from ._observer import check_observer, design_observer
from ._protocol import GAIN_NAMES, Designer, Gains, ProtocolSpec, protocol_for

__all__ = ["DESIGNERS", "TUNERS", "Design", "design"]

#: ``design(..., tune=name)`` calls ``TUNERS[name](agent, coupling=..., seed=...)``; the
#: tuner (:mod:`scalesync._tuning`, above this module) fills it in when it is imported, so
#: that designing imports neither the tuner nor the simulator.
TUNERS: dict[str, Callable[..., Any]] = {}

#: The designer of each agent class.
DESIGNERS: dict[str, Designer] = {
    d.kind: d for d in (NeutralDesigner(), DoubleIntegratorDesigner(), MixedDesigner())
}

COUPLINGS = ("full", "partial")


@dataclass(frozen=True)
class Design:
    """A protocol with every gain designed (or supplied) and checked.

    Attributes
    ----------
    agent : Agent
        The agent model it was designed for.
    protocol : ProtocolSpec
        Which of the paper's six protocols.
    rho : float
        The scaling ``ρ > 0`` of the feedback.
    gains : Gains
        ``P`` or ``K``, ``Gamma_x``, ``P_d``, and ``F`` (partial-state), as the paper names
        them.
    feedback : ndarray, shape (m, n)
        The state feedback in the agent's coordinates, ``ρ`` included: ``u_i = feedback χ_i``.
    checks : tuple of Check
        Every condition of the protocol, evaluated on the gains, with its margin.
    choices : dict
        How each gain was obtained (``"supplied"`` or the design rule used).
    coupling_gain : float
        ``c`` in ``χ' = Aχ + Bσ(u) + c(ζ̄ - ζ̂ - ιχ)`` (partial-state: ``c(x̂ - ζ̂₁ - ιχ)``);
        1 is the paper's protocol. Any constant ``c > 0`` keeps every theorem: the
        estimation error obeys ``ė = (I⊗A - c L̄⊗I) e (+ c ē)`` and ``A - c λ`` is Hurwitz
        for every eigenvalue ``λ`` of ``L̄``, whatever the graph.
    tuning : Tuning or None
        What :func:`scalesync.tune` optimised, when the design came from it.
    """

    agent: Agent
    protocol: ProtocolSpec
    rho: float
    gains: Gains
    feedback: Matrix = field(repr=False)
    checks: tuple[Check, ...] = field(repr=False)
    choices: dict[str, str] = field(repr=False)
    coupling_gain: float = 1.0
    tuning: Any = field(default=None, repr=False)

    @property
    def coupling(self) -> str:
        """``"full"`` or ``"partial"``."""
        return self.protocol.coupling

    @property
    def linear_loop_eigenvalues(self) -> NDArray[np.complex128]:
        """Eigenvalues of ``A + B·feedback``: one agent's loop while no input saturates."""
        return np.linalg.eigvals(self.agent.A + self.agent.B @ self.feedback).astype(complex)

    @property
    def linear_decay_rate(self) -> float:
        """Slowest decay rate of the linear-regime loop, ``-max Re λ(A + B·feedback)``."""
        return -float(self.linear_loop_eigenvalues.real.max())

    @property
    def observer_eigenvalues(self) -> NDArray[np.complex128] | None:
        """Eigenvalues of ``A - F C`` (partial-state protocols), else ``None``."""
        if self.gains.F is None:
            return None
        return np.linalg.eigvals(self.agent.A - self.gains.F @ self.agent.C).astype(complex)

    def controller(self, *, root: bool = False) -> Controller:
        """The per-agent controller in the general form of Problem 1.

        Parameters
        ----------
        root : bool, default False
            The controller of an agent in the root set (``ι_i = 1``); the others differ.
        """
        if not isinstance(root, bool | np.bool_):
            raise TypeError(f"`root` must be True or False; got {root!r}")
        return build_controller(
            self.protocol,
            A=self.agent.A,
            B=self.agent.B,
            C=self.agent.C,
            F=self.gains.F,
            feedback=self.feedback,
            root=root,
            coupling_gain=self.coupling_gain,
        )

    def summary(self) -> str:
        """The protocol, its gains, how they were chosen, and every check."""
        lines = [self.protocol.name, f"  control law: {self.protocol.feedback}, ρ = {self.rho:g}"]
        if self.coupling_gain != 1.0:
            lines.append(f"  coupling gain c = {self.coupling_gain:g} (1 in the paper)")
        with np.printoptions(precision=4, suppress=True, linewidth=100):
            for name, value in self.gains.as_dict().items():
                text = np.array2string(value, prefix="      ")
                lines.append(f"  {name} ({self.choices.get(name, '')}):\n      {text}")
        ev = self.linear_loop_eigenvalues
        lines.append(
            f"  linear-regime loop A + B·feedback: slowest decay {self.linear_decay_rate:.4g}, "
            f"fastest |λ| {np.abs(ev).max():.4g}"
        )
        obs = self.observer_eigenvalues
        if obs is not None:
            lines.append(
                f"  observer A - F C: slowest decay {-obs.real.max():.4g}, "
                f"fastest |λ| {np.abs(obs).max():.4g}"
            )
        lines.append("  checks:")
        lines.extend(f"    {c}" for c in self.checks)
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()


def _shape_of(name: str, agent: Agent, kind: str) -> tuple[int, int] | None:
    n, m, p = agent.n, agent.m, agent.p
    shapes: dict[str, tuple[int, int] | None] = {
        "P": (n, n),
        "K": (m, n),
        "Gamma_x": (n, n),
        "F": (n, p),
        "P_d": (m, m) if kind == "double_integrator" else None,
    }
    return shapes[name]


def design(
    agent: Agent,
    *,
    coupling: str | None = None,
    rho: float = 1.0,
    kind: str | None = None,
    P: ArrayLike | None = None,
    K: ArrayLike | None = None,
    Gamma_x: ArrayLike | None = None,
    P_d: ArrayLike | None = None,
    F: ArrayLike | None = None,
    observer_decay: float = 0.5,
    target_decay: float = 0.5,
    coupling_gain: float = 1.0,
    tune: str | None = None,
    seed: int = 0,
) -> Design:
    """Design (or check) the protocol for ``agent``: Protocol 1 to 6.

    The protocol follows from the agent's class and the coupling. Gains not supplied are
    designed from ``(A, B, C)`` alone; supplied gains are kept and checked against the same
    conditions.

    Parameters
    ----------
    agent : Agent
        The agent model.
    coupling : {"full", "partial"}, optional
        Full-state coupling needs ``C = I``. Default: ``"full"`` when ``C`` is the identity,
        else ``"partial"``.
    rho : float, default 1
        The scaling ``ρ > 0`` of the feedback (any value works on any network).
    kind : str, optional
        Use this agent class instead of ``agent.kind`` (it must hold; a double integrator
        is also ``"mixed"``).
    P, K, Gamma_x, P_d, F : array_like, optional
        Gains to use instead of designing them. ``K`` of the double-integrator and mixed
        classes is in the coordinates ``Γ_x x``; without ``Gamma_x`` it is taken to be the
        identity, which requires ``A`` to be in the normal form.
    observer_decay : float, default 0.5
        Partial-state: every eigenvalue of the designed ``A - F C`` has real part
        ``<= -observer_decay`` (imaginary-axis modes of ``A`` move to ``-2·observer_decay``).
    target_decay : float, default 0.5
        Mixed class: the slowest decay rate sought for the linear-regime loop
        ``A + B K Γ_x`` (at ``ρ = 1``) while keeping its fastest eigenvalue small.
    coupling_gain : float, default 1
        A constant ``c > 0`` on the network terms of the χ equation (an extension of the
        paper's protocols, which have ``c = 1``; see :attr:`Design.coupling_gain`).
    tune : {"fast"}, optional
        Tune the free parameters for fast synchronization from large initial conditions
        (:func:`scalesync.tune`, minutes of simulation); supplied gains are not allowed.
    seed : int, default 0
        Seed of the tuning (its training networks and initial conditions).

    Returns
    -------
    Design
        The protocol, its gains, their provenance, and every check.

    Raises
    ------
    GainError
        If a supplied gain violates a condition (the message names it and by how much),
        or a gain does not belong to the protocol.
    DimensionError
        If a supplied gain has the wrong shape.
    ValueError
        If ``rho`` or a decay is not positive, or ``coupling`` is unknown.
    AssumptionError
        If ``kind`` names a class the agent is not in.

    Examples
    --------
    >>> import scalesync as ss
    >>> agent = ss.Agent([[0, 1], [0, 0]], [[0], [1]], [[1, 0]])
    >>> d = ss.design(agent, coupling="partial", K=[[-10, -2]], F=[[1], [2]])
    >>> d.protocol.number, d.linear_loop_eigenvalues.round(6).tolist()
    (4, [(-1+3j), (-1-3j)])
    """
    if not isinstance(agent, Agent):
        raise TypeError(f"`agent` must be a scalesync.Agent; got {type(agent).__name__}")
    if tune is not None:
        if tune != "fast":
            raise ValueError(f"`tune` must be 'fast' or None; got {tune!r}")
        given = [
            k
            for k, v in {"P": P, "K": K, "Gamma_x": Gamma_x, "P_d": P_d, "F": F}.items()
            if v is not None
        ]
        fixed = {
            "rho": rho != 1.0,
            "kind": kind is not None,
            "coupling_gain": coupling_gain != 1.0,
            "observer_decay": observer_decay != 0.5,
            "target_decay": target_decay != 0.5,
        }
        given += [k for k, v in fixed.items() if v]
        if given:
            raise ValueError(f"`tune='fast'` chooses the gains itself; do not pass {given}")
        # the tuner sits above design and simulation; it registers itself here
        return TUNERS["fast"](agent, coupling=coupling, seed=seed)
    rho = as_positive_float(rho, "rho")
    observer_decay = as_positive_float(observer_decay, "observer_decay")
    target_decay = as_positive_float(target_decay, "target_decay")
    coupling_gain = as_positive_float(coupling_gain, "coupling_gain")
    if coupling is None:
        coupling = "full" if agent.full_state else "partial"
    if coupling not in COUPLINGS:
        raise ValueError(f"`coupling` must be one of {COUPLINGS}; got {coupling!r}")
    if coupling == "full" and not agent.full_state:
        raise ValueError(
            f"full-state coupling needs C = I, but this agent has C of shape {agent.C.shape}; "
            "pass coupling='partial' or build the Agent without C"
        )
    kind = agent.report.require(kind)
    spec = protocol_for(kind, coupling)
    designer = DESIGNERS[kind]

    raw = {"P": P, "K": K, "Gamma_x": Gamma_x, "P_d": P_d, "F": F}
    supplied: dict[str, Matrix] = {}
    allowed = (*designer.gain_names, *(("F",) if coupling == "partial" else ()))
    for name in GAIN_NAMES:
        if raw[name] is None:
            continue
        if name not in allowed:
            raise GainError(
                f"`{name}` is not a gain of {spec.name}; its gains are {', '.join(allowed)}"
            )
        value = as_matrix(raw[name], name)
        shape = _shape_of(name, agent, kind)
        if shape is not None and value.shape != shape:
            raise DimensionError(f"`{name}` must have shape {shape}; got {value.shape}")
        if name == "Gamma_x" and (cond := np.linalg.cond(value)) > 1e12:
            raise GainError(f"`Gamma_x` must be non-singular; its condition number is {cond:.2e}")
        supplied[name] = value

    gains, choices = designer._design(agent, supplied, {"target_decay": target_decay})
    checks = list(designer.check(agent, gains))
    if coupling == "partial":
        if "F" in supplied:
            gains["F"] = supplied["F"]
            choices["F"] = "supplied"
        else:
            gains["F"] = design_observer(agent.A, agent.C, decay=observer_decay)
            choices["F"] = (
                f"least-effort filter Riccati gain for decay {observer_decay:g} (real parts of "
                f"A - F C <= -{observer_decay:g})"
            )
        checks.append(check_observer(agent.A, agent.C, gains["F"]))
    failed = [c for c in checks if not c.passed]
    if failed:
        raise GainError(f"the gains of {spec.name} violate: " + "; ".join(str(c) for c in failed))
    feedback = rho * designer.feedback(agent, gains)
    return Design(
        agent=agent,
        protocol=spec,
        rho=rho,
        gains=Gains(**gains),
        feedback=feedback,
        checks=tuple(checks),
        choices=choices,
        coupling_gain=coupling_gain,
    )
