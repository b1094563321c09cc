"""Input and communication delays (``simulate(delay=...)``, method ``"DDE"``).

The method steps with Dormand-Prince on a history buffer (the method of steps). The tests
check it against an independent method-of-steps reference built from the exported
controllers (SciPy's DOP853 on each interval of the smallest delay, the delayed values
from the previous intervals' dense output), against the continuous loop as the delays
vanish, the margin against a closed-form stability boundary, and every bad input.

The kernel code runs as Python (``NumbaEngine(jit=False)``, the same code) except where a
test says it is compiled.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate

import scalesync as ss
from conftest import random_design
from scalesync.engines import NumbaEngine

PYTHON = NumbaEngine(jit=False)


def _reference(design, net, z0, t_final, tau_in, tau_edge, before=None):
    """Method of steps: DOP853 at 1e-12 on [k δ, (k + 1) δ], δ the smallest delay, every
    delayed value from the dense output of the intervals before (before 0: ``before(s)``,
    by default the initial state). Natural coordinates (x - x_r, x_c) per agent, wired
    from Controller objects: the root agents' and the others' each applied to the columns
    of their agents' states, the links' delayed states read for all links at once."""
    A, B, C = design.agent.A, design.agent.B, design.agent.C
    N, n = net.n_agents, design.agent.n
    adj = net.adjacency.toarray()
    iota = np.asarray(net.iota, dtype=np.float64)
    ctrl = [design.controller(root=r) for r in (False, True)]
    root = iota > 0
    S = z0.shape[1]
    ts, interpolants = [0.0], []  # the dense output of the intervals so far, ...
    dense = None  # ... as one OdeSolution
    dst, src = np.nonzero(adj)  # the link src -> dst, weight adj[dst, src]
    weight, tau_e = adj[dst, src][:, None], tau_edge[dst, src]

    def past(s, who, t, z):
        """The states of agents ``who`` at times ``s`` (``z``, the state at t, for s = t)."""
        out = np.empty((s.size, S))
        now = s >= t
        out[now] = z[who[now]]
        for k in np.flatnonzero(~now & (s <= 0)):
            out[k] = (z0 if before is None else before(s[k]))[who[k]]
        later = np.flatnonzero(~now & (s > 0))
        if dense is None:  # in the first interval, just past 0 by rounding: the start
            out[later] = z0[who[later]]
        elif later.size:
            times, back = np.unique(s[later], return_inverse=True)
            vals = dense(times).reshape(N, S, times.size)
            out[later] = vals[who[later], :, back]
        return out

    def sent(states, who):
        """What agents ``who`` send from ``states``, each with its own controller."""
        out = np.empty((who.size, ctrl[0].H_c.shape[0]))
        for r, c in enumerate(ctrl):
            mask = root[who] == r
            out[mask] = c.message(states[mask, n:].T).T
        return out

    def f(t, flat):
        z = flat.reshape(N, S)
        s_e = np.where(tau_e > 0, t - tau_e, t)
        read = past(np.concatenate([np.where(tau_in > 0, t - tau_in, t), s_e, s_e]),
                    np.concatenate([np.arange(N), dst, src]), t, z)  # fmt: skip
        held, zi, zj = np.split(read, [N, N + dst.size])
        zeta_bar = iota[:, None] * (z[:, :n] @ C.T)
        np.add.at(zeta_bar, dst, weight * ((zi[:, :n] - zj[:, :n]) @ C.T))
        zeta_hat = np.zeros((N, ctrl[0].H_c.shape[0]))
        np.add.at(zeta_hat, dst, weight * (sent(zi, dst) - sent(zj, src)))
        out = np.empty_like(z)
        out[:, :n] = z[:, :n] @ A.T
        for r, c in enumerate(ctrl):
            mask = root == r
            out[mask, :n] += (B @ ss.saturate(c.input(held[mask, n:].T))).T
            out[mask, n:] = c.derivative(z[mask, n:].T, zeta_bar[mask].T, zeta_hat[mask].T).T
        return out.ravel()

    delta = min(v for v in [*tau_in, *tau_edge[adj > 0]] if v > 0)
    t, y = 0.0, z0.ravel()
    while t < t_final - 1e-12:
        end = min(t + delta, t_final)
        sol = integrate.solve_ivp(f, (t, end), y, method="DOP853", rtol=1e-12, atol=1e-12,
                                  dense_output=True)  # fmt: skip
        assert sol.success
        ts.extend(sol.sol.ts[1:])
        interpolants.extend(sol.sol.interpolants)
        dense = integrate.OdeSolution(ts, interpolants)
        t, y = end, sol.y[:, -1]
    return y.reshape(N, S)


def _start(design, net, seed, size=(0.5, 2.0)):
    rng = np.random.default_rng(seed)
    N, n, nc = net.n_agents, design.agent.n, design.controller().n_c
    sign = rng.choice([-1.0, 1.0], size=(N, n + nc))
    z0 = sign * rng.uniform(*size, size=(N, n + nc))
    xr0 = rng.uniform(-1, 1, n)
    return z0, xr0


def _saturated_run(model, coupling, model_seed, delay, tau_in, tau_edge, *, seed, t_eval):
    """Example 1 (``model == "example1"``) or a random model of the class, on the paper's
    3-agent network, run with ``delay`` from :func:`_start`'s states (larger for the mixed
    class, so that it saturates) over ``t_eval``, and the method-of-steps reference with
    the same delays: the run, its final natural states, the reference's and the initial
    error's scale."""
    if model == "example1":
        design = ss.design(ss.example(1).agent)
    else:
        design = random_design(model, coupling, model_seed)
    net = ss.networks.paper_network(1)
    n = design.agent.n
    z0, xr0 = _start(design, net, seed=seed, size=(2.0, 8.0) if model == "mixed" else (0.5, 2.0))
    T = float(t_eval[-1])
    sim = ss.simulate(design, net, t_final=T, x0=z0[:, :n] + xr0, xr0=xr0,
                      controller0=z0[:, n:], t_eval=t_eval, delay=delay, engine=PYTHON,
                      progress=False, error_estimate=False)  # fmt: skip
    ref = _reference(design, net, z0, T, tau_in, tau_edge)
    got = np.hstack([sim.x[-1] - sim.xr[-1], sim.controller[-1]])
    return sim, got, ref, np.abs(z0[:, :n]).max()


