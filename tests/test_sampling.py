"""Sampled-data controllers (``simulate(sampling=...)``, method ``"ZOH"``).

Each agent's controller runs its exact zero-order-hold discretization
(:meth:`Controller.discretize`) at its samples and holds its input between them; the
simulator advances the agents exactly. The tests check the discretization against its
defining identities, the simulator against the exported discrete controllers wired agent
by agent (on a common clock and with offsets), the linear regime against powers of the
lifted closed-loop matrix, the first-order convergence to the continuous loop as the
period shrinks, and every bad input.

The kernel code runs as Python (``NumbaEngine(jit=False)``, the same code) except where a
test says it is compiled.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import linalg

import scalesync as ss
from conftest import hold_maps, lifted_loop, random_design
from scalesync.engines import NumbaEngine

KINDS = ["neutrally_stable", "double_integrator", "mixed"]
PYTHON = NumbaEngine(jit=False)


def _schedule(clocks, h, t_final, seeds=None):
    """Each agent's sample times: its offset plus k periods, plus its jitter drawn from
    its own Park-Miller stream (``seeds``, one per agent, as the run resolves them)."""
    out = []
    for i, o in enumerate(clocks.offsets):
        state, times, k = (None if seeds is None else float(seeds[i])), [], 0
        while True:
            jitter = 0.0
            if seeds is not None and clocks.jitter > 0:
                state = (state * 48271.0) % 2147483647.0
                jitter = clocks.jitter * state / 2147483647.0
            te = o + k * h + jitter
            if te > t_final:
                break
            times.append(round(te, 12))
            k += 1
        out.append(times)
    return out


def _wired(design, net, h, t_final, x0, xr0, xc0, schedule):
    """The sampled loop event by event, agent by agent, from the exported discrete
    controllers alone (``schedule``: each agent's sample times): returns x - x_r and the
    controller states at t_final."""
    A, B, C = design.agent.A, design.agent.B, design.agent.C
    N = net.n_agents
    adj = net.adjacency.toarray()
    Lbar = net.expanded_laplacian().toarray()
    ctrl = [design.controller(root=bool(net.iota[i])).discretize(h) for i in range(N)]
    xt = x0 - xr0
    cur, nxt = xc0.copy(), xc0.copy()
    held = np.array([ss.saturate(c.input(v)) for c, v in zip(ctrl, cur, strict=True)])
    xi = np.array([c.message(v) for c, v in zip(ctrl, cur, strict=True)])
    times = sorted({te for agent in schedule for te in agent})
    t = 0.0
    for te in times:
        P, G = hold_maps(A, B, te - t)
        xt, t = xt @ P.T + held @ G.T, te
        due = [i for i in range(N) if te in schedule[i]]
        for i in due:  # every agent due publishes first
            cur[i] = nxt[i]
            held[i] = ss.saturate(ctrl[i].input(cur[i]))
            xi[i] = ctrl[i].message(cur[i])
        y = xt @ C.T
        for i in due:
            zeta_hat = sum(adj[i, j] * (xi[i] - xi[j]) for j in range(N))
            nxt[i] = ctrl[i].step(cur[i], Lbar[i] @ y, zeta_hat)
    P, G = hold_maps(A, B, t_final - t)
    return xt @ P.T + held @ G.T, cur


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("coupling", ["full", "partial"])
def test_discretization_obeys_its_defining_identities(kind, coupling):
    """``A_d = exp(A_c h)`` and ``Γ = ∫_0^h exp(A_c s) ds`` satisfy ``A_c Γ = A_d - I``
    (exactly, singular ``A_c`` included), the semigroup law at ``2h`` and ``Γ ≈ h`` as
    ``h → 0`` (to its first-order term); root controllers differ."""
    d = random_design(kind, coupling, seed=4)
    for root in (False, True):
        ctrl = d.controller(root=root)
        h = 0.07
        dc = ctrl.discretize(h)
        dc2 = ctrl.discretize(2 * h)
        inputs = np.hstack([ctrl.B_c, ctrl.C_c, ctrl.D_c])
        gamma_in = np.hstack([dc.B_d, dc.C_d, dc.D_d])
        np.testing.assert_allclose(dc.A_d, linalg.expm(ctrl.A_c * h), atol=1e-13)
        np.testing.assert_allclose(ctrl.A_c @ gamma_in, (dc.A_d - np.eye(ctrl.n_c)) @ inputs,
                                   atol=1e-12 * max(1.0, np.abs(inputs).max()))  # fmt: skip
        np.testing.assert_allclose(dc2.A_d, dc.A_d @ dc.A_d, atol=1e-12)
        np.testing.assert_allclose(np.hstack([dc2.B_d, dc2.C_d, dc2.D_d]),
                                   gamma_in + dc.A_d @ gamma_in, atol=1e-12)  # fmt: skip
        tiny = ctrl.discretize(1e-7)  # Γ / h = inputs + (h / 2) A_c inputs + ...
        first = 1e-7 * np.abs(ctrl.A_c).sum(axis=1).max() * np.abs(inputs).max()
        np.testing.assert_allclose(np.hstack([tiny.B_d, tiny.C_d, tiny.D_d]) / 1e-7, inputs,
                                   atol=first)  # fmt: skip
        assert dc.period == h and dc.root == root and dc.state == ctrl.state
    assert not np.allclose(d.controller(root=True).discretize(0.1).A_d,
                           d.controller().discretize(0.1).A_d)  # fmt: skip


def test_discrete_controller_exports(tmp_path):
    """JSON round trip, and python-control's discrete-time system with the paper's names."""
    d = ss.design(ss.example(1).agent)
    dc = d.controller(root=True).discretize(0.05)
    path = dc.save(tmp_path / "ctrl.json")
    data = __import__("json").loads(path.read_text())
    assert data["period"] == 0.05 and data["root"] is True
    np.testing.assert_array_equal(np.array(data["A_d"]), dc.A_d)
    control = pytest.importorskip("control")
    sys = dc.to_control()
    assert sys.dt == 0.05 and isinstance(sys, control.StateSpace)
    assert sys.input_labels[0] == "sat_u[0]" and sys.output_labels[-1].startswith("xi[")
    np.testing.assert_array_equal(sys.A, dc.A_d)
    with pytest.raises(ValueError, match="`period` must be a finite number > 0"):
        d.controller().discretize(0.0)


@pytest.mark.parametrize(
    ("number", "coupling", "offsets"),
    [(1, "full", "common"), (1, "full", "staggered"), (1, "partial", "common"),
     (1, "partial", "staggered"), (2, "full", "common"), (2, "partial", "staggered"),
     (1, "partial", "jittered"), (2, "full", "jittered"), (1, "partial", "slow jittered")],
)  # fmt: skip
def test_simulator_is_the_exported_discrete_controllers_wired(number, coupling, offsets):
    """The simulator equals the exported discrete controllers wired agent by agent, event
    by event (under saturation, |u| up to 40), to 1e-12 of the states: both are exact,
    so only rounding differs. A common clock, fixed staggered offsets, and random offsets
    with jitter (the reference draws each agent's jitter from its own stream): at h = 0.1
    each agent's state is one polynomial from its sample to the next; at h = 1.1 the
    interval is too long for one (``||[A, B]|| (h + jitter) > 1``), and each read is
    summed on its own."""
    ex = ss.example(number)
    agent = ex.agent if coupling == "partial" else ss.Agent(ex.agent.A, ex.agent.B)
    d = ss.design(agent, coupling=coupling)
    net = ss.networks.paper_network(1)
    N, n, nc = net.n_agents, d.agent.n, d.controller().n_c
    rng = np.random.default_rng(number)
    x0, xr0 = rng.uniform(-3, 3, (N, n)), rng.uniform(-1, 1, n)
    xc0 = rng.uniform(-3, 3, (N, nc))
    h, T = 0.1, 3.05 if number == 1 else 1.05  # Example 2's Python run is slower
    if offsets == "jittered":
        clocks = ss.Sampling(period=h, offsets="random", jitter=0.04)
    elif offsets == "slow jittered":
        h = 1.1
        clocks = ss.Sampling(period=h, offsets="random", jitter=0.2)
    else:
        offs = np.zeros(N) if offsets == "common" else np.array([0.0, 0.03, 0.07])
        clocks = ss.Sampling(period=h, offsets=offs)
    sim = ss.simulate(d, net, t_final=T, x0=x0, xr0=xr0, controller0=xc0, t_eval=[T],
                      sampling=clocks, engine=PYTHON, seed=7, progress=False)  # fmt: skip
    resolved = clocks.resolve(net, 7)
    xt, xc = _wired(d, net, h, T, x0, xr0, xc0,
                    _schedule(resolved, h, T, resolved.seeds[:, 0]))  # fmt: skip
    assert sim.success and sim.settings["method"] == "ZOH"
    assert np.abs(sim.u).max() > 1.0 or np.abs(xc0 @ d.controller().F_c.T).max() > 1.0
    scale = np.abs(xt).max()
    np.testing.assert_allclose(sim.x[-1] - sim.xr[-1], xt, atol=1e-12 * scale)
    np.testing.assert_allclose(sim.controller[-1], xc, atol=1e-12 * max(scale, 1.0))
    # one step per period - jitter (each agent samples at most once in one), whatever
    # the offsets
    assert sim.stats["n_steps"] == int(np.ceil(T / (h - clocks.jitter)))


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("coupling", ["full", "partial"])
def test_linear_regime_is_the_lifted_discrete_loop(kind, coupling):
    """Random models of every class, from states too small to saturate: every sample of
    the simulated loop equals the powers of the lifted closed-loop matrix to 1e-10 of the
    initial state (rounding is about 1e-15 per period)."""
    seed = {"neutrally_stable": 3, "double_integrator": 5, "mixed": 17}[kind]
    d = random_design(kind, coupling, seed)
    net = ss.networks.random_tree(4, extra_edges=2, seed=seed)
    h, K = 0.05, 40
    sim = ss.simulate(d, net, t_final=K * h, t_eval=np.arange(K + 1) * h, seed=seed,
                      ic_size=(1e-6, 1e-5), sampling=ss.Sampling(period=h), engine=PYTHON,
                      progress=False)  # fmt: skip
    assert sim.success and np.abs(sim.u).max() < 1.0  # never saturated: linear
    z = np.concatenate([sim.x - sim.xr[:, None, :], sim.controller], axis=2)
    z = z.reshape(K + 1, -1)
    M = lifted_loop(d, net, h)
    scale = np.abs(z[0]).max()
    expected = z[0]
    for k in range(1, K + 1):
        expected = M @ expected
        np.testing.assert_allclose(z[k], expected, atol=1e-10 * scale, err_msg=f"sample {k}")
    assert np.abs(z[-1] - z[0]).max() > 1e-3 * scale  # the loop moved


def test_records_between_samples_are_exact():
    """Between samples each agent is ``exp(A τ)`` from its last sample with its input held,
    and its controller holds its state."""
    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(1)
    h = 0.2
    t_eval = np.array([0.0, 0.07, 0.2, 0.33, 0.4, 0.41])
    sim = ss.simulate(d, net, t_final=0.41, t_eval=t_eval, seed=2, progress=False,
                      sampling=ss.Sampling(period=h), engine=PYTHON)  # fmt: skip
    A, B = d.agent.A, d.agent.B
    xt = sim.x - sim.xr[:, None, :]
    for inside, at_sample in ((1, 0), (3, 2), (5, 4)):
        P, G = hold_maps(A, B, t_eval[inside] - t_eval[at_sample])
        expected = xt[at_sample] @ P.T + sim.sat_u[at_sample] @ G.T
        np.testing.assert_allclose(xt[inside], expected, atol=1e-12 * np.abs(xt).max())
        # held; equal up to the rounding of the records' coordinates (ξ = x̂ - L̄ χ and back)
        np.testing.assert_allclose(sim.controller[inside], sim.controller[at_sample],
                                   rtol=0, atol=1e-13 * np.abs(sim.controller).max())  # fmt: skip
    assert not np.allclose(sim.controller[2], sim.controller[1])  # it jumps at a sample


@pytest.mark.parametrize("number", [1, 2])
def test_period_to_zero_converges_to_the_continuous_loop_at_first_order(number):
    """Halving the period halves the deviation from the continuous loop (a zero-order
    hold is first order): measured orders 0.98-1.04 on [0, 4] under saturation; the test
    asks for 0.8-1.2 and a deviation below 3 % of the initial error at h = 0.005."""
    d = ss.design(ss.example(number).agent)
    net = ss.networks.paper_network(1)
    T = 4.0
    t_eval = np.linspace(0, T, 9)
    ref = ss.simulate(d, net, t_final=T, seed=3, engine="scipy", method="DOP853", rtol=1e-12,
                      atol=1e-12, t_eval=t_eval, progress=False, error_estimate=False)  # fmt: skip
    scale = np.abs(ref.x[0] - ref.xr[0]).max()
    errors = []
    for h in (0.02, 0.01, 0.005):
        sim = ss.simulate(d, net, t_final=T, seed=3, t_eval=t_eval, progress=False,
                          sampling=ss.Sampling(period=h), engine=PYTHON)  # fmt: skip
        errors.append(np.abs(sim.x - ref.x).max() / scale)
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 0.8) & (orders < 1.2)), orders
    assert errors[-1] < 0.03


def test_sampled_loop_synchronizes_and_a_slow_clock_does_not():
    """Example 1 on the paper's 3-agent network (compiled): a period of 0.3 reaches the
    relative error 1e-3; 1.5 diverges (measured: synchronized up to 0.5, bounded without
    converging at 0.7-1.0, diverged from 1.2)."""
    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(1)
    ok = ss.simulate(d, net, t_final=2000, seed=0, sampling=ss.Sampling(period=0.3),
                     until=1e-3, progress=False)  # fmt: skip
    assert ok.status == "synchronized" and ok.settings["choice"].startswith("a sampled-data")
    rel = ok.sync_error()[-1] / ok.sync_error()[0]
    assert rel == pytest.approx(1e-3, rel=1e-6)  # the event, located exactly
    bad = ss.simulate(d, net, t_final=2000, seed=0, sampling=ss.Sampling(period=1.5),
                      until=1e-3, progress=False)  # fmt: skip
    assert bad.status == "diverged"
    assert ok.settings["sampling"] == {"period": 0.3, "offsets": 0.0, "jitter": 0.0}
    assert ok.accuracy == 0.0


def test_random_clocks_come_from_the_seed():
    """Random offsets and jitter are drawn from the run's seed, apart from its initial
    states; the same seed gives the same run, in Python and compiled alike."""
    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(1)
    clocks = ss.Sampling(period=0.1, offsets="random", jitter=0.02)
    kw = dict(t_final=2.0, t_eval=[0.0, 2.0], progress=False, sampling=clocks)
    a = ss.simulate(d, net, seed=5, engine=PYTHON, **kw)
    b = ss.simulate(d, net, seed=5, **kw)
    c = ss.simulate(d, net, seed=6, engine=PYTHON, **kw)
    plain = ss.simulate(
        d, net, seed=5, engine=PYTHON, **(kw | {"sampling": ss.Sampling(period=0.1)})
    )
    np.testing.assert_allclose(a.x, b.x, rtol=1e-12, atol=1e-12)
    assert a.stats["n_steps"] == b.stats["n_steps"] == 25  # steps of period - jitter
    np.testing.assert_array_equal(a.x[0], plain.x[0])  # same initial states
    assert not np.allclose(a.x[-1], c.x[-1])
    assert not np.allclose(a.x[-1], plain.x[-1])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"period": 0.0}, "`period` must be a finite number > 0"),
        ({"period": -0.1}, "`period` must be a finite number > 0"),
        ({"period": float("nan")}, "`period` must be a finite number > 0"),
        ({"period": "0.1"}, "`period` must be a positive number"),
        ({"period": 0.1, "jitter": 0.1}, r"`jitter` must lie in \[0, period\)"),
        ({"period": 0.1, "jitter": -0.01}, r"`jitter` must lie in \[0, period\)"),
        ({"period": 0.1, "jitter": float("nan")}, r"`jitter` must lie in \[0, period\)"),
        ({"period": 0.1, "offsets": 0.1}, r"`offsets` must lie in \[0, period\)"),
        ({"period": 0.1, "offsets": [0.0, -0.01]}, r"`offsets` must lie in \[0, period\)"),
        ({"period": 0.1, "offsets": "late"}, "'random' or an array"),
        ({"period": 0.1, "offsets": [[0.0]]}, "one number or one per agent"),
    ],
)
def test_bad_clocks_are_refused_when_made(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ss.Sampling(**kwargs)


def test_bad_sampled_runs_are_refused_before_any_work():
    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(1)
    clocks = ss.Sampling(period=0.1)
    with pytest.raises(ValueError, match="has 2 entries for a network of 3 agents"):
        ss.simulate(d, net, seed=0, sampling=ss.Sampling(period=0.1, offsets=[0.0, 0.05]))
    with pytest.raises(ValueError, match=r"clocks are random .* pass `seed=`"):
        ss.simulate(d, net, x0=np.ones((3, 2)), xr0=np.zeros(2), controller0=np.zeros((3, 4)),
                    sampling=ss.Sampling(period=0.1, jitter=0.01))  # fmt: skip
    with pytest.raises(
        ValueError, match="method 'MR' runs loops without sampling or delays: drop `sampling`"
    ):
        ss.simulate(d, net, seed=0, sampling=clocks, method="MR")
    with pytest.raises(
        ValueError, match="does not run sampled-data loops; they need a method that does: "
        "engine='numba', method='ZOH'"
    ):  # fmt: skip
        ss.simulate(d, net, seed=0, sampling=clocks, engine="scipy")
    with pytest.raises(ValueError, match="runs sampled-data loops: pass sampling="):
        ss.simulate(d, net, seed=0, method="ZOH")
    with pytest.raises(TypeError, match=r"`sampling` must be a scalesync\.Sampling"):
        ss.simulate(d, net, seed=0, sampling=0.1)


def test_margin_finds_the_lifted_loops_stability_boundary():
    """In the linear regime (initial entries 1e-6-1e-5) the sampled loop synchronizes
    exactly when the lifted matrix's spectral radius is below 1: Example 1 on the paper's
    3-agent network crosses at h* = 0.52663 (root of ρ(M(h)) = 1). ``margin`` brackets
    the period to 0.5 % and must land within 1 % of h* (measured: [0.5250, 0.5264), just
    below h*, where convergence is too slow for the horizon)."""
    from scipy import optimize

    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(1)

    def radius(h):
        return np.abs(np.linalg.eigvals(lifted_loop(d, net, h))).max() - 1.0

    boundary = optimize.brentq(radius, 0.3, 0.7, xtol=1e-10)
    m = ss.margin(d, "sampling_period", families=["paper"], sizes=[3], seeds=2,
                  ic_size=(1e-6, 1e-5), rtol=0.005, progress=False)  # fmt: skip
    (row,) = m.rows
    assert row.value < row.failing <= row.value * 1.005 * (1 + 1e-12)
    assert abs(row.value - boundary) <= 0.01 * boundary
    assert abs(row.failing - boundary) <= 0.01 * boundary
    assert row.beyond in ("oscillates", "stalls", "diverged")
    assert row.linear == pytest.approx(boundary, rel=1e-8)  # the bound it reaches here
    assert m.families == ["paper"] and "| paper | 3 | 2 |" in m.table()


def test_margin_refuses_bad_input_before_any_run():
    d = ss.design(ss.example(1).agent)
    with pytest.raises(ValueError, match="unknown parameter 'delay'"):
        ss.margin(d, "delay")
    with pytest.raises(ValueError, match="unknown family 'grid'"):
        ss.margin(d, "sampling_period", families=["grid"])
    with pytest.raises(ValueError, match="`sizes` must be an integer >= 2"):
        ss.margin(d, "sampling_period", sizes=[1])
    with pytest.raises(ValueError, match="`rtol` must be a finite number > 0"):
        ss.margin(d, "sampling_period", rtol=0.0)
    with pytest.raises(ValueError, match="must be below `ceiling`"):
        ss.margin(d, "sampling_period", floor=1.0, ceiling=0.5)
    with pytest.raises(TypeError, match=r"`design` must be a scalesync\.Design"):
        ss.margin("design", "sampling_period")
    with pytest.raises(ValueError, match="'link_failure' acts at the agents' samples"):
        ss.margin(d, "link_failure")
    with pytest.raises(ValueError, match=r"`options` may not set \['seed'\]"):
        ss.margin(d, "sampling_period", options={"seed": 3})
    with pytest.raises(ValueError, match="a probability for 'link_failure': below 1"):
        ss.margin(d, "link_failure", sampling=ss.Sampling(period=0.3), ceiling=1.5)
    with pytest.raises(ValueError, match=r"`start` = \(0\.5, 0\.3\) is a bracket .* lo < hi"):
        ss.margin(d, "sampling_period", start=(0.5, 0.3))
    with pytest.raises(ValueError, match=r"`start` as a bracket is a pair \(lo, hi\); got 3"):
        ss.margin(d, "sampling_period", start=[0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match=r"`start\[1\]` must be a finite number > 0; got nan"):
        ss.margin(d, "sampling_period", start=(0.1, float("nan")))


def test_link_failure_margin_brackets_the_probability():
    """Example 1 on the paper's 3-agent network, clocks of period 0.3: every run
    synchronizes at the margin's probability and one does not at ``failing`` (measured
    0.64 and 0.67), which lies within 10 % above it."""
    d = ss.design(ss.example(1).agent)
    clocks = ss.Sampling(period=0.3)
    m = ss.margin(d, "link_failure", families=["paper"], sizes=[3], seeds=1, rtol=0.1,
                  sampling=clocks, progress=False)  # fmt: skip
    (row,) = m.rows
    assert 0.0 < row.value < row.failing <= min(0.99, row.value * 1.1 * (1 + 1e-12))
    assert m.parameter == "link_failure"


def _edge(i, j, N=3):
    """The adjacency matrix of the single edge j -> i (agent i receives from j)."""
    A = np.zeros((N, N))
    A[i, j] = 1.0
    return A


def test_switching_graphs_whose_union_is_rooted_synchronize():
    """Two graphs that each leave agents unreached (0 -> 1, then 1 -> 2), switched every
    time unit: their union satisfies Definition 1, and the loop synchronizes (compiled),
    later than on the paper's network; the report says which graph misses which agents."""
    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(1)
    sw = ss.Switching([_edge(1, 0), _edge(2, 1)], dwell=1.0)
    assert sw.report(net) == {"each": [[2], [1, 2]], "union": []}
    kw = dict(t_final=400, seed=0, until=1e-3, progress=False, sampling=ss.Sampling(period=0.1))
    fixed = ss.simulate(d, net, **kw)
    switched = ss.simulate(d, net, switching=sw, **kw)
    assert fixed.status == switched.status == "synchronized"
    assert switched.t[-1] > fixed.t[-1]  # measured 205 against 103
    assert switched.settings["switching"]["each"] == [[2], [1, 2]]
    assert switched.settings["switching"]["dwell"] == 1.0


def test_a_schedule_that_never_reaches_an_agent_does_not_synchronize_and_says_why():
    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(1)
    sw = ss.Switching([_edge(1, 0), _edge(0, 1)], times=[1.0])
    sim = ss.simulate(d, net, t_final=100, seed=0, until=1e-3, progress=False,
                      sampling=ss.Sampling(period=0.1), switching=sw, engine=PYTHON)  # fmt: skip
    assert sim.status == "finished"
    assert "agent(s) 2 are never reached from the root set" in sim.message
    assert sim.sync_error(relative=True)[-1] > 1e-2


def test_link_failures_slow_synchronization_and_come_from_the_seed():
    """Each link is down at a sample with probability p: at p = 0 the run is the plain
    one, bit for bit; at p = 0.3 it still synchronizes, later (measured 125 against 103),
    and the same seed gives the same run."""
    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(1)
    kw = dict(t_final=400, seed=0, until=1e-3, progress=False, sampling=ss.Sampling(period=0.1))
    plain = ss.simulate(d, net, **kw)
    none = ss.simulate(d, net, switching=ss.Switching(link_failure=0.0), **kw)
    lossy = ss.simulate(d, net, switching=ss.Switching(link_failure=0.3), **kw)
    again = ss.simulate(d, net, switching=ss.Switching(link_failure=0.3), **kw)
    np.testing.assert_array_equal(plain.x, none.x)
    assert lossy.status == "synchronized" and lossy.t[-1] > plain.t[-1]
    np.testing.assert_array_equal(lossy.x, again.x)


@pytest.mark.parametrize("kind", ["measurement", "process"])
def test_noise_gives_a_band_proportional_to_its_intensity(kind):
    """Past the transient the loop is linear, so the band the error settles in scales
    with the noise, measurement or process: doubling the standard deviation doubles the
    band's level and mean (the same seed draws the same normal numbers; the transient's
    remainder is far below them by t = 225). The band-based settling time is finite and
    near 120; both noises together give a wider band than one."""
    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(1)
    kw = dict(t_final=300, seed=0, progress=False, sampling=ss.Sampling(period=0.1))
    bands = [ss.simulate(d, net, noise=ss.Noise(**{kind: s}), **kw).noise_band()
             for s in (1e-4, 2e-4)]  # fmt: skip
    assert bands[1].level == pytest.approx(2 * bands[0].level, rel=1e-3)
    assert bands[1].mean == pytest.approx(2 * bands[0].mean, rel=1e-3)
    assert 0 < bands[0].p95 <= bands[0].level and bands[0].std > 0
    assert 50 < bands[0].entered < 200
    both = ss.simulate(d, net, noise=ss.Noise(measurement=1e-4, process=1e-4), **kw)
    assert both.noise_band().level > bands[0].level
    quiet = ss.simulate(d, net, **kw).noise_band()
    assert quiet.level < 1e-3 * bands[0].level  # without noise the error keeps falling


@pytest.mark.parametrize("kind", KINDS)
def test_process_noise_enters_the_plants_through_B_alone(kind):
    """Linear regime, random models of every class (partial-state): each period the
    simulated loop is the lifted matrix plus a disturbance ``Γ w`` on the agents' states
    alone, ``z[k+1] - M z[k] = D w[k]`` (``Γ`` the hold's input map), to 1e-9 of the
    disturbance's size. The ``w`` recovered from it are the drawn disturbances: mean 0 and
    standard deviation σ (N·m·K = 1600 draws: the sample std is within 10 % of σ, over
    5 of its standard errors, and the mean within 5 standard errors of 0)."""
    seed = {"neutrally_stable": 3, "double_integrator": 5, "mixed": 17}[kind]
    d = random_design(kind, "partial", seed)
    net = ss.networks.random_tree(4, extra_edges=2, seed=seed)
    N, n, m = net.n_agents, d.agent.n, d.agent.m
    h, sigma = 0.05, 1e-7
    K = int(np.ceil(1600 / (N * m)))
    sim = ss.simulate(d, net, t_final=K * h, t_eval=np.arange(K + 1) * h, seed=seed,
                      ic_size=(1e-6, 1e-5), sampling=ss.Sampling(period=h), engine=PYTHON,
                      noise=ss.Noise(process=sigma), progress=False)  # fmt: skip
    assert sim.success and np.abs(sim.u).max() < 1.0  # never saturated: linear
    assert sim.settings["noise"] == {"measurement": 0.0, "process": sigma}
    z = np.concatenate([sim.x - sim.xr[:, None, :], sim.controller], axis=2).reshape(K + 1, -1)
    M = lifted_loop(d, net, h)
    _, G = hold_maps(d.agent.A, d.agent.B, h)
    w = z.shape[1] // N
    Dmap = np.zeros((z.shape[1], N * m))
    for i in range(N):
        Dmap[i * w : i * w + n, i * m : (i + 1) * m] = G
    residual = z[1:] - z[:-1] @ M.T  # (K, N w)
    drawn, *_ = np.linalg.lstsq(Dmap, residual.T, rcond=None)
    size = sigma * np.abs(G).max()
    np.testing.assert_allclose(Dmap @ drawn, residual.T, atol=1e-9 * size, rtol=0)
    values = drawn.ravel()
    assert values.std() == pytest.approx(sigma, rel=0.1)
    assert abs(values.mean()) < 5 * sigma / np.sqrt(values.size)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: ss.Noise(measurement=-1e-3), "must be a finite number >= 0"),
        (lambda: ss.Noise(measurement=float("nan")), "must be a finite number >= 0"),
        (lambda: ss.Noise(process=-1.0), r"`process` must be a finite number >= 0"),
        (lambda: ss.Noise(process="big"), r"`process` must be a number >= 0"),
        (lambda: ss.Switching(link_failure=1.0), r"probability in \[0, 1\)"),
        (lambda: ss.Switching(link_failure=-0.1), r"probability in \[0, 1\)"),
        (lambda: ss.Switching([_edge(1, 0), _edge(1, 0, N=4)], dwell=1.0), "differ in size"),
        (lambda: ss.Switching([_edge(1, 0), _edge(2, 1)]), "either `dwell`"),
        (lambda: ss.Switching([_edge(1, 0), _edge(2, 1)], dwell=0.0), "`dwell` must be"),
        (lambda: ss.Switching([_edge(1, 0), _edge(2, 1)], times=[2.0, 3.0]), "len\\(networks\\)"),
        (
            lambda: ss.Switching([_edge(1, 0), _edge(2, 1), _edge(2, 0)], times=[2.0, 1.0]),
            "positive and increasing",
        ),
        (lambda: ss.Switching([-_edge(1, 0)], dwell=1.0), "negative, NaN or infinite"),
        (
            lambda: ss.Switching(
                [
                    ss.networks.paper_network(1),
                    ss.Network.from_edges(3, [(1, 0), (1, 2)], roots=[1]),
                ],
                dwell=1.0,
            ),
            "different root sets",
        ),
    ],
)
def test_bad_noise_and_schedules_are_refused_when_made(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_noise_and_switching_need_sampling_and_the_same_agents():
    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(1)
    with pytest.raises(ValueError, match="`noise` acts at the agents' samples"):
        ss.simulate(d, net, seed=0, noise=ss.Noise(measurement=1e-3))
    with pytest.raises(ValueError, match="`switching` acts at the agents' samples"):
        ss.simulate(d, net, seed=0, switching=ss.Switching(link_failure=0.1))
    with pytest.raises(ValueError, match="must be the same agents"):
        ss.simulate(d, net, seed=0, sampling=ss.Sampling(period=0.1),
                    switching=ss.Switching([_edge(1, 0, N=4)], dwell=1.0))  # fmt: skip
    with pytest.raises(TypeError, match=r"`noise` must be a scalesync\.Noise"):
        ss.simulate(d, net, seed=0, sampling=ss.Sampling(period=0.1), noise=1e-3)


def test_simulate_batch_runs_sampled_networks_as_simulate_does():
    """Each network of a sampled batch equals its own ``simulate(sampling=...)`` run with
    the seed ``simulate_batch`` gives it: errors at the records, events and final states
    (compiled, random clocks included)."""
    d = ss.design(ss.example(1).agent)
    nets = [ss.networks.random_tree(N, extra_edges=2, seed=N) for N in (4, 6, 9)]
    clocks = ss.Sampling(period=0.2, offsets="random", jitter=0.02)
    grid = np.linspace(0.0, 60.0, 7)
    batch = ss.simulate_batch(d, nets, t_final=60.0, seed=4, t_eval=grid, until=1e-2,
                              sampling=clocks)  # fmt: skip
    assert batch.settings["method"] == "ZOH"
    children = np.random.SeedSequence(4).spawn(3)
    for b, net in enumerate(nets):
        one = ss.simulate(d, net, t_final=60.0, seed=children[b], t_eval=grid, until=1e-2,
                          sampling=clocks, progress=False)  # fmt: skip
        rel = one.sync_error(relative=True)
        on_grid = np.isin(one.t, grid)
        np.testing.assert_allclose(batch.sync_error[b, : on_grid.sum()], rel[on_grid],
                                   rtol=1e-12, atol=1e-15)  # fmt: skip
        assert batch.statuses[b] == one.status
        np.testing.assert_allclose(batch.x_final[b], one.x[-1], rtol=1e-10, atol=1e-10)
        if one.status == "synchronized":
            assert batch.t_event[b] == pytest.approx(one.t[-1], rel=1e-12)
