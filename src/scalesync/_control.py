"""python-control in and out: agents from ``control.StateSpace``, controllers to it.

python-control is imported only here, and only when these are used (extra ``control``).
Signal names follow the paper: a controller has inputs ``zeta_bar[k]`` (what the network
measures, ``Σ_j ℓ̄_ij (y_j - y_r)``) and ``zeta_hat[k]`` (the localized exchange
``Σ_j a_ij (ξ_i - ξ_j)``), and outputs ``u[k]`` (before saturation), ``sat_u[k]`` and
``xi[k]`` (what it sends to its neighbours).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ._saturation import saturate

if TYPE_CHECKING:
    from ._design import Controller, DiscreteController

__all__ = [
    "closed_loop_to_control",
    "controller_to_control",
    "discrete_controller_to_control",
    "import_control",
    "matrices_from_control",
]


def import_control() -> Any:
    """The ``control`` module, or an ImportError naming the extra to install."""
    try:
        import control
    except ImportError as exc:
        raise ImportError("this needs python-control: pip install 'scalesync[control]'") from exc
    return control


def matrices_from_control(sys: Any, *, full_state: bool = False) -> tuple[Any, Any, Any]:
    """``(A, B, C)`` of an agent from a continuous-time ``control.StateSpace``
    ``(A, B, C, 0)``, checked; ``C`` is None with ``full_state=True`` (``C = I``)."""
    control = import_control()
    if isinstance(sys, control.TransferFunction):
        raise TypeError(
            "`sys` is a transfer function; scalesync's agents are state-space models: pass "
            "control.ss(sys) (and check that its states are the ones you mean)"
        )
    if not isinstance(sys, control.StateSpace):
        raise TypeError(
            f"`sys` must be a control.StateSpace; got {type(sys).__name__} (a nonlinear or "
            "interconnected system has no (A, B, C) to design from)"
        )
    if sys.isdtime(strict=True):
        raise ValueError(
            f"`sys` is discrete-time (dt = {sys.dt}); the paper's agents are continuous-time: "
            "pass the continuous model (for example before control.sample_system)"
        )
    D = np.asarray(sys.D, dtype=np.float64)
    if D.size and np.any(D != 0):
        raise ValueError(
            "`sys` has a direct feedthrough D != 0; the agents of the paper have y = C x: "
            "pass a model with D = 0"
        )
    C = None if full_state else np.asarray(sys.C)
    return np.asarray(sys.A), np.asarray(sys.B), C


def _names(base: str, count: int) -> list[str]:
    return [f"{base}[{k}]" for k in range(count)]


def controller_to_control(
    ctrl: Controller, *, name: str | None = None, saturation: bool = True
) -> Any:
    """The controller ``ctrl`` as a python-control system with the paper's signal names.

    ``saturation=True`` (default): a ``control.InterconnectedSystem`` with the controller's
    own saturation inside (the protocols feed their own ``σ(u)`` back), inputs ``zeta_bar``
    and ``zeta_hat``, outputs ``u``, ``sat_u`` and ``xi``. ``saturation=False``: the linear
    part alone, a ``control.StateSpace`` whose input ``sat_u`` the caller connects.
    """
    control = import_control()
    m = ctrl.F_c.shape[0]
    p = ctrl.C_c.shape[1]
    q = ctrl.D_c.shape[1]
    k = ctrl.H_c.shape[0]
    label = name or ("root_controller" if ctrl.root else "controller")
    linear = _linear_part(ctrl, f"{label}_linear" if saturation else label)
    if not saturation:
        return linear
    level = ctrl.saturation
    sat = control.nlsys(
        None,
        lambda t, x, u, params: saturate(np.asarray(u), level),
        inputs=_names("u", m),
        outputs=_names("sat_u", m),
        name=f"{label}_saturation",
    )
    return control.interconnect(
        [linear, sat],
        connections=[
            [f"{sat.name}.u", f"{linear.name}.u"],
            [f"{linear.name}.sat_u", f"{sat.name}.sat_u"],
        ],
        inplist=[f"{linear.name}.zeta_bar", f"{linear.name}.zeta_hat"],
        inputs=_names("zeta_bar", p) + _names("zeta_hat", q),
        outlist=[f"{linear.name}.u", f"{sat.name}.sat_u", f"{linear.name}.xi"],
        outputs=_names("u", m) + _names("sat_u", m) + _names("xi", k),
        states=_state_names(ctrl),
        name=label,
    )


def discrete_controller_to_control(ctrl: DiscreteController, *, name: str | None = None) -> Any:
    """The linear part of the sampled controller ``ctrl`` as a discrete-time
    ``control.StateSpace`` (``dt = ctrl.period``): inputs ``sat_u``, ``zeta_bar`` and
    ``zeta_hat``, outputs ``u`` and ``xi``."""
    label = name or ("root_controller" if ctrl.root else "controller")
    return _linear_part(ctrl, label, ctrl.period)


def _linear_part(ctrl: Controller | DiscreteController, name: str, dt: float | None = None) -> Any:
    """``ctrl``'s linear part as a ``control.StateSpace`` (continuous when ``dt`` is None):
    inputs ``sat_u``, ``zeta_bar``, ``zeta_hat``; outputs ``u``, ``xi``."""
    control = import_control()
    X, Y, Z, W = (getattr(ctrl, key) for key in ctrl._matrices[:4])
    m, p, q = Y.shape[1], Z.shape[1], W.shape[1]
    k = ctrl.H_c.shape[0]
    args = [
        X,
        np.hstack([Y, Z, W]),
        np.vstack([ctrl.F_c, ctrl.H_c]),
        np.block(
            [
                [np.zeros((m, m)), np.zeros((m, p)), np.zeros((m, q))],
                [ctrl.E_c, np.zeros((k, p)), np.zeros((k, q))],
            ]
        ),
    ]
    return control.ss(
        *args,
        *([] if dt is None else [dt]),
        inputs=_names("sat_u", m) + _names("zeta_bar", p) + _names("zeta_hat", q),
        outputs=_names("u", m) + _names("xi", k),
        states=_state_names(ctrl),
        name=name,
    )


def _state_names(ctrl: Controller | DiscreteController) -> list[str]:
    out: list[str] = []
    for block in ctrl.state:  # "chi[2]", "x_hat[2]"
        base, size = block.rstrip("]").split("[")
        out += _names(base, int(size))
    return out


def closed_loop_to_control(loop: Any, *, name: str = "network") -> Any:
    """The networked closed loop ``loop`` (a :class:`ClosedLoop`) in python-control.

    N agents ``x' = A x + B σ(u)`` (named ``agent{i}``, output ``y``), the N exported
    controllers (``ctrl{i}``; root agents' differ), the exosystem (``exo``) and the network
    sums ``ζ̄_i = Σ_j ℓ̄_ij (y_j - y_r)`` and ``ζ̂_i = Σ_j a_ij (ξ_i - ξ_j)`` as the
    connections of ``control.interconnect``. Its states are, in order, every agent's
    ``x_i``, every controller's ``x_c,i`` (``(x̂_i, χ_i)`` or ``χ_i``) and ``x_r``: the
    initial state of ``simulate``'s ``(x0, controller0, xr0)`` is
    ``np.concatenate([*x0, *controller0, xr0])``.
    """
    import dataclasses

    control = import_control()
    d, net = loop.design, loop.network
    A, B, C = d.agent.A, d.agent.B, d.agent.C
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    level = loop.saturation
    N = net.n_agents
    Lbar = net.expanded_laplacian().tocsr()
    adj = net.adjacency.tocsr()
    roots = set(net.roots)
    systems = [
        control.nlsys(
            lambda t, x, u, params: A @ x + B @ saturate(u, level),
            lambda t, x, u, params: C @ x,
            states=_names("x", n),
            inputs=_names("u", m),
            outputs=_names("y", p),
            name=f"agent{i}",
        )
        for i in range(N)
    ]
    ctrls = {
        root: dataclasses.replace(d.controller(root=root), saturation=level)
        for root in (False, True)
    }
    systems += [controller_to_control(ctrls[i in roots], name=f"ctrl{i}") for i in range(N)]
    systems.append(
        control.nlsys(
            lambda t, x, u, params: A @ x,
            lambda t, x, u, params: C @ x,
            states=_names("x", n),
            inputs=0,
            outputs=_names("y", p),
            name="exo",
        )
    )
    q = ctrls[False].D_c.shape[1]  # size of ξ and ζ̂
    connections: list[list[Any]] = []
    for i in range(N):
        row = slice(Lbar.indptr[i], Lbar.indptr[i + 1])
        lbar = list(zip(Lbar.indices[row], Lbar.data[row], strict=True))
        arow = slice(adj.indptr[i], adj.indptr[i + 1])
        neighbours = list(zip(adj.indices[arow], adj.data[arow], strict=True))
        degree = float(sum(w for _, w in neighbours))
        connections += [[f"agent{i}.u[{k}]", f"ctrl{i}.u[{k}]"] for k in range(m)]
        for k in range(p):
            connections.append(
                [
                    f"ctrl{i}.zeta_bar[{k}]",
                    *((f"agent{j}", f"y[{k}]", float(w)) for j, w in lbar),
                    ("exo", f"y[{k}]", -float(sum(w for _, w in lbar))),
                ]
            )
        for k in range(q):
            connections.append(
                [
                    f"ctrl{i}.zeta_hat[{k}]",
                    (f"ctrl{i}", f"xi[{k}]", degree),
                    *((f"ctrl{j}", f"xi[{k}]", -float(w)) for j, w in neighbours),
                ]
            )
    # each controller's sat_u output is there for whoever needs it; the agents saturate
    # their own copy of u, so it stays unconnected
    return control.interconnect(
        systems, connections=connections, inplist=[], outlist=[], check_unused=False, name=name
    )