CASES = [
    ("example1", "partial", "per edge"),
    ("neutrally_stable", "full", "uniform"),
    ("double_integrator", "partial", "per edge"),
    ("mixed", "full", "shared"),
    ("double_integrator", "full", "input"),
]


@pytest.mark.parametrize(("model", "coupling", "layout"), CASES)
def test_delays_match_an_independent_method_of_steps(model, coupling, layout):
    """Every class (random models, and Example 1), uniform and per-edge delays, the input
    delay the links' or alone, under saturation: the final states equal the
    method-of-steps reference to 1e-6 of the initial error at the default tolerance
    (rtol 1e-10; measured 4.2e-9 to 3.2e-7, the largest with per-edge delays on the
    double integrator, where the steps pass over the saturation's kinks, and only halved
    at rtol 1e-11)."""
    adj = ss.networks.paper_network(1).adjacency.toarray()
    N = adj.shape[0]
    if layout in ("uniform", "shared", "input"):
        link = {"uniform": 0.15, "shared": 0.1, "input": 0.0}[layout]
        tau_in, tau_edge = np.full(N, 0.1), np.where(adj > 0, link, 0.0)
        delay = ss.Delay(input=0.1, communication=link)
    else:
        tau_in = np.array([0.05, 0.1, 0.2])
        tau_edge = np.where(adj > 0, 0.1 + 0.05 * np.arange(N)[:, None], 0.0)
        from scipy import sparse

        delay = ss.Delay(input=tau_in, communication=sparse.csr_array(tau_edge))
    sim, got, ref, scale = _saturated_run(model, coupling, 2, delay, tau_in, tau_edge, seed=1,
                                          t_eval=np.linspace(0.0, 3.0, 41))  # fmt: skip
    assert sim.success and sim.settings["method"] == "DDE"
    assert np.abs(sim.u).max() > 1.0  # saturated
    np.testing.assert_allclose(got, ref, atol=1e-6 * scale, rtol=0)


