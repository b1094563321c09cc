"""The simulator: closed forms, agent-by-agent wiring, convergence, failures, bad input."""

import dataclasses

import numpy as np
import pytest
from scipy import linalg
from scipy.integrate import solve_ivp

import scalesync as ss
from conftest import ALL_PROTOCOLS
from scalesync._simulate._model import ClosedLoop
from scalesync.engines import ScipyEngine


def _assembled_matrix(design, net):
    """z' = M z while no input saturates, assembled from the protocol equations with kron.

    Written independently of the simulator: L and diag(ι) enter separately (the
    simulator folds them into L̄), and the σ-exchange is kept as (L ⊗ B K).
    """
    A, B, C = design.agent.A, design.agent.B, design.agent.C
    K = design.feedback
    c = design.coupling_gain
    N, n = net.n_agents, design.agent.n
    L = net.laplacian().toarray()
    D = np.diag(net.iota)
    Lbar = L + D
    I_N, I_n = np.eye(N), np.eye(n)
    Z = np.zeros((N * n, N * n))
    one = np.kron(np.ones((N, 1)), I_n)  # 1 ⊗ I
    zr = np.zeros((N * n, n))
    IA, IBK = np.kron(I_N, A), np.kron(I_N, B @ K)
    exo = np.hstack([np.zeros((n, N * n))] * (2 if design.coupling == "full" else 3) + [A])
    if design.coupling == "full":
        # χ' = Aχ + Bσ + c(ζ̄ - ζ̂ - ιχ), ζ̄ = (L̄ ⊗ I)(x - 1⊗x_r), ζ̂ = (L ⊗ I)χ
        rows = [
            np.hstack([IA, IBK, zr]),
            np.hstack(
                [
                    c * np.kron(Lbar, I_n),
                    IA + IBK - c * np.kron(L, I_n) - c * np.kron(D, I_n),
                    -c * np.kron(Lbar, I_n) @ one,
                ]
            ),
            exo,
        ]
    else:
        F = design.gains.F
        FC = np.kron(Lbar, F @ C)
        rows = [
            np.hstack([IA, Z, IBK, zr]),
            np.hstack(
                [FC, np.kron(I_N, A - F @ C), np.kron(L, B @ K) + np.kron(D, B @ K), -FC @ one]
            ),
            np.hstack(
                [Z, c * np.eye(N * n), IA + IBK - c * np.kron(L, I_n) - c * np.kron(D, I_n), zr]
            ),
            exo,
        ]
    return np.vstack(rows)


@pytest.mark.parametrize("coupling_gain", [1.0, 4.0])
@pytest.mark.parametrize(("number", "kind", "coupling"), ALL_PROTOCOLS)
def test_linear_regime_matches_expm(designs, number, kind, coupling, coupling_gain):
    d = dataclasses.replace(designs[number], coupling_gain=coupling_gain)
    net = ss.networks.forest(5, n_roots=2, extra_edges=4, seed=number)
    loop = ClosedLoop(d, net)
    M = _assembled_matrix(d, net)
    np.testing.assert_allclose(loop.linear_matrix(), M, atol=1e-12)
    rng = np.random.default_rng(number)
    z0 = rng.standard_normal(loop.size)
    x0, c0, xr0 = loop.unpack(z0)
    # scale so that no input saturates over the horizon (checked below)
    t = np.linspace(0.0, 8.0, 41)
    traj = np.array([linalg.expm(M * s) @ z0 for s in t])
    peak = np.abs(loop.inputs(np.array([loop.unpack(z)[1][:, -d.agent.n :] for z in traj]))).max()
    z0 = z0 * (0.5 / peak)
    x0, c0, xr0 = loop.unpack(z0)
    sim = ss.simulate(
        d,
        net,
        x0=x0,
        xr0=xr0,
        controller0=c0,
        t_final=8.0,
        t_eval=t,
        rtol=1e-11,
        atol=1e-13,
        method="DOP853",
        progress=False,
    )
    assert sim.success and np.abs(sim.u).max() < 1.0
    expected = np.array([linalg.expm(M * s) @ z0 for s in t])
    got = np.array([loop.pack(sim.x[k], sim.controller[k], sim.xr[k]) for k in range(t.size)])
    scale = np.abs(expected).max()
    np.testing.assert_allclose(got, expected, atol=1e-8 * scale)


@pytest.mark.parametrize(("number", "kind", "coupling"), ALL_PROTOCOLS)
def test_jacobian_matches_finite_differences(designs, number, kind, coupling):
    loop = ClosedLoop(designs[number], ss.networks.paper_network(2))
    z = 3.0 * np.random.default_rng(0).standard_normal(loop.size)
    J = loop.jacobian(0.0, z).toarray()
    h = 1e-6
    fd = np.column_stack(
        [
            (loop.rhs(0.0, z + h * e) - loop.rhs(0.0, z - h * e)) / (2 * h)
            for e in np.eye(loop.size)
        ]
    )
    np.testing.assert_allclose(J, fd, atol=1e-6 * max(1.0, np.abs(J).max()))


