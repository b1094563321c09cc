"""Accuracy through the saturation's kinks: located switches, the default accuracy, and
the error estimate of every run.

The reference is SciPy's DOP853 at rtol = atol = 1e-12 with the switches located
(``ScipyEngine(kinks=True)``): between switches the right-hand side is affine, so the
solver's error estimate holds; two such references at 1e-11 and 1e-13 agree to about 1e-9
of the initial error on these problems, while DOP853 at 1e-13 stepping over the kinks is
off by up to 1.4e-6 (``benchmarks/accuracy.py``).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import scalesync as ss
from conftest import random_model
from scalesync.engines import NumbaEngine, ScipyEngine

KINDS = ["neutrally_stable", "double_integrator", "mixed"]
#: The documented default accuracy: global error at the horizon over the initial error.
DEFAULT_ACCURACY = 1e-6
#: What the reference resolves (its error, relative to the initial one, with a margin of
#: 10 over the 1e-11/1e-13 disagreement).
REFERENCE_FLOOR = 1e-8


def _case(kind: str, coupling: str, seed: int, n_agents: int):
    A, B, C = random_model(kind, seed, cond=10.0)
    agent = ss.Agent(A, B, None if coupling == "full" else C)
    d = ss.design(agent, coupling=coupling, kind=kind)
    net = ss.networks.random_tree(n_agents, extra_edges=2, seed=seed % 997)
    return d, net


def _reference(d, net, **kw):
    return ss.simulate(d, net, engine=ScipyEngine(kinks=True), method="DOP853", rtol=1e-12,
                       atol=1e-12, error_estimate=False, **kw)  # fmt: skip


def _final_error(sim, ref) -> float:
    """max |x(T) - x_ref(T)| over the initial synchronization error."""
    scale = np.linalg.norm(ref.x[0] - ref.xr[0], axis=1).max()
    return float(np.abs(sim.x[-1] - ref.x[-1]).max() / scale)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("coupling", ["full", "partial"])
@given(seed=st.integers(0, 2**31 - 1), n_agents=st.integers(3, 6))
@settings(max_examples=2)
def test_default_accuracy_on_random_models_in_the_saturated_regime(kind, coupling, seed,
                                                                    n_agents):  # fmt: skip
    """The compiled engine's default (multirate, rtol 1e-8, switches located) reaches the
    documented 1e-6 of the initial error at the horizon, on random models of every class
    from entries of size 1-10 (the inputs saturate). Run as Python (``jit=False``: the
    same kernel code, see test_engine), so that no model compiles; measured worst on the
    benchmark's models 7e-8, a margin of 14."""
    d, net = _case(kind, coupling, seed, n_agents)
    kw = dict(t_final=8.0, seed=seed, ic_size=(1.0, 10.0), t_eval=[0.0, 8.0], progress=False)
    ref = _reference(d, net, **kw)
    assert np.abs(ref.u).max() > 1.0  # saturated
    sim = ss.simulate(d, net, engine=NumbaEngine(jit=False), method="MR", **kw)
    assert sim.settings["rtol"] == 1e-8
    assert _final_error(sim, ref) <= DEFAULT_ACCURACY
    # the estimate bounds the error, within a factor of 10 (above what the reference sees)
    true = _final_error(sim, ref)
    assert sim.accuracy is not None
    assert true <= sim.accuracy + REFERENCE_FLOOR
    assert sim.accuracy <= 10.0 * true + REFERENCE_FLOOR


def test_compiled_default_meets_the_stated_accuracy_and_its_estimate():
    """The compiled kernel itself, at its defaults, on the benchmark's hardest model for
    the new default (mixed, partial-state; here on a 13-agent tree; 6.4e-5 before the switches
    were located, 1.0e-7 after): within 1e-6 at t = 30, the estimate within [1, 10] times
    the error (measured 4.7-5.5 times on the benchmark's mixed partial-state models)."""
    kind, coupling, seed = "mixed", "partial", 1
    d, net = _case(kind, coupling, seed, 13)
    kw = dict(t_final=30.0, seed=seed, ic_size=(1.0, 10.0), t_eval=[0.0, 30.0], progress=False)
    ref = _reference(d, net, **kw)
    sim = ss.simulate(d, net, engine="numba", **kw)
    assert sim.settings["method"] == "MR"
    true = _final_error(sim, ref)
    assert true <= DEFAULT_ACCURACY
    assert sim.stats["n_kinks"] > 0
    assert true <= sim.accuracy + REFERENCE_FLOOR
    assert sim.accuracy <= 10.0 * true + REFERENCE_FLOOR