@pytest.mark.parametrize(
    ("model", "coupling"),
    [("example1", "partial"), ("mixed", "full"), ("double_integrator", "partial")],
)
def test_steps_past_short_delays_match_the_reference(model, coupling):
    """Delays shorter than the steps the accuracy allows (input 0.004, communication
    0.003-0.006 per edge, at the default tolerance): the steps reach past the smallest
    delay, reading their own interpolant, iterated (more than six evaluations a step), in
    under half the steps of the smallest delay (measured 22-27 %); under saturation the
    final states equal the method-of-steps reference to 1e-6 of the initial error
    (measured 2.6e-8 to 9.6e-8, as with steps at most the delay: 6e-9 to 1.3e-7)."""
    from scipy import sparse

    adj = ss.networks.paper_network(1).adjacency.toarray()
    N = adj.shape[0]
    tau_in = np.full(N, 0.004)
    tau_edge = np.where(adj > 0, 0.003 + 0.0015 * np.arange(N)[:, None], 0.0)
    delay = ss.Delay(input=0.004, communication=sparse.csr_array(tau_edge))
    T = 3.0
    sim, got, ref, scale = _saturated_run(model, coupling, 5, delay, tau_in, tau_edge, seed=2,
                                          t_eval=[0.0, T])  # fmt: skip
    assert sim.success and np.abs(sim.u).max() > 1.0
    steps, nfev = sim.stats["n_steps"], sim.stats["nfev"]
    assert steps < 0.5 * T / tau_edge[tau_edge > 0].min()
    assert nfev > 7 * steps
    np.testing.assert_allclose(got, ref, atol=1e-6 * scale, rtol=0)


@pytest.mark.parametrize("scale", [0.001, 0.04])
def test_undelayed_links_and_agents_among_delayed_ones_match_the_reference(scale):
    """One link and one agent's input without delay among delayed ones (delays from 3 to
    6 ``scale``): the undelayed ones read the current state, the others the history,
    whether their delayed times are placed in a table of the history's few pieces they
    lie in (short delays, steps past them) or sought one by one (long delays, many
    steps within them). Example 1 under saturation: the final states equal the
    method-of-steps reference to 1e-6 of the initial error (measured 2.2e-8 and 4.2e-8;
    dropping the undelayed links' pass fails both, the agents' the second)."""
    from scipy import sparse

    adj = ss.networks.paper_network(1).adjacency.toarray()
    tau_in = np.array([3.0, 0.0, 5.0]) * scale
    tau_edge = np.where(adj > 0, (3.0 + np.arange(3)[:, None] + np.arange(3)) * scale, 0.0)
    tau_edge[tuple(np.argwhere(adj > 0)[0])] = 0.0  # a link without delay (absent entry)
    assert np.sum((adj > 0) & (tau_edge > 0)) >= 2  # delayed links beside it
    delay = ss.Delay(input=tau_in, communication=sparse.csr_array(tau_edge))
    sim, got, ref, size = _saturated_run("example1", "partial", 0, delay, tau_in, tau_edge,
                                         seed=4, t_eval=[0.0, 3.0])  # fmt: skip
    assert sim.success and np.abs(sim.u).max() > 1.0
    np.testing.assert_allclose(got, ref, atol=1e-6 * size, rtol=0)