@pytest.mark.parametrize(("number", "kind", "coupling"), ALL_PROTOCOLS)
def test_per_agent_controllers_match_the_vectorised_simulator(designs, number, kind, coupling):
    """Controllers from design.controller(), wired agent by agent, with saturation active."""
    d = designs[number]
    net = ss.networks.forest(4, n_roots=2, extra_edges=3, seed=2)
    N, n = net.n_agents, d.agent.n
    A, B, C = d.agent.A, d.agent.B, d.agent.C
    adj = net.adjacency.toarray()
    Lbar = net.expanded_laplacian().toarray()
    ctrl = [d.controller(root=bool(net.iota[i])) for i in range(N)]
    nc = ctrl[0].n_c

    def rhs(t, w):
        x = w[: N * n].reshape(N, n)
        xc = w[N * n : N * (n + nc)].reshape(N, nc)
        xr = w[-n:]
        y, yr = x @ C.T, C @ xr
        xi = [ctrl[i].message(xc[i]) for i in range(N)]
        dx, dxc = np.empty_like(x), np.empty_like(xc)
        for i in range(N):
            zeta_bar = sum(Lbar[i, j] * (y[j] - yr) for j in range(N))
            zeta_hat = sum(adj[i, j] * (xi[i] - xi[j]) for j in range(N))
            dxc[i] = ctrl[i].derivative(xc[i], zeta_bar, zeta_hat)
            dx[i] = A @ x[i] + B @ ss.saturate(ctrl[i].input(xc[i]))
        return np.concatenate([dx.ravel(), dxc.ravel(), A @ xr])

    rng = np.random.default_rng(number)
    x0, c0, xr0 = (
        5 * rng.standard_normal((N, n)),
        5 * rng.standard_normal((N, nc)),
        rng.standard_normal(n),
    )
    t = np.linspace(0, 3, 7)
    ref = solve_ivp(
        rhs,
        (0, 3),
        np.concatenate([x0.ravel(), c0.ravel(), xr0]),
        t_eval=t,
        rtol=1e-10,
        atol=1e-12,
        method="DOP853",
    )
    sim = ss.simulate(
        d,
        net,
        x0=x0,
        xr0=xr0,
        controller0=c0,
        t_final=3.0,
        t_eval=t,
        rtol=1e-10,
        atol=1e-12,
        method="DOP853",
        progress=False,
    )
    assert np.abs(sim.u).max() > 1.0  # saturation is exercised
    # two right-hand sides (per agent and vectorised) round differently, which can move
    # an accept/reject decision at a kink of sat(): each run lies within K·rtol of the
    # truth, K up to 1e5 on saturated runs (measured 1e-8 of the state scale here), so
    # the bound is 1e-5 of the state scale (rtol 1e-10: 10× over K·rtol)
    tol = 1e-5 * np.abs(ref.y).max()
    np.testing.assert_allclose(sim.x, ref.y[: N * n].T.reshape(-1, N, n), atol=tol)
    np.testing.assert_allclose(
        sim.controller, ref.y[N * n : N * (n + nc)].T.reshape(-1, N, nc), atol=tol
    )


def test_error_coordinates_decay_like_linear_systems(designs):
    """ē' = (I ⊗ (A - FC)) ē whatever the saturation does: check against expm."""
    d = designs[4]
    net = ss.networks.paper_network(2)
    sim = ss.simulate(
        d,
        net,
        t_final=6.0,
        t_eval=np.linspace(0, 6, 13),
        seed=3,
        ic_size=(10, 100),
        rtol=1e-10,
        progress=False,
    )
    Lbar = net.expanded_laplacian().toarray()
    xt = sim.x - sim.xr[:, None, :]
    ebar = np.einsum("ij,tjk->tik", Lbar, xt) - sim.x_hat
    AF = d.agent.A - d.gains.F @ d.agent.C
    for k, s in enumerate(sim.t):
        np.testing.assert_allclose(ebar[k], ebar[0] @ linalg.expm(AF * s).T, rtol=1e-6, atol=1e-5)


LARGE = {
    "neutrally_stable": lambda designs: designs[1],
    "double_integrator": lambda designs: designs[4],
    "mixed": lambda designs: ss.example(2).design(),
}