def test_switches_located_make_the_reference_converge():
    """DOP853 with the switches located: at rtol 1e-9 within 5e-7 of its 1e-12 run
    (measured 4.1e-8: a margin of 12), both locating the same switches (273); stepping over
    them at 1e-9 is worse. By how much depends on where the steps happen to fall on each
    machine's rounding (measured 47 and 4,000 times worse on two machines), so only the
    order is asserted."""
    d, net = _case("double_integrator", "partial", 3, 29)
    kw = dict(t_final=30.0, seed=3, ic_size=(1.0, 10.0), t_eval=[0.0, 30.0], progress=False,
              error_estimate=False, method="DOP853")  # fmt: skip
    ref = ss.simulate(d, net, engine=ScipyEngine(kinks=True), rtol=1e-12, atol=1e-12, **kw)
    loose = ss.simulate(d, net, engine=ScipyEngine(kinks=True), rtol=1e-9, atol=1e-9, **kw)
    over = ss.simulate(d, net, engine=ScipyEngine(kinks=False), rtol=1e-9, atol=1e-9, **kw)
    assert ref.stats["n_kinks"] == loose.stats["n_kinks"] > 100
    assert "n_kinks" not in over.stats
    assert _final_error(loose, ref) < 5e-7
    assert _final_error(over, ref) > _final_error(loose, ref)


def test_right_hand_side_held_in_regions_is_the_right_hand_side_there():
    """``rhs_in(regions(z))`` equals ``rhs`` at z and is affine; its Jacobian is
    ``jacobian`` there; the regions say which inputs saturate and on which side."""
    d, net = _case("mixed", "partial", 5, 6)
    rng = np.random.default_rng(0)
    z = rng.uniform(-5, 5, ss.ClosedLoop(d, net).size)
    u = ss.ClosedLoop(d, net).inputs(ss.ClosedLoop(d, net).unpack(z)[1][:, -d.agent.n :])
    level = np.median(np.abs(u), axis=0)  # about half of the inputs saturate
    loop = ss.ClosedLoop(d, net, saturation=level)
    reg = loop.regions(z)
    v = u / level
    assert np.array_equal(reg == 1, v > 1) and np.array_equal(reg == -1, v < -1)
    assert (reg == 0).any() and (reg != 0).any()
    f = loop.rhs_in(reg)
    np.testing.assert_allclose(f(0.0, z), loop.rhs(0.0, z), rtol=1e-13, atol=1e-12)
    dz = rng.standard_normal(loop.size)
    # affine: f(z + dz) - f(z) = J dz exactly (up to rounding)
    J = loop.jacobian_in(reg)(0.0, z)
    np.testing.assert_allclose(f(0.0, z + dz) - f(0.0, z), J @ dz, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(J.toarray(), loop.jacobian(0.0, z).toarray(), atol=1e-14)


def test_error_estimate_is_optional_recorded_and_kept_in_files(tmp_path):
    """``error_estimate=False`` skips it; it is in the summary and survives a file."""
    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(1)
    kw = dict(t_final=20.0, seed=1, progress=False, engine="numba")
    sim = ss.simulate(d, net, **kw)
    assert sim.accuracy is not None and 0.0 < sim.accuracy < 1e-6
    assert sim.stats["estimate_time"] >= 0.0
    assert f"estimated error {sim.accuracy:.1e}" in sim.summary()
    sim.save(tmp_path / "run.h5")
    assert ss.Simulation.load(tmp_path / "run.h5").accuracy == sim.accuracy
    off = ss.simulate(d, net, error_estimate=False, **kw)
    assert off.accuracy is None and "accuracy" not in off.stats
    np.testing.assert_array_equal(off.x, sim.x)


def test_bad_accuracy_options():
    d = ss.design(ss.example(1).agent)
    with pytest.raises(TypeError, match="`error_estimate` must be True or False"):
        ss.simulate(d, ss.networks.paper_network(1), t_final=1.0, seed=0, error_estimate="y")
    for bad in ("sometimes", 1, None):
        with pytest.raises(ValueError, match="`kinks` must be 'auto', True or False"):
            ScipyEngine(kinks=bad)
    loop = ss.ClosedLoop(d, ss.networks.paper_network(1))
    for bad in (np.full((3, 1), 2), np.zeros((3, 2)), 0, np.full((3, 1), True)):
        with pytest.raises(ValueError, match=r"`regions` must be an array of shape \(3, 1\)"):
            loop.rhs_in(bad)
        with pytest.raises(ValueError, match=r"`regions` must be an array of shape \(3, 1\)"):
            loop.jacobian_in(bad)


def test_until_event_in_a_step_that_ends_on_a_switch():
    """SciPy's engine restarts its solver at a switch; an ``until`` crossing in that same
    step is located on the step's own dense output (it used to ask the new solver for
    one, which has none). The event agrees with the multirate method's to 1e-6."""
    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(2)
    kw = dict(t_final=300.0, seed=1, progress=False, until=0.5, error_estimate=False)
    sim = ss.simulate(d, net, engine="scipy", method="DOP853", **kw)
    assert sim.status == "synchronized" and sim.stats["n_kinks"] > 0
    mr = ss.simulate(d, net, engine="numba", method="MR", **kw)
    assert sim.t[-1] == pytest.approx(mr.t[-1], rel=1e-6)
