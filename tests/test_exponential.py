"""The exponential multirate method (``method="EMR"``): the linear network rows advanced
exactly, in the modes of ``L̄`` (undirected networks) or with a dense ``exp(M h)``
(directed ones), each agent's ``χ`` on its own steps through the switches as in ``"MR"``.

Most tests run the kernel code as Python (``NumbaEngine(jit=False)``, the same code; see
test_engine) so that no model compiles; test_simulate runs it compiled, as the default on a
stiff hub.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import linalg

import scalesync as ss
from conftest import random_design
from scalesync.engines import NumbaEngine, ScipyEngine

KINDS = ["neutrally_stable", "double_integrator", "mixed"]
PYTHON = NumbaEngine(jit=False)


def _network(n_agents: int, seed: int, *, undirected: bool) -> ss.Network:
    """A random tree with two extra edges; undirected: each edge both ways, with random
    symmetric weights in [1, 5] (``L̄`` symmetric, so the rows go in its modes)."""
    net = ss.networks.random_tree(n_agents, extra_edges=2, seed=seed)
    if not undirected:
        return net
    A = net.adjacency.toarray()
    both = (A + A.T) > 0
    w = np.triu(np.random.default_rng(seed).uniform(1.0, 5.0, A.shape), 1)
    return ss.Network.from_adjacency(both * (w + w.T), roots=net.roots)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("coupling", ["full", "partial"])
@pytest.mark.parametrize("undirected", [False, True])
def test_linear_regime_is_the_matrix_exponential(kind, coupling, undirected):
    """From initial errors too small to saturate, the loop is linear: ``z(t) = exp(J t)
    z(0)``. Every record (those inside the method's steps too, and t_final itself, which
    its power-of-two steps must land on) equals it to 1e-8 of the initial error, at rtol
    1e-10: the network rows are exact to rounding and interpolated to rtol, each agent's
    ``χ`` integrated to a hundredth of it (measured at most 1.4e-9)."""
    seed = {"neutrally_stable": 3, "double_integrator": 5, "mixed": 17}[kind]
    d = random_design(kind, coupling, seed)
    net = _network(4, seed, undirected=undirected)
    t_eval = np.linspace(0.0, 3.0, 7)
    sim = ss.simulate(d, net, t_final=3.0, t_eval=t_eval, seed=seed, ic_size=(1e-6, 1e-5),
                      method="EMR", engine=PYTHON, rtol=1e-10, atol=1e-18,
                      error_estimate=False, progress=False)  # fmt: skip
    assert sim.success and sim.settings["method"] == "EMR"
    assert np.abs(sim.u).max() < 1.0  # never saturated
    assert sim.stats["n_kinks"] == 0
    np.testing.assert_array_equal(sim.t, t_eval)
    loop = ss.ClosedLoop(d, net)
    J = loop.jacobian_in(np.zeros((net.n_agents, d.agent.m), dtype=np.int8))(0.0, None)
    z0 = loop.pack(sim.x[0], sim.controller[0], sim.xr[0])
    scale = np.linalg.norm(sim.x[0] - sim.xr[0], axis=1).max()
    for r, t in enumerate(t_eval):
        z = linalg.expm(J.toarray() * t) @ z0
        x, xc, _ = loop.unpack(z)
        assert np.abs(sim.x[r] - x).max() <= 1e-8 * scale, t
        assert np.abs(sim.controller[r] - xc).max() <= 1e-8 * scale, t


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("coupling", ["full", "partial"])
@pytest.mark.parametrize("undirected", [False, True])
def test_saturated_regime_meets_the_default_accuracy(kind, coupling, undirected):
    """In the saturated regime, at the defaults (rtol 1e-8): within the documented 1e-6 of
    the initial error at the horizon of the kink-locating DOP853 reference at 1e-12,
    locating the same switches; the error estimate bounds the error within a factor of 10
    (above the reference's 1e-8 floor; see test_accuracy)."""
    seed = {"neutrally_stable": 11, "double_integrator": 13, "mixed": 17}[kind]
    d = random_design(kind, coupling, seed)
    net = _network(4, seed, undirected=undirected)
    kw = dict(t_final=8.0, seed=seed, ic_size=(1.0, 10.0), t_eval=[0.0, 8.0], progress=False)
    ref = ss.simulate(d, net, engine=ScipyEngine(kinks=True), method="DOP853", rtol=1e-12,
                      atol=1e-12, error_estimate=False, **kw)  # fmt: skip
    assert np.abs(ref.u).max() > 1.0  # saturated
    sim = ss.simulate(d, net, method="EMR", engine=PYTHON, **kw)
    scale = np.linalg.norm(ref.x[0] - ref.xr[0], axis=1).max()
    true = float(np.abs(sim.x[-1] - ref.x[-1]).max() / scale)
    assert true <= 1e-6
    assert sim.stats["n_kinks"] == ref.stats["n_kinks"] > 0
    assert true <= sim.accuracy + 1e-8
    assert sim.accuracy <= 10.0 * true + 1e-8


def test_too_large_for_a_dense_exponential_says_what_to_use():
    """A directed tree's ``L̄`` is defective (equal weights), so ``exp(M h)`` would be dense:
    past DENSE_MAX network states the method refuses, naming the methods to use."""
    d = ss.design(ss.example(1).agent)
    net = ss.networks.random_tree(400, seed=0)
    match = r"method='EMR' needs exp\(M h\) densely.*1600 \(400 agents × 4\): use method='MR'"
    with pytest.raises(ValueError, match=match):
        ss.simulate(d, net, t_final=1.0, seed=0, method="EMR", engine=PYTHON, progress=False)