@pytest.mark.parametrize("spread", [2e-5, 2e-3])
def test_delays_that_hardly_differ_are_landed_on_once_and_match_the_reference(spread):
    """A delay per link and per agent on a 10-agent path, all within ``spread`` of 0.1 (as
    when each is measured): the steps land once near each multiple of the delays, not on
    each of the 95 (a cluster of such points, see ``ResolvedDelay.breaks``), so the run
    takes about the steps of one uniform delay (measured 410 and 439 against 404; landing
    on each, 489 and more; clustering by a thousandth of the smallest delay rather than
    by their time, 410 and 496), and under saturation its final states equal the
    method-of-steps reference to 1e-6 of the initial error (measured 4.1e-8 and
    1.1e-7). Compiled."""
    from scipy import sparse

    design = ss.design(ss.example(1).agent)
    net = ss.networks.path(10)
    N, n = net.n_agents, design.agent.n
    adj = net.adjacency.toarray()
    rng = np.random.default_rng(7)
    tau_in = rng.uniform(0.1, 0.1 + spread, N)
    tau_edge = np.where(adj > 0, rng.uniform(0.1, 0.1 + spread, adj.shape), 0.0)
    assert np.unique(np.concatenate([tau_in, tau_edge[adj > 0]])).size == 2 * N - 1
    z0, xr0 = _start(design, net, seed=5)
    T = 3.0
    kw = dict(t_final=T, x0=z0[:, :n] + xr0, xr0=xr0, controller0=z0[:, n:], t_eval=[0.0, T],
              progress=False, error_estimate=False)  # fmt: skip
    sim = ss.simulate(design, net, delay=ss.Delay(input=tau_in,
                      communication=sparse.csr_array(tau_edge)), **kw)  # fmt: skip
    assert sim.success and np.abs(sim.u).max() > 1.0
    ref = _reference(design, net, z0, T, tau_in, tau_edge)
    got = np.hstack([sim.x[-1] - sim.xr[-1], sim.controller[-1]])
    np.testing.assert_allclose(got, ref, atol=1e-6 * np.abs(z0[:, :n]).max(), rtol=0)
    uniform = ss.simulate(design, net, delay=ss.Delay(input=0.1, communication=0.1), **kw)
    assert sim.stats["n_steps"] <= 1.15 * uniform.stats["n_steps"]


def test_a_crowd_of_delays_on_a_hundred_agents_takes_the_steps_of_one_delay():
    """A delay per link and per agent drawn from [0.004, 0.006] on a 100-agent scale-free
    network (291 distinct delays, their multiples 7e-6 to 4e-5 apart): clustered by
    their time, the break points are a few, and the run at rtol 1e-6 takes at most 1.5
    times the steps of the uniform delay 0.005 (measured 153 against 168; clustered by a
    thousandth of the smallest delay, 1115 points stay and the run takes 1251)."""
    from scipy import sparse

    design = ss.design(ss.example(1).agent)
    net = ss.networks.scale_free(100, seed=0)
    rng = np.random.default_rng(0)
    links = sparse.csr_array(net.adjacency, copy=True)
    links.data = rng.uniform(0.004, 0.006, links.nnz)
    crowd = ss.Delay(input=rng.uniform(0.004, 0.006, 100), communication=links)
    kw = dict(t_final=3.0, seed=0, rtol=1e-6, t_eval=[0.0, 3.0], progress=False,
              error_estimate=False)  # fmt: skip
    sim = ss.simulate(design, net, delay=crowd, **kw)
    uniform = ss.simulate(design, net, delay=ss.Delay(input=0.005, communication=0.005), **kw)
    assert sim.success and uniform.success
    assert sim.stats["n_steps"] <= 1.5 * uniform.stats["n_steps"]


