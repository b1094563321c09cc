"""``linear_delay_margin``: the uniform input or communication delay at which the
linear-regime loop first has a characteristic root on the imaginary axis.

Checked against the whole network's delay equation, built agent by agent from the
continuous controllers (``conftest.delayed_loop``) and searched here by an independent
method (a sweep of ``A0 + e^{-jθ} A1`` over the phase), on random models of every class;
against a closed-form boundary; against the simulator, which integrates that equation
while nothing saturates, and whose linear-regime error turns from decay to growth at the
margin; on a heavy hub and a low gain; and for the property it rests on: on a network
without cycles it depends on the in-degrees present, not on ``N``.
"""

from __future__ import annotations

import numpy as np
import pytest

import scalesync as ss
from conftest import delayed_loop, random_design

KINDS = ["neutrally_stable", "double_integrator", "mixed"]
DELAYS = ["input", "communication"]


def _weighted(seed):
    """Four agents, weights drawn apart: a root 0, a cycle 1 <-> 2 fed by 0, and 3
    outside every cycle, fed by 2 and by 0."""
    rng = np.random.default_rng(seed)
    W = np.zeros((4, 4))
    for i, j in ((1, 0), (1, 2), (2, 1), (3, 2), (3, 0)):
        W[i, j] = rng.uniform(0.5, 2.0)
    return ss.Network.from_adjacency(W, roots=[0])


def _rooted(seed):
    """Five agents, weights drawn apart, two roots: root 0 in a cycle 0 <-> 1, root 4
    alone, and 2, 3 outside every cycle (2 fed by 1 and 4, 3 by 2)."""
    rng = np.random.default_rng(seed)
    W = np.zeros((5, 5))
    for i, j in ((0, 1), (1, 0), (2, 1), (2, 4), (3, 2)):
        W[i, j] = rng.uniform(0.5, 2.0)
    return ss.Network.from_adjacency(W, roots=[0, 4])


def _ring_fed(k, seed):
    """A root 0 feeding a directed cycle 1 -> 2 -> ... -> k -> 1 with a chord 1 -> 3, weights
    drawn apart: one component of ``k`` agents without a root, whose Laplacian has complex
    eigenvalues."""
    rng = np.random.default_rng(seed)
    W = np.zeros((k + 1, k + 1))
    for i in range(1, k + 1):
        W[i % k + 1, i] = rng.uniform(0.5, 2.0)
    W[1, 0], W[3, 1] = rng.uniform(0.5, 2.0, size=2)
    return ss.Network.from_adjacency(W, roots=[0])


def _swept(A0, A1, points=500):
    """The smallest delay with an imaginary root of ``z' = A0 z + A1 z(t - τ)``, found
    without the quadratic eigenvalue problem: a root ``jω`` (``ω > 0``) at delay ``τ``
    is an eigenvalue of ``A0 + e^{-jθ} A1`` with ``θ = ωτ mod 2π``, so every crossing is
    a change, over ``θ``, of the number of those eigenvalues right of the axis in the
    upper half-plane (so that no crossing below cancels it); each is
    bisected to 1e-13, and the eigenvalues there within 1e-6 of the axis (relative to
    their size, at least 1) with ``ω > 0`` give ``τ = θ / ω`` (``inf`` when there is
    none)."""

    def right(t):  # those in the upper half-plane only: the lower ones' crossings are
        lam = np.linalg.eigvals(A0 + np.exp(-1j * t) * A1)  # the conjugates' at 2π - θ
        return int(np.sum((lam.real > 0.0) & (lam.imag > 0.0))), lam

    grid = np.linspace(0.0, 2 * np.pi, points)
    counts = [right(t)[0] for t in grid]
    best = np.inf
    for k in np.flatnonzero(np.diff(counts)):
        start, c_start = grid[k], counts[k]
        for _ in range(8):  # each change inside the cell, from the left
            lo, hi = start, grid[k + 1]
            while hi - lo > 1e-13:
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if right(mid)[0] == c_start else (lo, mid)
            count, lam = right(hi)  # those crossing here (several, for a repeated mode)
            near = np.abs(lam.real) < 1e-6 * np.maximum(np.abs(lam), 1.0)
            crossing = lam[near & (lam.imag > 0.0)]
            if crossing.size:  # the fastest; a repeated root, split by the rounding: its mean
                top = crossing.imag.max()
                best = min(best, hi / crossing.imag[crossing.imag > top * (1 - 1e-5)].mean())
            if count == counts[k + 1] or hi >= grid[k + 1]:
                break
            start, c_start = hi, count
    return best


