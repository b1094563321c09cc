"""The per-agent controller: wired agent by agent, it obeys the paper's error dynamics.

With x̃ = x - 1⊗x_r, e = x̃ - χ and ē = (L̄⊗I)x̃ - x̂ the proofs show, for *any* state and
whatever the saturation does,

    ė = (I⊗A - L̄⊗I) e (+ ē for partial-state),     ē' = (I⊗(A - FC)) ē.

The test evaluates one step of the networked system using only ``Controller`` objects,
agent by agent, and checks both identities.
"""

import dataclasses
import json

import numpy as np
import pytest

import scalesync as ss
from conftest import ALL_PROTOCOLS


def _network_derivatives(design, net, x, xr, xc):
    """Derivatives of agents, exosystem and controllers, wired agent by agent."""
    A, B, C = design.agent.A, design.agent.B, design.agent.C
    N = net.n_agents
    adj = net.adjacency.toarray()
    Lbar = net.expanded_laplacian().toarray()
    ctrl = [design.controller(root=bool(net.iota[i])) for i in range(N)]
    y, yr = x @ C.T, C @ xr
    xi = np.array([ctrl[i].message(xc[i]) for i in range(N)])
    dx = np.empty_like(x)
    dxc = np.empty_like(xc)
    for i in range(N):
        zeta_bar = sum(Lbar[i, j] * (y[j] - yr) for j in range(N))
        zeta_hat = sum(adj[i, j] * (xi[i] - xi[j]) for j in range(N))
        dxc[i] = ctrl[i].derivative(xc[i], zeta_bar, zeta_hat)
        dx[i] = A @ x[i] + B @ ss.saturate(ctrl[i].input(xc[i]))
    return dx, A @ xr, dxc, Lbar


@pytest.mark.parametrize("c", [1.0, 2.5])
@pytest.mark.parametrize(("number", "kind", "coupling"), ALL_PROTOCOLS)
def test_controller_obeys_the_error_dynamics(designs, number, kind, coupling, c):
    """With a coupling gain c: ė = (I⊗A - c L̄⊗I) e (+ c ē); c = 1 is the paper's protocol."""
    d = dataclasses.replace(designs[number], coupling_gain=c)
    n = d.agent.n
    net = ss.networks.forest(6, n_roots=2, extra_edges=5, seed=1)
    rng = np.random.default_rng(number)
    N = net.n_agents
    x = 20 * rng.standard_normal((N, n))  # large: inputs saturate
    xr = 5 * rng.standard_normal(n)
    nc = d.controller().n_c
    xc = 20 * rng.standard_normal((N, nc))
    dx, dxr, dxc, Lbar = _network_derivatives(d, net, x, xr, xc)
    assert np.any(np.abs([d.controller().input(v) for v in xc]) > 1)  # saturation is active
    chi, dchi = xc[:, -n:], dxc[:, -n:]
    xt, dxt = x - xr, dx - dxr
    e, de = xt - chi, dxt - dchi
    A = d.agent.A
    expected = e @ A.T - c * Lbar @ e
    if coupling == "partial":
        xhat, dxhat = xc[:, :n], dxc[:, :n]
        ebar = Lbar @ xt - xhat
        debar = Lbar @ dxt - dxhat
        expected = expected + c * ebar
        AF = A - d.gains.F @ d.agent.C
        np.testing.assert_allclose(debar, ebar @ AF.T, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(de, expected, rtol=1e-10, atol=1e-9)


@pytest.mark.parametrize(("number", "kind", "coupling"), ALL_PROTOCOLS)
def test_controller_shapes_and_root_difference(designs, number, kind, coupling):
    d = designs[number]
    n, m, p = d.agent.n, d.agent.m, d.agent.p
    c0, c1 = d.controller(), d.controller(root=True)
    nc = n if coupling == "full" else 2 * n
    nxi = n if coupling == "full" else n + m
    assert c0.A_c.shape == (nc, nc) and c0.B_c.shape == (nc, m)
    assert c0.C_c.shape == (nc, p) and c0.D_c.shape == (nc, nxi)
    assert c0.F_c.shape == (m, nc) and c0.H_c.shape == (nxi, nc) and c0.E_c.shape == (nxi, m)
    # root agents differ exactly by the ι terms
    assert not np.allclose(c0.A_c, c1.A_c)
    np.testing.assert_allclose(c0.A_c - c1.A_c, _iota_block(nc, n))
    np.testing.assert_allclose(c0.F_c[:, -n:], d.feedback)


def _iota_block(nc, n):
    out = np.zeros((nc, nc))
    out[-n:, -n:] = np.eye(n)  # the -ι χ term
    return out


def test_controller_export_round_trips(tmp_path):
    d = ss.example(1).design()
    c = d.controller(root=True)
    path = c.save(tmp_path / "controller.json")
    data = json.loads(path.read_text())
    assert data["protocol"] == 4 and data["root"] is True
    np.testing.assert_allclose(data["A_c"], c.A_c)
    # Example 1, written out in the paper: x̂' = (A - FC) x̂ + ...
    np.testing.assert_allclose(np.array(data["A_c"])[:2, :2], [[-1, 1], [-2, 0]])
    np.testing.assert_allclose(np.array(data["F_c"]), [[0, 0, -10, -2]])
    assert not list(tmp_path.glob("*.tmp"))
