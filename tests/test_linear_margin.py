"""``linear_sampling_margin``: the common sampling period at which the linear-regime
sampled loop stops being Schur stable, from the diagonal blocks of its one-period matrix.

Checked against the spectral radius of the whole one-period matrix, built agent by agent
from the exported discrete controllers (``conftest.lifted_loop``, itself checked against
the simulator in ``test_sampling.py``), on random models of every class; and for the
property it rests on: on a network without cycles it depends on the in-degrees present,
not on ``N``.
"""

from __future__ import annotations

import numpy as np
import pytest

import scalesync as ss
from conftest import lifted_loop, random_design

KINDS = ["neutrally_stable", "double_integrator", "mixed"]


def _weighted(seed):
    """Five agents, weights drawn apart (so that no two agents' blocks, and no two
    eigenvalues of the whole matrix, coincide): a root 0, a cycle 1 <-> 2 fed by 0, and
    3, 4 outside every cycle."""
    rng = np.random.default_rng(seed)
    W = np.zeros((5, 5))
    for i, j in ((1, 0), (1, 2), (2, 1), (3, 2), (4, 3), (4, 0)):
        W[i, j] = rng.uniform(0.5, 2.0)
    return ss.Network.from_adjacency(W, roots=[0])


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("coupling", ["full", "partial"])
def test_blocks_are_the_whole_loops_spectral_radius(kind, coupling):
    """Random models of every class on a weighted network with a cycle: the blocks' radius
    equals the whole matrix's at every period (to 1e-6: a double eigenvalue, which these
    agents' blocks can have, is computed to about sqrt(eps) in either matrix), and the
    whole matrix's radius crosses 1 at the margin found (1e-4 on each side moves it by
    about 1e-4 times its slope, far beyond that error)."""
    seed = {"neutrally_stable": 3, "double_integrator": 5, "mixed": 17}[kind]
    d = random_design(kind, coupling, seed)
    net = _weighted(seed)
    m = ss.linear_sampling_margin(d, net, ceiling=20.0)
    assert m.blocks == 4  # the cycle, and agents 0, 3 and 4 (each its own in-degree)
    top = min(m.period, 20.0)
    for h in np.geomspace(0.05 * top, top, 5):
        whole = np.abs(np.linalg.eigvals(lifted_loop(d, net, h))).max()
        assert m.radius(h) == pytest.approx(whole, abs=1e-6), f"h = {h}"
    if np.isfinite(m.period):
        assert m.radius(m.period) == pytest.approx(1.0, abs=1e-7)
        for factor, side in ((1 - 1e-4, -1.0), (1 + 1e-4, 1.0)):
            whole = np.abs(np.linalg.eigvals(lifted_loop(d, net, m.period * factor))).max()
            assert side * (whole - 1.0) > 0.0, f"{factor}: {whole}"
        assert set(m.agents) <= set(range(5)) and m.agents
        assert m.in_degree == pytest.approx(
            max(net.expanded_laplacian().diagonal()[list(m.agents)]), rel=1e-12
        )
        # and it is the first crossing: below it the radius stays under 1 on a fine grid
        for h in np.linspace(0.01 * m.period, m.period * (1 - 1e-4), 60):
            assert m.radius(h) < 1.0, f"h = {h}"
    else:
        assert m.agents == () and np.isnan(m.in_degree)


def test_paper_example_1_crossing_and_scale_free_on_paths():
    """Example 1 on the paper's 3-agent network (one cycle of 3): the crossing of the
    whole lifted matrix (h* = 0.52663, see test_sampling). On directed paths every
    non-root agent has in-degree 1, so the margin of 4 agents and of 3000 is the same
    number, from two blocks (the whole matrix of a long path would be ill-conditioned)."""
    from scipy import optimize

    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(1)
    boundary = optimize.brentq(
        lambda h: np.abs(np.linalg.eigvals(lifted_loop(d, net, h))).max() - 1.0,
        0.3, 0.7, xtol=1e-12,
    )  # fmt: skip
    m = ss.linear_sampling_margin(d, net)
    assert m.period == pytest.approx(boundary, rel=1e-8)
    assert m.agents == (0, 1, 2) and m.blocks == 1 and m.in_degree == 2.0
    short, long = (ss.linear_sampling_margin(d, ss.networks.path(N)) for N in (4, 3000))
    assert short.blocks == long.blocks == 2
    assert short.period == long.period
    assert short.in_degree == 1.0 and len(long.agents) in (1, 2999)
    # the whole matrix of path(4) has each of the non-root block's eigenvalues three
    # times over a Jordan chain: computed only to about eps^(1/3) ~ 6e-6 (1.3e-6 seen)
    whole = np.abs(np.linalg.eigvals(lifted_loop(d, ss.networks.path(4), short.period)))
    assert whole.max() == pytest.approx(1.0, abs=1e-4)


