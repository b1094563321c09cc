"""python-control in and out: the exported controllers, wired agent by agent with
python-control's own ``interconnect`` and simulated by its own solver, reproduce
``ss.simulate``."""

from __future__ import annotations

import numpy as np
import pytest

import scalesync as ss

ct = pytest.importorskip("control")


def _closed_loop_by_hand(design: ss.Design, net: ss.Network):
    """The same network wired here from the exported controllers alone, as a user would
    (dense sums, no help from scalesync beyond ``Controller.to_control``)."""
    A, B, C = design.agent.A, design.agent.B, design.agent.C
    n, p = A.shape[0], C.shape[0]
    N = net.n_agents
    Lbar = net.expanded_laplacian().toarray()
    adj = net.adjacency.toarray()
    agents = [
        ct.nlsys(lambda t, x, u, params: A @ x + B @ ss.saturate(u),
                 lambda t, x, u, params: C @ x, states=n, inputs=["u[0]"], outputs=["y[0]"],
                 name=f"agent{i}")
        for i in range(N)
    ]  # fmt: skip
    ctrls = [design.controller(root=i in net.roots).to_control(name=f"ctrl{i}") for i in range(N)]
    exo = ct.nlsys(lambda t, x, u, params: A @ x, lambda t, x, u, params: C @ x, states=n,
                   inputs=0, outputs=["y[0]"], name="exo")  # fmt: skip
    q = ctrls[0].ninputs - p
    connections = []
    for i in range(N):
        connections.append([f"agent{i}.u[0]", f"ctrl{i}.u[0]"])
        zb = [(f"agent{j}", "y[0]", Lbar[i, j]) for j in range(N) if Lbar[i, j]]
        connections.append([f"ctrl{i}.zeta_bar[0]", *zb, ("exo", "y[0]", -Lbar[i].sum())])
        for k in range(q):
            zh = [(f"ctrl{j}", f"xi[{k}]", -adj[i, j]) for j in range(N) if adj[i, j]]
            connections.append([f"ctrl{i}.zeta_hat[{k}]", (f"ctrl{i}", f"xi[{k}]", adj[i].sum()),
                                *zh])  # fmt: skip
    return ct.interconnect([*agents, *ctrls, exo], connections=connections, inplist=[],
                           outlist=[], check_unused=False)  # fmt: skip


@pytest.mark.parametrize("number", [1, 2])
def test_interconnected_exported_controllers_match_simulate(number):
    """Example 1 and 2 with the paper's gains on the paper's 3-agent network, from
    entries of size 1-10 (the inputs saturate). python-control's solve_ivp (DOP853,
    rtol 1e-11) and scalesync's reference engine (DOP853, rtol 1e-11) each lie within
    about K·rtol of the truth (K up to 1e5 on saturated runs): they agree to 1e-6 of the
    initial synchronization error (measured 3.4e-8 and 7.7e-9: a margin of 29× or more)."""
    ex = ss.example(number)
    design = ex.design()
    net = ss.networks.paper_network(1)
    t = np.linspace(0.0, 20.0, 11)
    ref = ss.simulate(design, net, t_final=20.0, t_eval=t, seed=3, engine="scipy",
                      method="DOP853", rtol=1e-11, progress=False)  # fmt: skip
    assert np.abs(ref.u).max() > 1.0  # saturated
    X0 = np.concatenate([*ref.x[0], *ref.controller[0], ref.xr[0]])
    N, n = ref.x.shape[1:]
    E0 = np.linalg.norm(ref.x[0] - ref.xr[0], axis=1).max()
    library = ss.ClosedLoop(design, net).to_control()
    by_hand = _closed_loop_by_hand(design, net) if design.agent.m == 1 else None
    for loop in (library, by_hand):
        if loop is None:
            continue
        resp = ct.input_output_response(
            loop, t, 0, X0, solve_ivp_method="DOP853",
            solve_ivp_kwargs={"rtol": 1e-11, "atol": 1e-13 * np.abs(X0).max()},
        )  # fmt: skip
        states = resp.states.T
        x = states[:, : N * n].reshape(-1, N, n)
        xc = states[:, N * n : -n].reshape(-1, N, ref.controller.shape[2])
        assert np.abs(x - ref.x).max() < 1e-6 * E0
        assert np.abs(xc - ref.controller).max() < 1e-6 * E0
        assert np.abs(states[:, -n:] - ref.xr).max() < 1e-6 * E0
    assert library.state_labels[:n] == [f"agent0_x[{k}]" for k in range(n)]


def test_controller_signals_are_named_after_the_paper():
    d = ss.example(2).design()
    c = d.controller(root=True).to_control()
    m, p, n = d.agent.m, d.agent.p, d.agent.n
    assert c.input_labels == [f"zeta_bar[{k}]" for k in range(p)] + [
        f"zeta_hat[{k}]" for k in range(n + m)
    ]
    assert c.output_labels[:m] == [f"u[{k}]" for k in range(m)]
    assert c.output_labels[m : 2 * m] == [f"sat_u[{k}]" for k in range(m)]
    linear = d.controller().to_control(saturation=False)
    assert isinstance(linear, ct.StateSpace) and linear.name == "controller"
    assert linear.state_labels[:n] == [f"x_hat[{k}]" for k in range(n)]
    np.testing.assert_array_equal(linear.A, d.controller().A_c)


def test_agent_from_control():
    d = ss.example(1).agent
    sys = ct.ss(d.A, d.B, d.C, 0)
    agent = ss.Agent.from_control(sys)
    assert agent.kind == "double_integrator"
    np.testing.assert_array_equal(agent.C, d.C)
    assert ss.Agent.from_control(sys, full_state=True).full_state


@pytest.mark.parametrize(
    ("make", "error", "match"),
    [
        (lambda: ct.tf([1], [1, 0, 0]), TypeError, r"transfer function.*control\.ss\(sys\)"),
        (lambda: ct.ss([[0, 1], [0, 0]], [[0], [1]], [[1, 0]], [[1]]), ValueError,
         r"feedthrough D != 0"),
        (lambda: ct.ss([[1, 1], [0, 1]], [[0], [1]], [[1, 0]], 0, dt=0.1), ValueError,
         r"discrete-time \(dt = 0\.1\)"),
        (lambda: "A B C", TypeError, r"must be a control\.StateSpace"),
    ],
)  # fmt: skip
def test_agent_from_control_refuses_what_it_cannot_use(make, error, match):
    with pytest.raises(error, match=match):
        ss.Agent.from_control(make())