@pytest.mark.parametrize("history", ["zero", "given"])
def test_a_given_history_before_the_start_matches_the_reference(history):
    """The past the delayed terms read before 0: zero (nothing applied or sent), or a
    function of time for the agents' and controllers' states (here a drift unlike the
    initial state, the exosystem's own past beside it), on a random partial-state double-
    integrator model under saturation: the final states equal the method-of-steps
    reference to 1e-6 of the initial error at rtol 1e-11 (measured 5.1e-9 for zero, 4.5e-8
    for the function, sampled at 64 points). At the default 1e-10 the error is 2.7e-8 to
    2.0e-7 over eight initial states and reached 1.2e-6 when only the order of the stage
    sums changed (the steps then fall differently on the saturation's kinks), too close to
    the bound. The constant history changes the run by more than 1e-3, so the check fails
    if the history is not read."""
    from scipy.linalg import expm

    design = random_design("double_integrator", "partial", 4)
    net = ss.networks.paper_network(1)
    N, n = net.n_agents, design.agent.n
    A = design.agent.A
    z0, xr0 = _start(design, net, seed=3)
    drift = np.random.default_rng(4).uniform(-1, 1, z0.shape)
    if history == "zero":
        given, before = "zero", lambda s: np.zeros_like(z0)
    else:

        def given(t):  # the agents' and controllers' own coordinates
            z = z0 + t * drift + 0.5 * t**2 * drift**2
            return z[:, :n] + expm(A * t) @ xr0, z[:, n:]

        def before(s):
            return z0 + s * drift + 0.5 * s**2 * drift**2

    tau_in, tau_edge = np.full(N, 0.1), np.where(net.adjacency.toarray() > 0, 0.2, 0.0)
    T = 2.0
    kw = dict(t_final=T, x0=z0[:, :n] + xr0, xr0=xr0, controller0=z0[:, n:], t_eval=[0.0, T],
              engine=PYTHON, rtol=1e-11, progress=False, error_estimate=False)  # fmt: skip
    sim = ss.simulate(design, net, delay=ss.Delay(input=0.1, communication=0.2, history=given),
                      **kw)  # fmt: skip
    assert sim.success and sim.settings["delay"]["history"] == history
    ref = _reference(design, net, z0, T, tau_in, tau_edge, before=before)
    scale = np.abs(z0[:, :n]).max()
    got = np.hstack([sim.x[-1] - sim.xr[-1], sim.controller[-1]])
    np.testing.assert_allclose(got, ref, atol=1e-6 * scale, rtol=0)
    constant = ss.simulate(design, net, delay=ss.Delay(input=0.1, communication=0.2), **kw)
    assert np.abs(constant.x[-1] - sim.x[-1]).max() > 1e-3 * scale


def test_no_delay_is_the_continuous_loop_and_small_delays_converge_to_it():
    """Zero delays give the continuous loop (to 1e-9 of the initial error; measured 8e-14),
    and the deviation from it falls in proportion to the delays (measured ratios 1.94 and
    1.97 per halving; asked: 1.6-2.5)."""
    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(1)
    T = 20.0
    kw = dict(t_final=T, seed=0, t_eval=[0.0, T], progress=False, error_estimate=False,
              ic_size=(0.1, 1.0))  # fmt: skip
    ref = ss.simulate(d, net, engine="scipy", method="DOP853", rtol=1e-12, atol=1e-12, **kw)
    scale = np.abs(ref.x[0] - ref.xr[0]).max()
    none = ss.simulate(d, net, delay=ss.Delay(), engine=PYTHON, **kw)
    assert np.abs(none.x - ref.x).max() < 1e-9 * scale
    dev = []
    for tau in (0.08, 0.04, 0.02):
        sim = ss.simulate(d, net, delay=ss.Delay(input=tau, communication=tau), engine=PYTHON,
                          **kw)  # fmt: skip
        dev.append(np.abs(sim.x[-1] - ref.x[-1]).max() / scale)
    ratios = np.array(dev[:-1]) / np.array(dev[1:])
    assert np.all((ratios > 1.6) & (ratios < 2.5)), ratios


def test_margin_finds_the_closed_form_delay_boundary():
    """A single integrator (x' = σ(u), Protocol 1, ρ = c = 1) on a 2-agent path, whose
    Laplacian has the eigenvalue 1 only: in the linear regime each mode obeys
    s² + 2s + e^{-sτ} = 0, which is stable exactly for τ < τ* = atan2(2ω, ω²)/ω with
    ω² = √5 - 2, τ* = 2.7425. ``margin`` (compiled; horizons of 1000 times the continuous
    loop's settling, since convergence slows to nothing at τ*) brackets the input delay
    within 1 % of it (measured [2.7306, 2.7380))."""
    w = np.sqrt(np.sqrt(5.0) - 2.0)
    boundary = np.arctan2(2 * w, w * w) / w
    d = ss.design(ss.Agent([[0.0]], [[1.0]]))
    m = ss.margin(d, "input_delay", families=["path"], sizes=[2], seeds=1,
                  ic_size=(1e-6, 1e-5), rtol=0.005, horizon=1000, progress=False)  # fmt: skip
    (row,) = m.rows
    assert row.value < boundary * 1.01 and row.failing > boundary * 0.99
    assert abs(row.value - boundary) <= 0.01 * boundary