@pytest.mark.parametrize("delay", DELAYS)
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("coupling", ["full", "partial"])
@pytest.mark.parametrize("shape", ["cycle", "rooted", "ring"])
def test_blocks_give_the_whole_loops_first_imaginary_root(shape, kind, coupling, delay):
    """Random models of every class on a weighted network with a cycle of two agents (one
    dense block), with two roots one of which is in a cycle, or with a ring of more than
    30 rows without a root (taken by its Laplacian's modes, complex ones among them):
    the margin is the whole loop's first
    delay with an imaginary root (swept independently, to 1e-6: a repeated mode is
    computed to about sqrt(eps) in the whole matrix), and at it the whole characteristic
    matrix is singular (smallest singular value under 1e-9 of its norm)."""
    seed = {"neutrally_stable": 3, "double_integrator": 5, "mixed": 17}[kind]
    d = random_design(kind, coupling, seed)
    w = d.agent.n + d.controller().n_c
    if shape == "cycle":
        net, blocks, agents = _weighted(seed), 3, 4  # the cycle, and agents 0 and 3
    elif shape == "rooted":
        net, blocks, agents = _rooted(seed), 4, 5  # the rooted cycle, 2, 3 and 4
    else:
        k = max(3, 30 // w + 1)
        assert k * w > 30  # above the largest dense block: the modes are used
        net, blocks, agents = _ring_fed(k, seed), 2, k + 1
    m = ss.linear_delay_margin(d, net, kind=delay)
    assert m.blocks == blocks and m.kind == delay
    A0, A1 = delayed_loop(d, net, delay)
    assert np.linalg.eigvals(A0 + A1).real.max() < 0.0  # the undelayed loop is stable
    swept = _swept(A0, A1)
    if np.isfinite(swept):
        assert m.delay == pytest.approx(swept, rel=1e-6)
        s, tau = 1j * m.frequency, m.delay
        char = s * np.eye(A0.shape[0]) - A0 - A1 * np.exp(-s * tau)
        sv = np.linalg.svd(char, compute_uv=False)
        assert sv[-1] <= 1e-9 * sv[0], sv[-1] / sv[0]
        assert set(m.agents) <= set(range(agents)) and m.agents
        assert m.in_degree == pytest.approx(
            max(net.expanded_laplacian().diagonal()[list(m.agents)]), rel=1e-12
        )
    else:
        assert np.isinf(m.delay) and m.agents == () and np.isnan(m.frequency)


def test_a_closed_form_boundary_to_rounding():
    """A single integrator (Protocol 1, ρ = c = 1) on a 2-agent path: each mode obeys
    s² + 2s + e^{-sτ} = 0, with imaginary roots first at ω² = √5 - 2 and
    τ* = atan2(2ω, ω²)/ω = 2.7425 (the boundary ``margin`` brackets in test_delay)."""
    w = np.sqrt(np.sqrt(5.0) - 2.0)
    d = ss.design(ss.Agent([[0.0]], [[1.0]]))
    m = ss.linear_delay_margin(d, ss.networks.path(2))
    assert m.delay == pytest.approx(np.arctan2(2 * w, w * w) / w, rel=1e-12)
    assert m.frequency == pytest.approx(w, rel=1e-12)
    assert m.agents == (0,) and m.in_degree == 1.0  # the root: ι = 1, no in-links


def _envelope(design, net, kind, tau, periods):
    """The simulated linear-regime loop at ``tau`` (entries of 1e-9-1e-8) for ``periods``
    time units: its largest disagreement over their second and over their last tenth."""
    T = periods
    t = np.linspace(0.0, T, 401)
    sim = ss.simulate(design, net, t_final=T, seed=0, ic_size=(1e-9, 1e-8), t_eval=t,
                      delay=ss.Delay(**{kind: tau}), rtol=1e-6, progress=False,
                      error_estimate=False)  # fmt: skip
    e = np.abs(sim.x - sim.xr[:, None, :]).max(axis=(1, 2))
    return e[(t > 0.1 * T) & (t <= 0.2 * T)].max(), e[t > 0.9 * T].max()


@pytest.mark.parametrize(("number", "kind"), [(1, "input"), (1, "communication"),
                                              (2, "input"), (2, "communication")])  # fmt: skip
def test_the_simulated_loop_turns_at_the_margin(number, kind):
    """The paper's examples on the paper's 3-agent network (Example 1) or a 3-agent path:
    simulated (DDE, rtol 1e-6) from disagreements small enough never to saturate, the
    error dies out at 0.96 τ* and grows at 1.04 τ*, compared over 80 periods of the
    crossing frequency, the second tenth of the run against the last (measured ratios:
    at most 0.31 below, at least 160 above; asked: under 0.6 and over 10). A model that
    delayed the protocol's own input term would move Example 2's input margin by 8 %."""
    d = ss.design(ss.example(number).agent)
    net = ss.networks.paper_network(1) if number == 1 else ss.networks.path(3)
    m = ss.linear_delay_margin(d, net, kind=kind)
    periods = 80 * 2 * np.pi / m.frequency
    early, late = _envelope(d, net, kind, 0.96 * m.delay, periods)
    assert late < 0.6 * early, (early, late)
    early, late = _envelope(d, net, kind, 1.04 * m.delay, periods)
    assert late > 10.0 * early, (early, late)


def _steps(A0, A1, z0, tau, T):
    """``z' = A0 z + A1 z(t - τ)`` with ``z = z0`` before 0, at ``T``: the method of steps,
    DOP853 at rtol 1e-12 on each interval of ``τ``, reading the previous one's dense
    output."""
    from scipy.integrate import solve_ivp

    z, t0, before = z0, 0.0, None
    while t0 < T:
        t1 = min(t0 + tau, T)

        def f(t, y, before=before):
            return A0 @ y + A1 @ (z0 if before is None else before(t - tau))

        sol = solve_ivp(f, (t0, t1), z, method="DOP853", rtol=1e-12,
                        atol=1e-14 * np.abs(z0).max(), dense_output=True)  # fmt: skip
        z, t0, before = sol.y[:, -1], t1, sol.sol
    return z


@pytest.mark.parametrize(("number", "kind"), [(1, "input"), (1, "communication"),
                                              (2, "input"), (2, "communication")])  # fmt: skip
def test_the_delay_equation_is_the_simulated_linear_regime(number, kind):
    """The equation whose roots the margin finds (``conftest.delayed_loop``, the same
    reading of the delays as the blocks) is the loop the simulator integrates while
    nothing saturates: from entries of 1e-3 with a constant past (the exosystem at 0),
    the simulated states at t = 3 equal its method-of-steps solution to 1e-6 of the
    initial size. Example 1 on the paper's network puts the root in a cycle."""
    d = ss.design(ss.example(number).agent)
    net = ss.networks.paper_network(1) if number == 1 else ss.networks.path(3)
    tau = 0.5 * ss.linear_delay_margin(d, net, kind=kind).delay
    n, nc, N = d.agent.n, d.controller().n_c, net.n_agents
    rng = np.random.default_rng(number)
    x0, c0 = rng.uniform(-1e-3, 1e-3, (N, n)), rng.uniform(-1e-3, 1e-3, (N, nc))
    T = 3.0
    sim = ss.simulate(d, net, t_final=T, x0=x0, xr0=np.zeros(n), controller0=c0,
                      delay=ss.Delay(**{kind: tau}), t_eval=[0.0, T], rtol=1e-10,
                      progress=False, error_estimate=False)  # fmt: skip
    assert np.abs(sim.u).max() < 0.5  # below the saturation (at 1)
    A0, A1 = delayed_loop(d, net, kind)
    ref = _steps(A0, A1, np.hstack([x0, c0]).ravel(), tau, T).reshape(N, n + nc)
    got = np.hstack([sim.x[-1] - sim.xr[-1], sim.controller[-1]])
    np.testing.assert_allclose(got, ref, atol=1e-6 * 1e-3, rtol=0)
    assert np.abs(ref - np.hstack([x0, c0])).max() > 1e-2 * 1e-3  # the loop has moved


@pytest.mark.parametrize(("number", "weight", "rho"), [(1, 1e6, 1.0), (2, 1e4, 1.0),
                                                       (1, 1.0, 1e-4)])  # fmt: skip
def test_a_heavy_link_and_a_low_gain_are_found(number, weight, rho):
    """A hub's in-degree of 10⁴-10⁶ (one link that heavy) and a low gain (ρ = 1e-4,
    crossing at ω ≈ 0.01) against the whole loop swept: block entries of 10⁶ next to a
    crossing of frequency 0.7, and a repeated crossing whose refinement must not move
    it off the roots. The sweep agrees to 1e-5 (the whole matrix splits that repeated
    root by about the square root of the rounding, so its count changes over a spread
    of phases); the characteristic matrix, singular to 1e-9 there, shows the margin is
    the root itself."""
    d = ss.design(ss.example(number).agent, rho=rho)
    if rho == 1.0:
        W = np.zeros((2, 2))
        W[1, 0] = weight
        net = ss.Network.from_adjacency(W, roots=[0])
    else:
        net = ss.networks.paper_network(1)
    m = ss.linear_delay_margin(d, net, kind="input")
    A0, A1 = delayed_loop(d, net, "input")
    assert m.delay == pytest.approx(_swept(A0, A1), rel=1e-5)
    s, tau = 1j * m.frequency, m.delay
    sv = np.linalg.svd(s * np.eye(A0.shape[0]) - A0 - A1 * np.exp(-s * tau), compute_uv=False)
    assert sv[-1] <= 1e-9 * sv[0], sv[-1] / sv[0]


def test_scale_free_on_paths_and_what_a_root_hears():
    """On directed paths every non-root agent has in-degree 1: 4 agents and 3000 give the
    same margin from two blocks. A root alone hears only the reference, which is not
    delayed: no communication delay destabilises it."""
    d = ss.design(ss.example(1).agent)
    for kind in DELAYS:
        short, long = (ss.linear_delay_margin(d, ss.networks.path(N), kind=kind)
                       for N in (4, 3000))  # fmt: skip
        assert short.delay == long.delay and short.blocks == long.blocks == 2
        assert long.in_degree == 1.0
    alone = ss.Network.from_adjacency(np.zeros((1, 1)), roots=[0])
    m = ss.linear_delay_margin(d, alone, kind="communication")
    assert np.isinf(m.delay) and m.agents == () and np.isnan(m.in_degree)
    assert 0.0 < ss.linear_delay_margin(d, alone, kind="input").delay < np.inf


def test_bad_inputs_are_refused_by_name():
    d = ss.design(ss.example(1).agent)
    net = ss.networks.path(3)
    with pytest.raises(TypeError, match=r"`design` must be a scalesync\.Design"):
        ss.linear_delay_margin("design", net)
    with pytest.raises(TypeError, match=r"`network` must be a scalesync\.Network"):
        ss.linear_delay_margin(d, np.eye(3))
    with pytest.raises(ValueError, match="`kind` must be one of"):
        ss.linear_delay_margin(d, net, kind="output")
    with pytest.raises(ValueError, match=r"component of 10 agents: .* 60 rows, above 30"):
        ss.linear_delay_margin(d, ss.networks.ring(10))


def test_margin_rows_carry_the_linear_delay_bound():
    """A delay row of continuous controllers reports the smallest linear delay margin of
    its networks, in its table and dashed in its plot; on the closed-form case above the
    measured margin is just below it."""
    d = ss.design(ss.Agent([[0.0]], [[1.0]]))
    m = ss.margin(d, "input_delay", families=["path"], sizes=[2], seeds=1, rtol=0.5,
                  progress=False)  # fmt: skip
    (row,) = m.rows
    expected = ss.linear_delay_margin(d, ss.networks.path(2)).delay
    assert row.linear == expected and f" {expected:.4g} |" in m.table()
    assert row.value <= expected
    pytest.importorskip("matplotlib")
    lines = m.plot().lines
    assert [ln.get_label() for ln in lines] == ["path", "path, linear regime"]
    assert list(lines[1].get_ydata()) == [expected] and lines[1].get_linestyle() == "--"