def test_a_ceiling_below_the_margin_gives_inf():
    d = ss.design(ss.example(1).agent)
    m = ss.linear_sampling_margin(d, ss.networks.path(3), ceiling=0.2)
    assert m.period == np.inf and m.agents == () and np.isnan(m.in_degree)
    assert m.ceiling == 0.2 and m.radius(0.2) < 1.0


def test_bad_input_is_refused():
    d = ss.design(ss.example(1).agent)
    net = ss.networks.path(3)
    with pytest.raises(TypeError, match=r"`design` must be a scalesync\.Design"):
        ss.linear_sampling_margin("design", net)
    with pytest.raises(TypeError, match=r"`network` must be a scalesync\.Network"):
        ss.linear_sampling_margin(d, np.eye(3))
    with pytest.raises(ValueError, match="`ceiling`"):
        ss.linear_sampling_margin(d, net, ceiling=0.0)
    with pytest.raises(ValueError, match="`rtol`"):
        ss.linear_sampling_margin(d, net, rtol=float("nan"))
    with pytest.raises(ValueError, match="strongly connected component of 1000 agents"):
        ss.linear_sampling_margin(d, ss.networks.ring(1000))
    m = ss.linear_sampling_margin(d, net)
    with pytest.raises(ValueError, match="`period`"):
        m.radius(-1.0)


def test_margin_rows_carry_the_linear_bound():
    """A sampling-period row reports the smallest linear margin of its networks, in its
    table and dashed in its plot; a delay row of sampled controllers reports nan, and its
    table and plot have no such column or line (a continuous loop's delay rows: see
    test_linear_delay.py)."""
    # Example 1's sampled kernels, which test_sampled_delays compiles too
    m = ss.margin(ss.design(ss.example(1).agent), "input_delay", families=["path"],
                  sizes=[2], seeds=1, rtol=0.5, sampling=ss.Sampling(period=0.1),
                  progress=False)  # fmt: skip
    assert np.isnan(m.rows[0].linear) and "linear regime" not in m.table()
    d = ss.design(ss.Agent([[0.0]], [[1.0]]))
    p = ss.margin(d, "sampling_period", families=["path"], sizes=[2], seeds=1, rtol=0.5,
                  progress=False)  # fmt: skip
    (row,) = p.rows
    expected = ss.linear_sampling_margin(d, ss.networks.path(2)).period
    assert row.linear == expected and f" {expected:.4g} |" in p.table()
    pytest.importorskip("matplotlib")
    lines = p.plot().lines  # the margin, and its linear bound dashed in the same colour
    assert [ln.get_label() for ln in lines] == ["path", "path, linear regime"]
    assert list(lines[1].get_ydata()) == [expected] and lines[1].get_linestyle() == "--"
    assert lines[0].get_color() == lines[1].get_color()
    assert [ln.get_label() for ln in m.plot().lines] == ["path"]  # no bound known


def test_a_hub_that_listens_to_many_is_found_at_its_short_period():
    """One agent fed by 400 roots (in-degree 400): its block crosses far below the
    agent's own time scale, and the margin is that block's first crossing."""
    d = ss.design(ss.example(1).agent)
    W = np.zeros((401, 401))
    W[400, :400] = 1.0
    m = ss.linear_sampling_margin(d, ss.Network.from_adjacency(W, roots=range(400)))
    assert m.agents == (400,) and m.in_degree == 400.0 and m.blocks == 2
    assert 0.0 < m.period < 0.682 / 100  # the in-degree-1 margin over 100 at least
    assert m.radius(m.period) == pytest.approx(1.0, abs=1e-7)
    for h in np.geomspace(1e-3 * m.period, m.period * (1 - 1e-4), 40):
        assert m.radius(h) < 1.0, f"h = {h}"
