"""The input floor: closed forms, the bound it is on simulated runs, and bad input."""

from __future__ import annotations

import numpy as np
import pytest

import scalesync as ss
from conftest import ALL_PROTOCOLS


def test_double_integrator_floor_is_the_largest_velocity_error():
    # x'' = sat(u): the velocity moves at rate <= level
    agent = ss.example(1).agent
    E = np.array([[5.0, -40.0], [-80.0, 10.0], [0.0, 25.0]])
    scale = np.linalg.norm(E, axis=1).max()
    assert ss.input_floor(agent, E, tol=1e-3) == pytest.approx(40.0 - 1e-3 * scale)
    assert ss.input_floor(agent, E, tol=1e-3, saturation=2.0) == pytest.approx(
        (40.0 - 1e-3 * scale) / 2.0
    )


def test_example2_floor_is_the_largest_decoupled_coordinate():
    """In q = B_S⁻¹ (x3, x4, x5) each q_k is driven by σ(u_k) alone (rows of A vanish)."""
    agent = ss.example(2).agent
    rows = [2, 3, 4]
    assert not agent.A[rows].any()
    rng = np.random.default_rng(3)
    E = rng.uniform(-100.0, 100.0, size=(20, 7))
    q = E[:, rows] @ np.linalg.inv(agent.B[rows]).T
    # the vertex directions: w = B_S^-T e_k, each with sum |B^T w| = 1; tol term per k
    W = np.zeros((7, 3))
    W[rows] = np.linalg.inv(agent.B[rows]).T
    scale = np.linalg.norm(E, axis=1).max()
    expected = (np.abs(q) - 1e-3 * scale * np.linalg.norm(W, axis=0)).max()
    # the directions come from an SVD null-space basis, the expectation from inv(): they
    # agree to about cond·eps (cond <= 1e3 here); 1e-10 is the module's rank tolerance
    assert ss.input_floor(agent, E) == pytest.approx(expected, rel=1e-10)
    # per input level: q_k moves at rate <= s_k
    levels = np.array([1.0, 2.0, 4.0])
    scaled = ((np.abs(q) - 1e-3 * scale * np.linalg.norm(W, axis=0)) / levels).max()
    assert ss.input_floor(agent, E, saturation=levels) == pytest.approx(scaled, rel=1e-10)


def test_invertible_A_has_no_floor():
    agent = ss.Agent([[0.0, 1.0], [-1.0, 0.0]], [[0.0], [1.0]])  # an oscillator
    assert ss.input_floor(agent, [[100.0, -50.0]]) == 0.0


@pytest.mark.parametrize(("number", "kind", "coupling"), ALL_PROTOCOLS)
def test_no_simulated_run_beats_the_floor(designs, number, kind, coupling):
    d = designs[number]
    net = ss.networks.random_tree(8, extra_edges=4, seed=number)
    sim = ss.simulate(d, net, t_final=5000.0, seed=number, ic_size=(10.0, 100.0), until=1e-3,
                      progress=False)  # fmt: skip
    assert sim.status == "synchronized"
    floor = sim.input_floor(1e-3)
    assert floor == ss.input_floor(d.agent, sim.x[0] - sim.xr[0])
    assert sim.settling_time(1e-3) >= floor
    assert f"input floor {floor:.4g}" in sim.summary()
    if kind != "neutrally_stable":  # a zero eigenvalue: some state moves at a bounded rate
        assert floor > 0


def test_paper_example2_settles_close_to_its_floor():
    """From entries of size 10-100 the paper's gains settle within 2x of the input floor
    (measured 1.44×; settling times move under 1 % between rtol 1e-4 and 1e-6): no gain
    can make them 3x faster."""
    sim = ss.simulate(ss.example(2).design(), ss.networks.paper_network(2), t_final=1e4,
                      seed=1, ic_size=(10.0, 100.0), until=1e-3, rtol=1e-6,
                      progress=False)  # fmt: skip
    floor = sim.input_floor()
    assert floor <= sim.settling_time() < 2.0 * floor


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"errors": np.zeros((3, 3))}, ss.DimensionError, r"`errors` must have shape \(N, 2\)"),
        ({"errors": [[np.nan, 0.0]]}, ValueError, "`errors` has NaN"),
        ({"tol": 0.0}, ValueError, r"`tol` must lie in \(0, 1\)"),
        ({"saturation": -1.0}, ValueError, "`saturation` levels must be finite and > 0"),
        ({"saturation": [1.0, 2.0]}, ss.DimensionError, "one level or one per input"),
    ],
)
def test_bad_floor_input(kwargs, error, match):
    args = {"errors": [[1.0, 2.0]], **kwargs}
    with pytest.raises(error, match=match):
        ss.input_floor(ss.example(1).agent, **args)
    with pytest.raises(TypeError, match=r"`agent` must be a scalesync\.Agent"):
        ss.input_floor("agent", [[1.0, 2.0]])