@pytest.mark.parametrize("kind", sorted(LARGE))
def test_entries_of_size_100_synchronize(designs, kind):
    d = LARGE[kind](designs)
    sim = ss.simulate(
        d,
        ss.networks.paper_network(1),
        t_final=5e4,
        until=1e-3,
        seed=11,
        ic_size=(100.0, 100.0),
        progress=False,
    )
    assert sim.status == "synchronized", sim.message
    assert np.abs(sim.x[0]).min() == pytest.approx(100.0)
    rel = sim.sync_error(relative=True)
    assert rel[-1] == pytest.approx(1e-3, rel=1e-4)
    assert sim.settling_time(1e-3) == pytest.approx(sim.t[-1])
    assert sim.saturated_fraction() > 0.01


SCALE_FREE_NETWORKS = {
    3: [lambda: ss.networks.paper_network(1)],
    10: [lambda: ss.networks.paper_network(2), lambda: ss.networks.star(10, direction="both")],
    100: [
        lambda: ss.networks.random_tree(100, extra_edges=100, seed=4),
        lambda: ss.networks.scale_free(100, m=2, seed=4),
        lambda: ss.networks.erdos_renyi(100, 0.05, seed=4),
    ],
    1000: [
        lambda: ss.networks.random_tree(1000, extra_edges=1000, seed=5),
        lambda: ss.networks.scale_free(1000, m=3, seed=5),
        lambda: ss.networks.forest(1000, n_roots=5, extra_edges=500, seed=5),
    ],
}


@pytest.mark.parametrize("N", sorted(SCALE_FREE_NETWORKS))
def test_one_design_synchronizes_every_network(designs, N):
    """The scale-free property: Protocol 4, designed once, on many graphs and sizes."""
    d = designs[4]
    size = (10.0, 100.0) if N <= 10 else (1.0, 10.0)
    for k, make in enumerate(SCALE_FREE_NETWORKS[N]):
        net = make()
        sim = ss.simulate(
            d, net, t_final=2e4, until=1e-3, seed=k, ic_size=size, max_points=400, progress=False
        )
        assert sim.status == "synchronized", f"{net}: {sim.message}"
        assert sim.sync_error(relative=True).max() > 1.0  # a real transient, not a trivial run


def test_until_stops_at_the_tolerance_and_t_final_caps():
    d = ss.example(1).design()
    sim = ss.simulate(
        d, ss.networks.paper_network(1), t_final=20.0, until=1e-3, seed=0, progress=False
    )
    assert sim.status == "finished" and sim.t[-1] == pytest.approx(20.0)
    assert sim.settling_time(1e-3) == float("inf")


def test_budgets_and_divergence_are_reported_not_returned_as_data():
    d = ss.example(1).design()
    net = ss.networks.paper_network(1)
    sim = ss.simulate(d, net, t_final=100.0, seed=0, max_steps=5, progress=False)
    assert sim.status == "budget" and not sim.success and "step budget of 5" in sim.message
    sim = ss.simulate(d, net, t_final=1e4, seed=0, max_wall_time=1e-9, progress=False)
    assert sim.status == "budget" and "wall-time budget" in sim.message
    # An observer gain of the wrong sign makes A - FC unstable: x̂ grows exponentially.
    bad_gains = dataclasses.replace(d.gains, F=-d.gains.F)
    unstable = dataclasses.replace(d, gains=bad_gains)
    sim = ss.simulate(unstable, net, t_final=1e4, seed=0, progress=False)
    assert sim.status == "diverged" and not sim.success
    assert "exceeded" in sim.message or "NaN" in sim.message


def test_per_input_saturation_level():
    d = ss.design(ss.example(2).agent)
    level = np.array([0.5, 1.0, 2.0])
    sim = ss.simulate(
        d,
        ss.networks.paper_network(1),
        t_final=5.0,
        seed=0,
        ic_size=(5, 10),
        saturation=level,
        progress=False,
    )
    np.testing.assert_allclose(np.abs(sim.sat_u).max(axis=(0, 1)), level)
    with pytest.raises(ValueError, match=r"`saturation` levels must be finite and > 0"):
        ss.simulate(d, ss.networks.paper_network(1), seed=0, saturation=[1.0, 0.0, 1.0])


def test_default_initial_conditions_follow_the_stated_distribution():
    d = ss.example(2).design()
    sim = ss.simulate(
        d, ss.networks.paper_network(2), t_final=1.0, seed=5, ic_size=(2.0, 3.0), progress=False
    )
    for block in (sim.x[0], sim.xr[0], sim.controller[0]):
        assert np.all((np.abs(block) >= 2.0) & (np.abs(block) <= 3.0))
    again = ss.simulate(
        d, ss.networks.paper_network(2), t_final=1.0, seed=5, ic_size=(2.0, 3.0), progress=False
    )
    np.testing.assert_array_equal(sim.x, again.x)