def test_a_history_too_short_for_the_delay_fails_clearly():
    """Steps far below the delay would need more history than the buffer holds: the run
    stops as failed and says what to do, rather than reading a lost past."""
    from scalesync._simulate._engines._numba import _delayed

    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(1)
    old = _delayed.HISTORY_BYTES
    try:
        _delayed.HISTORY_BYTES = 16 * 3 * 6 * 16  # 16 entries
        sim = ss.simulate(d, net, t_final=20.0, seed=0, delay=ss.Delay(input=5.0),
                          engine=PYTHON, progress=False, error_estimate=False)  # fmt: skip
    finally:
        _delayed.HISTORY_BYTES = old
    assert sim.status == "failed"
    assert "delay history needs more than its 16 entries" in sim.message


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"input": -0.1}, "must be finite and >= 0"),
        ({"communication": float("nan")}, "must be finite and >= 0"),
        ({"input": "0.1"}, "must be a delay >= 0"),
        ({"input": [[0.1]]}, "one delay or one per agent"),
        ({"history": "linear"}, "`history` must be one of"),
        ({"history": 0.0}, "`history` must be one of"),
    ],
)
def test_bad_delays_are_refused_when_made(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ss.Delay(**kwargs)


def test_bad_delayed_runs_are_refused_before_any_work():
    from scipy import sparse

    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(1)
    with pytest.raises(ValueError, match=r"`delay\.input` has 2 entries for 3 agents"):
        ss.simulate(d, net, seed=0, delay=ss.Delay(input=[0.1, 0.2]))
    with pytest.raises(ValueError, match="one number, one per receiving agent"):
        ss.simulate(d, net, seed=0, delay=ss.Delay(communication=[0.1, 0.2]))
    off = sparse.csr_array(np.array([[0, 0.1, 0], [0, 0, 0], [0, 0, 0]]))  # no link 1 -> 0
    with pytest.raises(ValueError, match="an entry where the network has no link"):
        ss.simulate(d, net, seed=0, delay=ss.Delay(communication=off))
    with pytest.raises(ValueError, match="method 'DDE' runs loops with delays"):
        ss.simulate(d, net, seed=0, method="DDE")
    with pytest.raises(ValueError, match="'MR' runs loops without sampling or delays: drop"):
        ss.simulate(d, net, seed=0, delay=ss.Delay(input=0.1), method="MR")
    with pytest.raises(TypeError, match=r"`delay` must be a scalesync\.Delay"):
        ss.simulate(d, net, seed=0, delay=0.1)
    x = np.zeros((3, 2))
    for history, match in [
        (lambda t: np.zeros((2, 2)), r"gave x of shape \(2, 2\); it must be \(3, 2\)"),
        (lambda t: (x, np.zeros((3, 1))), r"gave controller of shape \(3, 1\)"),
        (lambda t: (x, x, x), "a tuple of 3"),
        (lambda t: x + np.nan, "gave a non-finite x"),
        (lambda t: 1 / 0, r"raised ZeroDivisionError"),
    ]:
        with pytest.raises(ValueError, match=match):
            ss.simulate(d, net, seed=0, delay=ss.Delay(input=0.1, history=history))
    with pytest.raises(ValueError, match="one run's past: give it to `simulate`"):
        ss.simulate_batch(d, [net], seed=0, delay=ss.Delay(input=0.1, history=lambda t: x))


def test_simulate_batch_runs_delayed_networks_as_simulate_does():
    """Each network of a delayed batch equals its own ``simulate(delay=...)`` run with the
    seed ``simulate_batch`` gives it, at the same tolerances (compiled; the single
    integrator of the margin test, so the kernel is shared)."""
    d = ss.design(ss.Agent([[0.0]], [[1.0]]))
    nets = [ss.networks.random_tree(N, extra_edges=2, seed=N) for N in (4, 7)]
    delay = ss.Delay(input=0.3, communication=0.2)
    grid = np.linspace(0.0, 30.0, 7)
    batch = ss.simulate_batch(d, nets, t_final=30.0, seed=2, t_eval=grid, until=1e-3,
                              delay=delay, atol=1e-12)  # fmt: skip
    assert batch.settings["method"] == "DDE" and batch.settings["rtol"] == 1e-10
    children = np.random.SeedSequence(2).spawn(2)
    for b, net in enumerate(nets):
        one = ss.simulate(d, net, t_final=30.0, seed=children[b], t_eval=grid, until=1e-3,
                          delay=delay, atol=1e-12, progress=False,
                          error_estimate=False)  # fmt: skip
        on_grid = np.isin(one.t, grid)
        np.testing.assert_allclose(batch.sync_error[b, : on_grid.sum()],
                                   one.sync_error(relative=True)[on_grid], rtol=1e-12,
                                   atol=1e-15)  # fmt: skip
        assert batch.statuses[b] == one.status
        np.testing.assert_allclose(batch.x_final[b], one.x[-1], rtol=1e-10, atol=1e-12)


def test_steps_held_short_by_their_errors_are_probed_at_the_shortest_long_one(monkeypatch):
    """Example 1 on 1000 agents, a delay of 0.005 on every input and link, rtol 1e-6: the
    short steps' errors keep the step-size control's proposal between the delay and three
    times it, where each step is cut to the delay, while the accuracy allows far longer
    steps; the probes (every 8 such steps, a step of three delays) get them past it:
    at most 0.9 times the steps of the same run without probes (measured 396 against
    493), the final states the same to 1e-3 of the initial error (measured 3.0e-4, as
    two runs at rtol 1e-6 under saturation differ)."""
    from scalesync._simulate._engines._numba import _delayed

    design = ss.design(ss.example(1).agent)
    net = ss.networks.scale_free(1000, seed=0)
    kw = dict(t_final=10.0, seed=0, rtol=1e-6, t_eval=[0.0, 10.0], progress=False,
              error_estimate=False, delay=ss.Delay(input=0.005, communication=0.005))  # fmt: skip
    probed = ss.simulate(design, net, **kw)
    monkeypatch.setattr(_delayed, "PROBE", np.inf)  # the first wait: never
    held = ss.simulate(design, net, **kw)
    assert probed.success and held.success
    assert probed.stats["n_steps"] <= 0.9 * held.stats["n_steps"]
    size = np.abs(probed.x[0] - probed.xr[0]).max()
    np.testing.assert_allclose(probed.x[-1], held.x[-1], atol=1e-3 * size, rtol=0)


def test_a_step_its_first_pass_foretells_rejected_is_retried_from_that_pass(monkeypatch):
    """Example 1 on 1000 agents, a delay of 0.005 on every input and link, rtol 1e-6: the
    steps longer than the delay whose first pass's error norm is at least 1 are rejected
    then, and retried from that pass's dense output. That takes at most 0.9 times the
    evaluations of the same run that takes every such step to convergence before
    rejecting it (measured 5263 against 6193) in about the same steps (396 against 398;
    bound 5 %). The final states agree to 2e-3 of the initial error: each run is within
    6e-4 of one at rtol 1e-11 over t = 0, 1, ..., 10 (measured 4.3e-4 and 5.9e-4 of the
    largest initial state), and they differ by 4.2e-4."""
    from scalesync._simulate._engines._numba import _delayed

    design = ss.design(ss.example(1).agent)
    net = ss.networks.scale_free(1000, seed=0)
    kw = dict(t_final=10.0, seed=0, rtol=1e-6, t_eval=[0.0, 10.0], progress=False,
              error_estimate=False, delay=ss.Delay(input=0.005, communication=0.005))  # fmt: skip
    foretold = ss.simulate(design, net, **kw)
    monkeypatch.setattr(_delayed, "FORETOLD", np.inf)  # every step to convergence
    converged = ss.simulate(design, net, **kw)
    assert foretold.success and converged.success
    assert foretold.stats["nfev"] <= 0.9 * converged.stats["nfev"]
    steps = converged.stats["n_steps"]
    assert abs(foretold.stats["n_steps"] - steps) <= 0.05 * steps
    size = np.abs(foretold.x[0] - foretold.xr[0]).max()
    np.testing.assert_allclose(foretold.x[-1], converged.x[-1], atol=2e-3 * size, rtol=0)
