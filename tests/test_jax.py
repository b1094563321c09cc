"""The JAX engine (on the CPU here): agreement with the reference, events, budgets, errors."""

from __future__ import annotations

import numpy as np
import pytest

import scalesync as ss
from conftest import ALL_PROTOCOLS, SATURATED_T, rel_dev, saturated_case
from scalesync._simulate._engines import _jax

pytest.importorskip("jax")


@pytest.mark.parametrize(("number", "kind", "coupling"), ALL_PROTOCOLS)
def test_jax_engine_matches_the_reference_under_saturation(designs, number, kind, coupling):
    """JAX's Dormand-Prince on the whole state converges to the DOP853 reference.

    Bounds as for the compiled engine (tests/test_engine.py): 5e6·rtol = 5e-5 at rtol
    1e-11, for states and controller states (measured worst 1.4e-6 here and 1.04e-6 for
    the states on another CPU: 35× or more). At its default rtol 1e-8 a single-rate
    method on the whole state is less accurate than the multirate default (measured up
    to 7.1e-4, mixed agents): bound 1e-2, 14×. Tightening to 1e-11 must shrink the error
    at least tenfold (measured 200-2,000×)."""
    d = designs[number]
    net, kw, ref = saturated_case(d, number)
    jx = ss.simulate(d, net, engine="jax", rtol=1e-11, **kw)
    assert jx.success and jx.settings["engine"] == "jax" and jx.settings["method"] == "RK45"
    np.testing.assert_array_equal(jx.t, SATURATED_T)  # records from the dense output
    assert rel_dev(jx, ref) < 5e-5
    np.testing.assert_allclose(jx.controller, ref.controller, atol=5e-5 * np.abs(ref.x[0]).max())
    default = ss.simulate(d, net, engine="jax", **kw)
    assert default.settings["rtol"] == 1e-8
    assert rel_dev(default, ref) < 1e-2
    assert rel_dev(jx, ref) < rel_dev(default, ref) / 10


def test_jax_engine_steps_like_the_compiled_rk45():
    """The same rows, method and step control as the compiled engine's RK45 (SciPy's):
    about the same steps and the same accuracy. Saturation kinks make accept/reject
    decisions sensitive to rounding, so the step counts differ by a few percent (measured
    2 % here, 4.9 % on another CPU): band 15 %. Accuracy at rtol 1e-8: measured 1.9e-5
    (compiled) and 1.7e-6 (JAX); bound 1e-3, the default's documented accuracy."""
    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(2)
    kw = dict(t_final=30.0, seed=3, t_eval=[0.0, 30.0], progress=False)
    ref = ss.simulate(d, net, engine="scipy", method="DOP853", rtol=1e-12, **kw)
    compiled = ss.simulate(d, net, engine="numba", method="RK45", rtol=1e-8, **kw)
    jx = ss.simulate(d, net, engine="jax", rtol=1e-8, **kw)
    assert abs(jx.stats["n_steps"] - compiled.stats["n_steps"]) <= 0.15 * compiled.stats["n_steps"]
    assert rel_dev(jx, ref) < 1e-3 and rel_dev(compiled, ref) < 1e-3


def test_jax_event_and_settling_time_agree_with_the_reference():
    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(2)
    kw = dict(t_final=2000.0, seed=4, until=1e-3, rtol=1e-10, progress=False)
    ref = ss.simulate(d, net, engine="scipy", **kw)
    jx = ss.simulate(d, net, engine="jax", **kw)
    assert ref.status == jx.status == "synchronized"
    assert jx.t[-1] == pytest.approx(ref.t[-1], rel=1e-6)
    assert jx.sync_error(relative=True)[-1] == pytest.approx(1e-3, rel=1e-6)
    assert jx.message == f"synchronized at t = {jx.t[-1]:.6g}"
    # without t_eval: evenly spaced records up to the event
    assert np.all(np.diff(jx.t) > 0) and jx.t.size > 100


def test_jax_budgets():
    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(2)
    sim = ss.simulate(d, net, t_final=500.0, seed=1, engine="jax", max_steps=20, progress=False)
    assert sim.status == "budget" and not sim.success
    assert "step budget of 20" in sim.message
    assert sim.stats["n_steps"] == 20 and 0.0 < sim.t[-1] < 500.0
    # the record closes with the state the run stopped at
    assert np.isfinite(sim.x[-1]).all()


def test_jax_warns_on_a_stiff_network():
    d = ss.design(ss.example(1).agent)
    hub = ss.networks.star(200, direction="both")  # the hub hears 199 agents
    with pytest.warns(ss.StiffnessWarning, match="the JAX engine has only RK45.*engine='numba'"):
        sim = ss.simulate(d, hub, t_final=0.2, seed=0, engine="jax", progress=False)
    assert sim.success and sim.settings["method"] == "RK45"


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"engine": "jax", "method": "MR"}, "engine 'jax' has methods \\['RK45'\\]"),
        ({"engine": "jax", "method": "BDF"}, "engine 'jax' has methods"),
    ],
)
def test_bad_jax_input(kwargs, match):
    d = ss.design(ss.example(1).agent)
    with pytest.raises(ValueError, match=match):
        ss.simulate(d, ss.networks.paper_network(1), seed=0, progress=False, **kwargs)


def test_missing_jax_names_the_extra(monkeypatch):
    monkeypatch.setattr(_jax, "available", lambda: False)
    d = ss.design(ss.example(1).agent)
    with pytest.raises(ImportError, match=r"pip install 'scalesync\[gpu\]'"):
        ss.simulate(d, ss.networks.paper_network(1), seed=0, engine="jax", progress=False)
