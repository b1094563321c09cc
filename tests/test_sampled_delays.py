"""Sampled-data controllers with delays (``simulate(sampling=..., delay=...)``, ``"ZOHD"``).

Each input reaches its plant ``τ_i`` after its sample; each sample reads its links as
they were ``τ_ij`` before it. The tests check the simulator against an independent event
by event reference wired from the exported discrete controllers (random models of every
class and the paper's examples, per-agent and per-edge delays longer than a period,
both histories), the zero-delay loop against the undelayed sampled loop (noise, jitter
and link failures included), first-order convergence to the continuous delayed loop as
the period shrinks, and the bad input.

The kernel code runs as Python (``NumbaEngine(jit=False)``, the same code).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import sparse

import scalesync as ss
from conftest import hold_maps, random_design
from scalesync.engines import NumbaEngine

PYTHON = NumbaEngine(jit=False)
TIE = 1e-12


def _samples(clocks, h, t_final):
    """Each agent's sample times: its offset plus k periods, plus its jitter drawn from
    its own Park-Miller stream (seeded as the run resolves it)."""
    out = []
    for i, o in enumerate(clocks.offsets):
        state, times = float(clocks.seeds[i, 0]), []
        for k in range(int(t_final / (h - clocks.jitter)) + 2):
            jitter = 0.0
            if clocks.jitter > 0:
                state = (state * 48271.0) % 2147483647.0
                jitter = clocks.jitter * state / 2147483647.0
            times.append(o + k * h + jitter)
        out.append([te for te in times if te <= t_final])
    return out


def _wired(design, net, h, t_final, start, samples, tau_in, tau, history):
    """The sampled loop with delays event by event, from the exported discrete
    controllers alone: each agent keeps the states where its held input switched and
    the messages it published, and reads its links from them. ``tau``: dense (N, N)
    link delays. Returns x - x_r and the controller states at t_final."""
    A, B, C = design.agent.A, design.agent.B, design.agent.C
    x0, xr0, xc0 = start
    N, p = net.n_agents, C.shape[0]
    adj = net.adjacency.toarray()
    ctrl = [design.controller(root=bool(net.iota[i])).discretize(h) for i in range(N)]
    zero = history == "zero"
    xt = x0 - xr0
    xt0 = xt.copy()
    cur, nxt = xc0.copy(), xc0.copy()
    first_msg = [np.zeros(c.message(v).size) if zero else c.message(v)
                 for c, v in zip(ctrl, cur, strict=True)]  # fmt: skip
    held = np.array([ss.saturate(c.input(v)) * (0.0 if zero else 1.0)
                     for c, v in zip(ctrl, cur, strict=True)])  # fmt: skip
    bases = [[(0.0, xt[i].copy(), held[i].copy())] for i in range(N)]
    msgs, pending = [[] for _ in range(N)], [[] for _ in range(N)]

    def output(i, r):
        if r < -TIE:
            return np.zeros(p) if zero else C @ xt0[i]
        tb, xb, ub = [b for b in bases[i] if b[0] <= max(r, 0.0)][-1]
        P, G = hold_maps(A, B, max(r, 0.0) - tb)
        return C @ (P @ xb + G @ ub)

    def message(i, r):
        sent = [g for (ts, g) in msgs[i] if ts <= r + TIE * max(1.0, abs(r))]
        return sent[-1] if sent else first_msg[i]

    arrivals = [[te + tau_in[i] for te in samples[i]] for i in range(N)]
    events = sorted({te for s in samples + arrivals for te in s if te <= t_final})
    merged = []
    for te in events:  # one event per instant (rounding apart)
        if not merged or te - merged[-1] > TIE:
            merged.append(te)
    t = 0.0
    for te in merged:
        P, G = hold_maps(A, B, te - t)
        xt, t = xt @ P.T + held @ G.T, te
        due = [i for i in range(N) if any(abs(te - s) <= TIE for s in samples[i])]
        for i in due:  # every agent due publishes; its input leaves
            cur[i] = nxt[i]
            msgs[i].append((te, ctrl[i].message(cur[i])))
            pending[i].append((te + tau_in[i], ss.saturate(ctrl[i].input(cur[i]))))
        for i in range(N):  # inputs that arrive now
            while pending[i] and pending[i][0][0] <= te + TIE:
                held[i] = pending[i].pop(0)[1]
                bases[i].append((te, xt[i].copy(), held[i].copy()))
        for i in due:  # each reads its links as they were, and steps
            zeta_bar = net.iota[i] * (C @ xt[i])
            zeta_hat = 0.0
            for j in np.flatnonzero(adj[i]):
                r = te - tau[i, j]
                zeta_bar = zeta_bar + adj[i, j] * (output(i, r) - output(j, r))
                zeta_hat = zeta_hat + adj[i, j] * (message(i, r) - message(j, r))
            nxt[i] = ctrl[i].step(cur[i], zeta_bar, zeta_hat)
    P, G = hold_maps(A, B, t_final - t)
    return xt @ P.T + held @ G.T, cur


def _case(name):
    """A design, network, clocks, delays (input per agent; links as a sparse matrix or
    per receiving agent), history and horizon."""
    net = ss.networks.paper_network(1)
    N = net.n_agents
    rng = np.random.default_rng(len(name))
    adj = net.adjacency.toarray()
    per_edge = sparse.csr_array(np.where(adj != 0, rng.uniform(0.02, 0.27, (N, N)), 0.0))
    if name == "example1":
        d = ss.design(ss.example(1).agent)
        clocks = ss.Sampling(period=0.1, offsets=np.array([0.07, 0.0, 0.03]))  # kept by offset
        return d, net, clocks, ss.Delay(input=[0.05, 0.13, 0.0], communication=per_edge), 3.05
    if name == "example2":
        ex = ss.example(2)
        d = ss.design(ss.Agent(ex.agent.A, ex.agent.B), coupling="full")
        clocks = ss.Sampling(period=0.1, offsets="random", jitter=0.04)
        return d, net, clocks, ss.Delay(input=0.21, communication=0.1, history="zero"), 1.05
    seed = {"neutrally_stable": 3, "double_integrator": 5, "mixed": 17}[name]
    d = random_design(name, "partial", seed)
    clocks = ss.Sampling(period=0.1)  # inputs arrive at the next sample
    return d, net, clocks, ss.Delay(input=0.1, communication=[0.15, 0.0, 0.32]), 2.05


@pytest.mark.parametrize(
    "name", ["example1", "example2", "neutrally_stable", "double_integrator", "mixed"]
)
def test_simulator_is_the_exported_discrete_controllers_wired_with_delays(name):
    """The simulator equals the reference wired from the exported discrete controllers,
    event by event, under saturation, to 1e-10 of the states (both exact; the reference
    merges instants within 1e-12). Delays up to three periods, per agent and per edge, a
    common clock, staggered offsets and jitter, and both histories."""
    d, net, clocks, delay, T = _case(name)
    N, n, nc = net.n_agents, d.agent.n, d.controller().n_c
    rng = np.random.default_rng(11)
    start = (rng.uniform(-3, 3, (N, n)), rng.uniform(-1, 1, n), rng.uniform(-3, 3, (N, nc)))
    sim = ss.simulate(d, net, t_final=T, x0=start[0], xr0=start[1], controller0=start[2],
                      t_eval=[T], sampling=clocks, delay=delay, engine=PYTHON, seed=7,
                      progress=False)  # fmt: skip
    assert sim.success and sim.settings["method"] == "ZOHD"
    assert sim.settings["choice"].startswith("a sampled-data loop with delays")
    resolved, delays = clocks.resolve(net, 7), delay.resolve(net)
    tau = sparse.csr_array((delays.communication, delays.adjacency.indices,
                            delays.adjacency.indptr), shape=(N, N)).toarray()  # fmt: skip
    history = "zero" if "history='zero'" in repr(delay) else "constant"
    xt, xc = _wired(d, net, clocks.period, T, start, _samples(resolved, clocks.period, T),
                    delays.input, tau, history)  # fmt: skip
    assert np.abs(start[2] @ d.controller().F_c.T).max() > 1.0  # saturated
    scale = np.abs(xt).max()
    np.testing.assert_allclose(sim.x[-1] - sim.xr[-1], xt, atol=1e-10 * scale)
    np.testing.assert_allclose(sim.controller[-1], xc, atol=1e-10 * max(scale, 1.0))
    # the delays matter: the undelayed loop ends elsewhere
    plain = ss.simulate(d, net, t_final=T, x0=start[0], xr0=start[1], controller0=start[2],
                        t_eval=[T], sampling=clocks, engine=PYTHON, seed=7,
                        progress=False)  # fmt: skip
    assert np.abs(plain.x[-1] - sim.x[-1]).max() > 1e-3 * scale


def test_zero_delays_are_the_undelayed_sampled_loop():
    """With zero delays the loop is the sampled loop without them, to rounding, with
    jittered random clocks, measurement and process noise and link failures (each agent
    draws the same numbers in the same order)."""
    d = ss.design(ss.example(1).agent)
    net = ss.networks.random_tree(6, extra_edges=3, seed=2)
    kw = dict(t_final=3.0, t_eval=np.linspace(0, 3, 7), seed=4, engine=PYTHON, progress=False,
              sampling=ss.Sampling(period=0.1, offsets="random", jitter=0.03),
              noise=ss.Noise(measurement=0.05, process=0.05),
              switching=ss.Switching(link_failure=0.3))  # fmt: skip
    a = ss.simulate(d, net, **kw)
    b = ss.simulate(d, net, **kw, delay=ss.Delay())
    assert (a.settings["method"], b.settings["method"]) == ("ZOH", "ZOHD")
    scale = np.abs(a.x).max()
    np.testing.assert_allclose(b.x, a.x, atol=1e-12 * scale)
    np.testing.assert_allclose(b.controller, a.controller, atol=1e-11 * scale)


def test_period_to_zero_converges_to_the_continuous_delayed_loop_at_first_order():
    """Halving the period halves the deviation from the continuous loop with the same
    delays (method ``"DDE"`` at rtol 1e-10), under saturation on [0, 4]: orders between
    0.8 and 1.2, as for the undelayed hold, and a deviation below 3 % of the initial
    error at h = 0.005."""
    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(1)
    T = 4.0
    t_eval = np.linspace(0, T, 9)
    delay = ss.Delay(input=0.05, communication=0.1)
    ref = ss.simulate(d, net, t_final=T, seed=3, t_eval=t_eval, delay=delay, rtol=1e-10,
                      progress=False, error_estimate=False)  # fmt: skip
    scale = np.abs(ref.x[0] - ref.xr[0]).max()
    errors = []
    for h in (0.02, 0.01, 0.005):
        sim = ss.simulate(d, net, t_final=T, seed=3, t_eval=t_eval, progress=False,
                          sampling=ss.Sampling(period=h), delay=delay, engine=PYTHON)  # fmt: skip
        errors.append(np.abs(sim.x - ref.x).max() / scale)
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 0.8) & (orders < 1.2)), orders
    assert errors[-1] < 0.03


def test_bad_sampled_delayed_runs_are_refused_before_any_work():
    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(1)
    clocks = ss.Sampling(period=0.1)
    with pytest.raises(ValueError, match="starts from history='constant' or 'zero'"):
        ss.simulate(d, net, seed=0, sampling=clocks,
                    delay=ss.Delay(input=0.1, history=lambda t: np.zeros((3, 2))))  # fmt: skip
    with pytest.raises(ValueError, match="method 'ZOH' runs sampled-data loops: drop `delay`"):
        ss.simulate(d, net, seed=0, sampling=clocks, delay=ss.Delay(input=0.1), method="ZOH")
    with pytest.raises(
        ValueError, match=r"'ZOHD' runs sampled-data loops with delays: pass delay"
    ):
        ss.simulate(d, net, seed=0, sampling=clocks, method="ZOHD")
    with pytest.raises(ValueError, match="method 'DDE' runs loops with delays: drop `sampling`"):
        ss.simulate(d, net, seed=0, sampling=clocks, delay=ss.Delay(input=0.1), method="DDE")
    # a schedule's link that is not the network's, into an agent whose links' delays
    # differ, has no delay
    adj = np.array([[0, 0, 0, 0], [1, 0, 0, 0], [1, 1, 0, 0], [0, 0, 1, 0]], dtype=float)
    net4 = ss.Network.from_adjacency(adj, roots=[0])
    other = adj.copy()
    other[2, 3] = 1.0  # into agent 2, whose two links have different delays
    per_edge = sparse.csr_array(np.where(adj != 0, np.arange(16.0).reshape(4, 4) / 50, 0.0))
    with pytest.raises(ValueError, match="is not one of the network's"):
        ss.simulate(d, net4, seed=0, t_final=1.0, sampling=clocks, engine=PYTHON,
                    switching=ss.Switching([adj, other], dwell=0.5),
                    delay=ss.Delay(communication=per_edge))  # fmt: skip
    with pytest.raises(ValueError, match="parameter 'sampling_period' sets the clocks itself"):
        ss.margin(d, "sampling_period", families=["path"], sizes=[3], sampling=clocks)


def test_simulate_batch_runs_sampled_delayed_networks_as_simulate_does():
    """Each network of a batch with sampling and delays equals its own ``simulate`` run
    with the seed ``simulate_batch`` gives it (compiled: Example 1, as the guide's)."""
    d = ss.design(ss.example(1).agent)
    nets = [ss.networks.random_tree(N, extra_edges=2, seed=N) for N in (4, 7)]
    clocks = ss.Sampling(period=0.2, offsets="random", jitter=0.02)
    delay = ss.Delay(input=0.1, communication=0.3)
    grid = np.linspace(0.0, 60.0, 7)
    batch = ss.simulate_batch(d, nets, t_final=60.0, seed=4, t_eval=grid, until=1e-2,
                              sampling=clocks, delay=delay)  # fmt: skip
    assert batch.settings["method"] == "ZOHD" and batch.settings["delay"]["input"] == 0.1
    children = np.random.SeedSequence(4).spawn(2)
    for b, net in enumerate(nets):
        one = ss.simulate(d, net, t_final=60.0, seed=children[b], t_eval=grid, until=1e-2,
                          sampling=clocks, delay=delay, progress=False)  # fmt: skip
        on_grid = np.isin(one.t, grid)
        np.testing.assert_allclose(batch.sync_error[b, : on_grid.sum()],
                                   one.sync_error(relative=True)[on_grid], rtol=1e-12,
                                   atol=1e-15)  # fmt: skip
        assert batch.statuses[b] == one.status
        np.testing.assert_allclose(batch.x_final[b], one.x[-1], rtol=1e-10, atol=1e-10)