def test_stiff_network_runs_the_exponential_method_and_agrees():
    """A hub that listens to 59 agents makes the network part stiff (rate 119): ``auto``
    picks the exponential multirate method, whose network steps follow the accuracy, not
    the stiffness (fewer than a third of MR's, held to about 3 / rate by stability).
    Against DOP853 at rtol 1e-10 with the switches located: within the stated default
    accuracy, 1e-6 of the initial error, locating the same switches. SciPy's BDF at its
    default rtol 1e-6: within 1e-4 (measured 1.9e-5)."""
    d = ss.design(ss.example(1).agent)
    hub = ss.networks.star(60, direction="both")
    kw = dict(t_final=5.0, seed=1, t_eval=[0.0, 2.5, 5.0], progress=False)
    auto = ss.simulate(d, hub, **kw)
    assert (auto.settings["engine"], auto.settings["method"]) == ("numba", "EMR")
    assert "stiff (rate 119)" in auto.settings["choice"]
    ref = ss.simulate(d, hub, engine=ScipyEngine(kinks=True), method="DOP853", rtol=1e-10,
                      error_estimate=False, **kw)  # fmt: skip
    scale = np.linalg.norm(ref.x[0] - ref.xr[0], axis=1).max()
    np.testing.assert_allclose(auto.x, ref.x, atol=1e-6 * scale)
    assert auto.stats["n_kinks"] == ref.stats["n_kinks"]
    mr = ss.simulate(d, hub, method="MR", error_estimate=False, **kw)
    assert 3 * auto.stats["n_steps"] < mr.stats["n_steps"]
    # SciPy's engine on its own picks its implicit solver
    bdf = ss.simulate(d, hub, engine="scipy", **kw)
    assert bdf.settings["method"] == "BDF"
    np.testing.assert_allclose(bdf.x, ref.x, atol=1e-4 * scale)


def test_stiff_and_large_warns():
    d = ss.design(ss.example(1).agent)
    net = ss.networks.star(4001, direction="both")
    with pytest.warns(ss.StiffnessWarning, match=r"in-degree of 4e\+03.*Runge-Kutta-Chebyshev"):
        sim = ss.simulate(d, net, t_final=1e-3, seed=0, progress=False)
    assert sim.settings["method"] == "RKC"
    # the reference engine says what it does and how to force its implicit solver
    with pytest.warns(ss.StiffnessWarning, match=r"in-degree of 4e\+03.*method='BDF'"):
        ss.simulate(d, net, t_final=1e-3, seed=0, engine="scipy", progress=False)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"x0": np.zeros((2, 2))}, ss.DimensionError, r"`x0` must have shape \(3, 2\)"),
        ({"xr0": [np.nan, 0.0], "seed": 0}, ValueError, r"`xr0` has NaN"),
        ({}, ValueError, r"pass `seed=`"),
        ({"seed": 0, "method": "Euler"}, ValueError, r"unknown method 'Euler'"),
        ({"seed": 0, "engine": "warp"}, ValueError, r"unknown engine 'warp'; choose 'auto' or"),
        ({"seed": 0, "t_final": -1.0}, ValueError, r"`t_final` must be a finite number > 0"),
        ({"seed": 0, "until": 0.0}, ValueError, r"`until` must be"),
        ({"seed": 0, "ic_size": (3.0, 1.0)}, ValueError, r"`ic_size` must be"),
    ],
)
def test_bad_simulation_input(kwargs, error, match):
    with pytest.raises(error, match=match):
        ss.simulate(ss.example(1).design(), ss.networks.paper_network(1), progress=False, **kwargs)


def test_simulate_type_errors():
    with pytest.raises(TypeError, match=r"`design` must be a scalesync\.Design"):
        ss.simulate("design", ss.networks.paper_network(1), seed=0)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"`network` must be a scalesync\.Network"):
        ss.simulate(ss.example(1).design(), None, seed=0)  # type: ignore[arg-type]


def test_recording_is_thinned_but_keeps_the_ends():
    d = ss.example(1).design()
    sim = ss.simulate(
        d, ss.networks.paper_network(1), t_final=300.0, seed=0, max_points=50, progress=False
    )
    assert sim.t.size <= 51 and sim.t[0] == 0.0 and sim.t[-1] == pytest.approx(300.0)
    assert sim.stats["n_steps"] > 100


def test_settling_time_of_a_synchronized_run_is_its_event_time():
    # a long saturated run: the located event may sit a hair above the tolerance
    d = ss.example(1).design()
    sim = ss.simulate(
        d,
        ss.networks.paper_network(1),
        t_final=5e4,
        until=1e-3,
        seed=3,
        ic_size=(10.0, 100.0),
        rtol=1e-4,
        progress=False,
    )
    assert sim.status == "synchronized"
    assert sim.settling_time(1e-3) == pytest.approx(sim.t[-1], rel=1e-6)
    assert sim.settling_time(1e-2) < sim.t[-1]
