"""The compiled engine: agreement with the reference engine, closed forms, batches, stiffness."""

from __future__ import annotations

import warnings
from functools import partial

import numpy as np
import pytest
from numba import config as numba_config
from scipy import linalg

import scalesync as ss
from conftest import ALL_PROTOCOLS, SATURATED_T, rel_dev, saturated_case
from scalesync._simulate._choose import network_rate, stiffness_rate
from scalesync._simulate._coords import from_error, to_error
from scalesync._simulate._engines._numba import _engine

#: These tests check trajectories, choices and kernels, not the error estimate (that is
#: test_accuracy's): without it each run costs about 0.6 of itself less.
simulate = partial(ss.simulate, error_estimate=False)


@pytest.mark.parametrize(("number", "kind", "coupling"), ALL_PROTOCOLS)
@pytest.mark.slow
def test_compiled_engine_matches_the_reference_under_saturation(designs, number, kind, coupling):
    """Both compiled methods converge to SciPy's DOP853 at rtol 1e-12.

    Bounds, relative to the initial synchronization error: the saturation kinks amplify
    local errors over t = 40 by a factor up to K ≈ 1e5 (global error ≈ K·rtol; measured
    worst 5.4e-7 at rtol 1e-11 here and 1.0e-6 with the same rows on another CPU), so
    rtol 1e-11 is held to 5e6·rtol = 5e-5 (a margin of 50× or more), and the default
    rtol 1e-8 to the documented 1e-3 (worst measured 6.6e-5: 15×). Tightening rtol from
    1e-8 to 1e-11 must shrink the error at least tenfold (measured 200-1,100×): the runs
    converge, not just agree."""
    d = designs[number]
    net, kw, ref = saturated_case(d, number)
    fast = simulate(d, net, engine="numba", rtol=1e-11, **kw)
    whole = simulate(d, net, engine="numba", method="RK45", rtol=1e-11, **kw)
    default = simulate(d, net, **kw)
    assert fast.settings["engine"] == default.settings["engine"] == "numba"
    assert fast.settings["method"] == default.settings["method"] == "MR"
    assert rel_dev(fast, ref) < 5e-5
    assert rel_dev(whole, ref) < 5e-5
    assert default.settings["rtol"] == 1e-8
    assert rel_dev(default, ref) < 1e-3
    assert rel_dev(fast, ref) < rel_dev(default, ref) / 10
    np.testing.assert_allclose(fast.controller, ref.controller, atol=5e-5 * np.abs(ref.x[0]).max())


@pytest.mark.parametrize(("number", "kind", "coupling"), ALL_PROTOCOLS)
def test_linear_regime_matches_the_matrix_exponential(designs, number, kind, coupling):
    """Small initial conditions never saturate: the closed form is expm of the loop matrix."""
    d = designs[number]
    net = ss.networks.paper_network(1)
    loop = ss.ClosedLoop(d, net)
    rng = np.random.default_rng(number)
    N, n, nc = net.n_agents, d.agent.n, loop.n_controller
    x0, xr0, c0 = (1e-4 * rng.standard_normal(s) for s in ((N, n), (n,), (N, nc)))
    sim = simulate(
        d, net, x0=x0, xr0=xr0, controller0=c0, t_final=10.0, t_eval=[0.0, 5.0, 10.0],
        engine="numba", rtol=1e-11, atol=1e-16, progress=False,
    )  # fmt: skip
    assert np.abs(sim.u).max() < 1.0
    M = loop.linear_matrix()
    z0 = loop.pack(x0, c0, xr0)
    for k, t in enumerate(sim.t):
        x, xc, _ = loop.unpack(linalg.expm(M * t) @ z0)
        np.testing.assert_allclose(sim.x[k], x, atol=1e-9 * np.abs(z0).max())
        np.testing.assert_allclose(sim.controller[k], xc, atol=1e-9 * np.abs(z0).max())


@pytest.mark.parametrize("coupling", ["full", "partial"])
def test_error_coordinates_round_trip(coupling):
    net = ss.networks.scale_free(30, seed=2)
    Lbar = net.expanded_laplacian()
    rng = np.random.default_rng(0)
    n = 3
    nc = 2 * n if coupling == "partial" else n
    x, xc, xr = rng.standard_normal((30, n)), rng.standard_normal((30, nc)), rng.standard_normal(n)
    W = to_error(x, xc, xr, Lbar, coupling == "partial")
    assert W.shape == (30, 3 * n if coupling == "partial" else 2 * n)
    x2, xc2 = from_error(W, xr, Lbar, coupling == "partial")
    np.testing.assert_allclose(x2, x, atol=1e-12)
    np.testing.assert_allclose(xc2, xc, atol=1e-12)


def test_settling_time_and_event_agree_with_the_reference():
    """The until event is located on each engine's dense output. At rtol 1e-10 the event
    times agree with SciPy's to 2e-11 (MR, RK45) and 7e-8 (RKC, second order); the bound
    1e-6 leaves a margin of 15× or more. The error at the event equals the level to the
    root finder's accuracy (measured 5e-12)."""
    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(2)
    kw = dict(t_final=2000.0, seed=4, until=1e-3, progress=False)
    ref = simulate(d, net, engine="scipy", rtol=1e-10, **kw)
    for method in ("MR", "RK45", "RKC"):
        fast = simulate(d, net, engine="numba", method=method, rtol=1e-10, **kw)
        assert ref.status == fast.status == "synchronized", method
        assert fast.t[-1] == pytest.approx(ref.t[-1], rel=1e-6), method
        assert fast.sync_error(relative=True)[-1] == pytest.approx(1e-3, rel=1e-6), method
        assert fast.settling_time() == pytest.approx(ref.settling_time(), rel=1e-6), method
        # every accepted step is recorded (thinned) as by the reference engine
        assert fast.t.size > 50
        assert np.all(np.diff(fast.t) > 0)


def test_step_budget_in_the_compiled_engine():
    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(2)
    sim = simulate(d, net, t_final=500.0, seed=1, engine="numba", max_steps=20, progress=False)
    assert sim.status == "budget" and not sim.success
    assert "step budget of 20" in sim.message
    assert sim.stats["n_steps"] == 20 and sim.t[-1] < 500.0
    with pytest.raises(ValueError, match="`max_steps` must be"):
        simulate(d, net, t_final=5.0, seed=1, engine="numba", max_steps=0, progress=False)


def test_locality_renumbering_changes_nothing_but_rounding(monkeypatch):
    d = ss.design(ss.example(1).agent)
    net = ss.networks.scale_free(400, m=2, seed=7)
    kw = dict(t_final=20.0, seed=1, t_eval=[0.0, 10.0, 20.0], rtol=1e-11, progress=False,
              error_estimate=False)  # fmt: skip
    plain = simulate(d, net, engine="numba", **kw)
    monkeypatch.setattr(_engine, "REORDER_MIN", 10)
    seen = []
    original = _engine.locality_order

    def spy(*args):
        perm = original(*args)
        seen.append(perm)
        return perm

    monkeypatch.setattr(_engine, "locality_order", spy)
    renumbered = simulate(d, net, engine="numba", **kw)
    again = simulate(d, net, engine="numba", **kw)
    assert len(seen) == 2 and not np.array_equal(seen[0], np.arange(400))
    # the order is a function of the graph: the same input gives the same bits
    np.testing.assert_array_equal(seen[0], seen[1])
    np.testing.assert_array_equal(renumbered.x, again.x)
    # another summation order: the runs differ by at most twice the global error at rtol
    # 1e-11 (bound 5e6·rtol, as for the saturated reference runs above)
    assert rel_dev(renumbered, plain) < 5e-5


def test_runge_kutta_chebyshev_on_a_stiff_network():
    """RKC (second order) against RK45 at rtol 1e-10 (itself within 4e-7 of rtol 1e-11).
    Measured: 5.4e-5 at rtol 1e-6 (bound 1e-3: 18×) and 1.4e-6 at 1e-8, so tightening
    100× shrinks the error 38× (required: 4×); RK45, held by stability, needs 14× the
    evaluations (required: 2×)."""
    d = ss.design(ss.example(1).agent)
    net = ss.networks.scale_free(3000, m=2, hubs="receive", seed=1)
    assert net.in_degree.max() > 100  # stiff: explicit steps of about 3 / (2·in-degree)
    kw = dict(t_final=10.0, seed=2, t_eval=[0.0, 5.0, 10.0], progress=False)
    ref = simulate(d, net, engine="numba", method="RK45", rtol=1e-10, **kw)
    rkc = simulate(d, net, engine="numba", method="RKC", rtol=1e-6, **kw)
    tight = simulate(d, net, engine="numba", method="RKC", rtol=1e-8, **kw)
    assert rkc.success and rkc.settings["method"] == "RKC"
    assert rel_dev(rkc, ref) < 1e-3
    assert rel_dev(tight, ref) < rel_dev(rkc, ref) / 4
    assert rkc.stats["nfev"] < ref.stats["nfev"] / 2
    # the default past MR_STIFF_MAX (a hub listening to 1,499 agents: rate ~3,000): RKC,
    # with a warning
    big = ss.networks.star(1500, direction="both")
    with pytest.warns(ss.StiffnessWarning, match="Runge-Kutta-Chebyshev"):
        auto = simulate(d, big, t_final=1.0, seed=2, progress=False)
    assert auto.settings["engine"] == "numba" and auto.settings["method"] == "RKC"


def _chosen(d, net, **kw):
    sim = simulate(d, net, t_final=1.0, seed=0, progress=False, **kw)
    return sim.settings["engine"], sim.settings["method"]


def test_engine_selection():
    d = ss.design(ss.example(1).agent)
    small = ss.networks.paper_network(2)
    simulate(d, small, t_final=1.0, seed=0, engine="numba", method="MR", progress=False)
    assert _chosen(d, small) == ("numba", "MR")  # its kernel is cached now
    assert _chosen(d, small, method="RK45") == ("numba", "RK45")
    assert _chosen(d, small, method="BDF") == ("scipy", "BDF")
    assert _chosen(d, small, method="RKC") == ("numba", "RKC")
    # loose tolerances: Dormand-Prince on the whole state; tight: multirate
    assert _chosen(d, small, rtol=1e-3, engine="numba") == ("numba", "RK45")
    assert _chosen(d, small, rtol=1e-4) == ("numba", "MR")
    # a stiff network part (rate 399) small enough to advance exactly: the exponential
    # multirate method (exponential_fits); SciPy's engine picks its BDF
    star = ss.networks.star(200, direction="both")
    assert _chosen(d, star) == ("numba", "EMR")
    assert _chosen(d, star, engine="scipy") == ("scipy", "BDF")
    assert set(ss.ENGINES) == {"numba", "scipy", "jax"}
    info = ss.ENGINES["numba"].methods["RK45"]
    assert info.batch and info.threads and info.default_rtol == 1e-8
    assert ss.ENGINES["jax"].methods["RK45"].gpu and ss.ENGINES["scipy"].methods["BDF"].implicit


def test_tiny_loop_without_a_cached_kernel_runs_on_scipy(tmp_path, monkeypatch):
    """A newcomer's first run does not wait for a compilation: a loop of at most 200 states
    whose kernel is not cached runs on DOP853 at the compiled engine's tolerance, and says
    so. Both lie within their global error of the truth: about K·rtol with K up to 1e5 on
    saturated runs; bound 5e6·rtol = 5e-2 of the initial error (measured 6e-6)."""
    monkeypatch.setenv("SCALESYNC_CACHE_DIR", str(tmp_path))
    # an agent of its own (3 states, 2 inputs, 2 outputs): no other test loads its kernel
    A = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.5], [0.0, -1.5, 0.0]])
    B = np.array([[1.0, 0.0], [0.0, 0.0], [0.5, 1.0]])
    d = ss.design(ss.Agent(A, B, np.array([[1.0, 1.0, 0.0], [0.0, 0.3, 1.0]])))
    net = ss.networks.paper_network(1)
    kw = dict(t_final=40.0, seed=3, t_eval=SATURATED_T, progress=False)
    first = simulate(d, net, **kw)
    assert (first.settings["engine"], first.settings["method"]) == ("scipy", "DOP853")
    assert first.settings["rtol"] == 1e-8 and "not cached" in first.settings["choice"]
    assert not list(tmp_path.glob("kernels/*.py"))  # nothing was compiled
    compiled = simulate(d, net, engine="numba", **kw)
    assert (compiled.settings["engine"], compiled.settings["method"]) == ("numba", "MR")
    again = simulate(d, net, **kw)
    assert again.settings["engine"] == "numba" and again.settings["method"] == "MR"
    assert rel_dev(first, compiled) < 5e6 * 1e-8


def test_stiff_agent_loop_stays_multirate_and_agrees():
    # Example 2's gains put an eigenvalue near -143 into the agent loop, not the network
    # part: the multirate method gives it to each agent's own steps
    loop = ss.ClosedLoop(ss.example(2).design(), ss.networks.paper_network(1))
    assert stiffness_rate(loop) > 100 > 50 > network_rate(loop)
    assert _chosen(loop.design, loop.network, engine="numba") == ("numba", "MR")
    # even at loose tolerances
    assert _chosen(loop.design, loop.network, engine="numba", rtol=1e-3) == ("numba", "MR")
    kw = dict(t_final=40.0, seed=4, t_eval=SATURATED_T, progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ss.StiffnessWarning)
        auto = simulate(loop.design, loop.network, engine="numba", **kw)
    assert auto.settings["method"] == "MR"
    ref = simulate(loop.design, loop.network, engine="scipy", method="DOP853", rtol=1e-11,
                      **kw)  # fmt: skip
    assert rel_dev(auto, ref) < 1e-4  # measured 8.7e-8 (the default rtol 1e-8)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"engine": "fortran"}, "unknown engine 'fortran'.*'numba', 'scipy', 'jax'"),
        ({"engine": "numba", "method": "BDF"}, "engine 'numba' has methods"),
        ({"engine": "scipy", "method": "RKC"}, "engine 'scipy' has methods.*engine='numba'"),
        ({"method": "Euler"}, "unknown method 'Euler'"),
    ],
)
def test_bad_engine_input(kwargs, match):
    """Each error names the argument and the fix."""
    d = ss.design(ss.example(1).agent)
    with pytest.raises(ValueError, match=match):
        simulate(d, ss.networks.paper_network(1), seed=0, progress=False, **kwargs)


@pytest.mark.skipif(numba_config.NUMBA_NUM_THREADS < 2, reason="Numba sees one core")
@pytest.mark.parametrize(("method", "hubs", "rtol"), [("RK45", "send", 1e-8), ("MR", "send", 1e-8),
                                                      ("RKC", "receive", 1e-6)])  # fmt: skip
@pytest.mark.slow
def test_threads_agree_with_one_thread(method, hubs, rtol):
    d = ss.design(ss.example(1).agent, coupling="partial")
    net = ss.networks.scale_free(2000, m=2, hubs=hubs, seed=4)
    kw = dict(t_final=10.0, seed=1, t_eval=[0.0, 5.0, 10.0], progress=False, engine="numba")
    ref = simulate(d, net, method="RK45" if method == "RKC" else "MR", rtol=1e-11, **kw)
    one = simulate(d, net, method=method, rtol=rtol, **kw)
    two = simulate(d, net, method=method, rtol=rtol, threads=2, **kw)
    assert two.success and two.settings["threads"] == 2 and one.settings["threads"] == 1
    assert two.settings["method"] == method
    # the same accuracy; the error norm is summed in another order, so not bit for bit:
    # a step accepted on one thread may be rejected on two near a saturation kink. The
    # error stays of the same size (measured within 1.3×; band 10×, or the reference's own
    # error 5e6·1e-11) and the step count close (measured within 1 %; band 10 %)
    assert rel_dev(two, ref) < max(10 * rel_dev(one, ref), 5e-5)
    assert abs(two.stats["n_steps"] - one.stats["n_steps"]) <= 0.10 * one.stats["n_steps"]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"threads": 0}, r"`threads` must be a positive integer; got 0"),
        ({"threads": 1.5}, r"`threads` must be a positive integer; got 1.5"),
        ({"threads": True}, r"`threads` must be a positive integer; got True"),
        ({"threads": "2"}, r"`threads` must be a positive integer; got '2'"),
        ({"threads": 10**6}, r"more than the \d+ threads Numba can run.*pass at most"),
        ({"threads": 2, "engine": "scipy"}, r"`threads` applies to the compiled engine.*'scipy'"),
        ({"threads": 2, "method": "DOP853"}, r"`threads` applies to the compiled engine"),
    ],
)
def test_bad_threads(kwargs, match):
    if kwargs.get("threads") == 2 and numba_config.NUMBA_NUM_THREADS < 2:
        pytest.skip("Numba sees one core")
    d = ss.design(ss.example(1).agent)
    with pytest.raises(ValueError, match=match):
        simulate(d, ss.networks.paper_network(1), seed=0, progress=False, **kwargs)


def _kernel_texts(folder):
    return {p: p.read_text() for p in (folder / "kernels").glob("scalesync_kernel_*.py")}


def test_literal_kernel_is_generated_with_constants_and_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("SCALESYNC_CACHE_DIR", str(tmp_path))
    d = ss.design(ss.example(1).agent, coupling_gain=1.25)
    literal = ss.engines.NumbaEngine(values="literal")
    kw = dict(t_final=1.0, seed=0, progress=False, saturation=0.75, method="RK45")
    simulate(d, ss.networks.paper_network(1), engine=literal, **kw)
    simulate(d, ss.networks.paper_network(2), engine=literal, **kw)
    texts = _kernel_texts(tmp_path)
    assert len(texts) == 1  # one kernel for one system and method, whatever the network
    (text,) = texts.values()
    assert "min(max(u0, -(0.75)), (0.75))" in text  # the saturation level is a literal
    assert "(1.25)*" in text  # so is the coupling gain
    assert "PR[" not in text
    # only what the method needs: Dormand-Prince, not the multirate or Chebyshev code
    assert "def stage6(" in text and "def rkc_stage(" not in text and "def chi_f(" not in text
    simulate(d, ss.networks.paper_network(1), engine=literal, **(kw | {"saturation": 0.5}))
    assert len(_kernel_texts(tmp_path)) == 2
    with pytest.raises(ValueError, match="`values` must be one of"):
        ss.engines.NumbaEngine(values="constant")


def test_runtime_kernel_serves_every_gain_of_one_pattern(tmp_path, monkeypatch):
    monkeypatch.setenv("SCALESYNC_CACHE_DIR", str(tmp_path))
    # an agent of its own (no other test loads its kernel into this process)
    A = np.array([[0.0, 1.5, 0.0], [-1.5, 0.0, 0.0], [0.0, 0.0, 0.0]])
    B = np.array([[0.0, 1.0], [1.0, 0.0], [0.0, 1.0]])
    agent = ss.Agent(A, B, np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 0.0]]))
    d1 = ss.design(agent, coupling_gain=1.25)
    d2 = ss.design(agent, coupling_gain=3.0, observer_decay=2.0)
    kw = dict(t_final=1.0, seed=0, progress=False, engine="numba", method="MR")
    simulate(d1, ss.networks.paper_network(1), saturation=0.75, **kw)
    simulate(d2, ss.networks.paper_network(1), saturation=0.5, **kw)
    texts = _kernel_texts(tmp_path)
    assert len(texts) == 1  # one compilation for both designs
    (text,) = texts.values()
    assert "1.25" not in text and "hold[2] = reg[0] * PR[" in text
    assert "def chi_f(" in text and "def rkc_stage(" not in text


@pytest.mark.parametrize("method", ["MR", "RK45"])
@pytest.mark.slow
def test_runtime_and_literal_kernels_agree(method):
    d = ss.design(ss.example(2).agent, coupling="partial", coupling_gain=1.5)
    net = ss.networks.scale_free(30, m=2, seed=3)
    kw = dict(t_final=20.0, seed=5, ic_size=(1.0, 20.0), rtol=1e-8, method=method,
              progress=False)  # fmt: skip
    a = simulate(d, net, engine=ss.engines.NumbaEngine(values="literal"), **kw)
    b = simulate(d, net, engine="numba", **kw)
    # the same arithmetic, with the numbers folded in or loaded: equal to rounding (they
    # were bit for bit equal here). Two compiled code paths may still order an operation
    # differently, which can move one accept/reject decision: steps within 2 %, final
    # states within the global error of rtol 1e-8 on this saturated run (about 1e-5 of
    # the initial entries; bound 1e-4)
    assert abs(a.stats["n_steps"] - b.stats["n_steps"]) <= 0.02 * a.stats["n_steps"]
    assert np.abs(a.x[-1] - b.x[-1]).max() <= 1e-4 * np.abs(a.x[0]).max()


def test_batch_members_match_single_runs():
    d = ss.design(ss.example(1).agent)
    nets = [ss.networks.random_tree(8 + k, extra_edges=2, seed=k) for k in range(6)]
    batch = ss.simulate_batch(d, nets, t_final=300.0, seed=11, until=1e-3, rtol=1e-10)
    assert len(batch) == 6 and batch.status == "synchronized"
    assert batch.sync_error.shape == (6, batch.t.size)
    kids = np.random.SeedSequence(11).spawn(6)
    times = batch.settling_times(1e-3)
    for k, net in enumerate(nets):
        ref = simulate(d, net, t_final=300.0, seed=kids[k], until=1e-3, engine="scipy",
                          rtol=1e-10, progress=False)  # fmt: skip
        np.testing.assert_array_equal(batch.x0[k], ref.x[0])
        assert times[k] == pytest.approx(ref.settling_time(), rel=1e-5)
        assert batch.t_end[k] == pytest.approx(ref.t[-1], rel=1e-5)
        np.testing.assert_allclose(batch.x_final[k], ref.x[-1], atol=1e-3 * np.abs(ref.x[0]).max())
    # without `until` every network runs to the horizon and the records cover it
    full = ss.simulate_batch(d, nets[:2], t_final=50.0, seed=11, t_eval=[0.0, 25.0, 50.0])
    assert full.status == "finished" and np.all(full.t_end == 50.0)
    assert np.all(np.isfinite(full.sync_error)) and np.allclose(full.sync_error[:, 0], 1.0)


def test_batch_with_explicit_initial_conditions():
    """The batch (Dormand-Prince per network) and a single multirate run from the same
    states: two methods, so each lies within its own global error of the truth, about
    K·rtol·E0 with K up to 1e5 on saturated runs; bound 5e6·rtol·E0 as for the reference
    runs. Both batch members see the same network and states, so they agree exactly."""
    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(1)
    single = simulate(d, net, t_final=30.0, seed=5, progress=False, rtol=1e-10)
    init = [(single.x[0], single.xr[0], single.controller[0])] * 2
    batch = ss.simulate_batch(d, [net, net], t_final=30.0, initial=init, rtol=1e-10)
    E0 = np.linalg.norm(single.x[0] - single.xr[0], axis=1).max()
    for k in range(2):
        np.testing.assert_array_equal(batch.x0[k], single.x[0])
        np.testing.assert_allclose(batch.x_final[k], single.x[-1], rtol=0, atol=5e6 * 1e-10 * E0)
    np.testing.assert_array_equal(batch.x_final[0], batch.x_final[1])


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"networks": []}, ValueError, "`networks` is empty"),
        ({"networks": ["net"]}, TypeError, r"`networks\[0\]` must be a scalesync.Network"),
        ({"seed": None}, ValueError, "pass `seed=`"),
        ({"initial": [(np.zeros((3, 2)), np.zeros(2), np.zeros((3, 4)))] * 2}, ValueError,
         "2 triples for 1 networks"),
        ({"initial": [(np.zeros((2, 2)), np.zeros(2), np.zeros((3, 4)))]}, ValueError,
         r"`initial\[0\]`: x0 must have shape \(3, 2\)"),
        ({"t_final": -1.0}, ValueError, "t_final"),
        ({"saturation": 0.0}, ValueError, "`saturation` levels must be finite and > 0"),
    ],
)  # fmt: skip
def test_bad_batch_input(kwargs, error, match):
    d = ss.design(ss.example(1).agent)
    args = {"networks": [ss.networks.paper_network(1)], "seed": 0} | kwargs
    with pytest.raises(error, match=match):
        ss.simulate_batch(d, **args)
    with pytest.raises(TypeError, match=r"`design` must be a scalesync\.Design"):
        ss.simulate_batch("design", [ss.networks.paper_network(1)], seed=0)  # type: ignore[arg-type]


def test_batch_networks_must_not_be_coupled():
    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(1)
    W0 = np.zeros((3, 6))
    options = ss.engines.RunOptions(
        t_final=1.0, method="RK45", rtol=1e-6, atol=1e-9, t_eval=np.array([0.0])
    )
    engine = ss.engines.NumbaEngine()
    kw = dict(options=options)
    with pytest.raises(ValueError, match="block diagonal"):
        engine.run_batch(d, np.ones(1), net.expanded_laplacian(), W0,
                         gstart=np.array([0, 1, 3]), scales=np.ones(2), **kw)  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        engine.run_batch(d, np.ones(1), net.expanded_laplacian(), W0, gstart=np.array([0, 3]),
                         scales=np.ones(1), **kw)  # fmt: skip


@pytest.mark.parametrize(
    ("engine", "method"),
    [("numba", "MR"), ("numba", "EMR"), ("numba", "RK45"), ("numba", "RKC"), ("scipy", "RK45"),
     ("jax", "RK45")],
)  # fmt: skip
def test_one_divergence_rule_for_every_engine(monkeypatch, engine, method):
    """Every engine stops before the first step whose largest entry passes
    DIVERGENCE·(1 + max |initial entry|), with the same message; that step is not taken."""
    if engine == "jax":
        pytest.importorskip("jax")
    from scalesync._simulate import _outcome

    monkeypatch.setattr(_outcome, "DIVERGENCE", 1e-3)
    d = ss.design(ss.example(1).agent)
    sim = simulate(d, ss.networks.paper_network(1), t_final=5.0, seed=1, engine=engine,
                      method=method, progress=False)  # fmt: skip
    assert sim.status == "diverged" and not sim.success
    assert "the state became NaN, infinite or larger than" in sim.message
    assert sim.stats["n_steps"] == 0 and sim.t[-1] == 0.0


@pytest.mark.skipif(numba_config.NUMBA_NUM_THREADS < 2, reason="Numba sees one core")
def test_thread_count_is_restored_even_when_a_run_is_interrupted(monkeypatch):
    """threads=2 holds for one run only: after it, and after a run stopped by Ctrl-C in the
    middle, Numba's thread count is what it was."""
    import numba

    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(2)
    kw = dict(t_final=20.0, seed=0, engine="numba", method="RK45", threads=2)
    numba.set_num_threads(1)
    simulate(d, net, progress=False, **kw)
    assert numba.get_num_threads() == 1

    class Interrupting:
        def update(self, _):
            assert numba.get_num_threads() == 2  # inside the run
            raise KeyboardInterrupt

        def close(self):
            pass

    monkeypatch.setattr(_engine, "time_bar", lambda total: Interrupting())
    with pytest.raises(KeyboardInterrupt):
        simulate(d, net, progress=True, **kw)
    assert numba.get_num_threads() == 1


@pytest.mark.parametrize("method", ["MR", "RK45", "RKC"])
def test_kernel_code_runs_as_python_with_the_same_arithmetic(method):
    """``NumbaEngine(jit=False)`` runs the package's own kernel functions as Python (what a
    debugger and coverage see). The compiled kernel does the same operations in the same
    order, so the steps are the same and the states agree to rounding: within 1e-9 of the
    initial entries (measured: equal bit for bit or within 1e-14), with records on the
    dense output and at every step, and the event."""
    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(1)
    python = ss.engines.NumbaEngine(jit=False)
    runs = (  # saturated, on the dense output; unsaturated, every step, to the event
        {"t_final": 3.0, "t_eval": [0.0, 1.5, 3.0]},
        {"t_final": 20.0, "until": 0.5, "ic_size": (0.01, 0.1)},
    )
    for extra in runs:
        kw = dict(seed=2, method=method, progress=False, **extra)
        slow = simulate(d, net, engine=python, **kw)
        fast = simulate(d, net, engine="numba", **kw)
        assert slow.status == fast.status and slow.stats["n_steps"] == fast.stats["n_steps"]
        np.testing.assert_array_equal(slow.t.size, fast.t.size)
        np.testing.assert_allclose(slow.t, fast.t, rtol=0, atol=1e-12)
        np.testing.assert_allclose(slow.x, fast.x, rtol=0, atol=1e-9 * np.abs(fast.x[0]).max())
    assert fast.status == "synchronized"  # the event was found (about t = 17.5)
    with pytest.raises(TypeError, match="`jit` must be True or False"):
        ss.engines.NumbaEngine(jit="no")


class _Unregistered(ss.engines.Engine):
    name = "mine"

    def run(self, loop, start, options):
        raise AssertionError("not reached")


class _Impostor(ss.engines.Engine):  # an engine of its own that calls itself 'scipy'
    name = "scipy"

    def run(self, loop, start, options):
        raise AssertionError("not reached")


@pytest.mark.parametrize(
    ("engine", "error", "match"),
    [
        (3, TypeError, r"`engine` must be a registered engine's name.*or an instance"),
        (None, TypeError, r"`engine` must be a registered engine's name"),
        (ss.engines.NumbaEngine, TypeError, r"pass an instance: NumbaEngine\(\)"),
        ("Numba", ValueError, r"did you mean 'numba'"),
        (_Unregistered(), ValueError, r"name 'mine', which is not registered.*register"),
        (_Impostor(), ValueError, r"calls itself 'scipy'.*a name of its own"),
    ],
)
def test_bad_engine_objects(engine, error, match):
    d = ss.design(ss.example(1).agent)
    with pytest.raises(error, match=match):
        simulate(d, ss.networks.paper_network(1), seed=0, engine=engine, progress=False)


def test_engine_options_are_recorded_and_threads_steer_the_choice(tmp_path, monkeypatch):
    """The engine's own settings are kept in the result; asking for threads on a tiny loop
    whose kernel is not cached compiles rather than refusing the threads."""
    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(1)
    engine = ss.engines.NumbaEngine(values="literal")
    assert repr(engine) == "NumbaEngine(values='literal', jit=True)"
    sim = simulate(d, net, t_final=1.0, seed=0, engine=engine, progress=False)
    assert sim.settings["engine_options"] == {"values": "literal", "jit": True}
    plain = simulate(d, net, t_final=1.0, seed=0, engine="scipy", progress=False)
    assert plain.settings["engine_options"] == {"kinks": "auto"}
    from scalesync._simulate._choose import choose

    monkeypatch.setenv("SCALESYNC_CACHE_DIR", str(tmp_path))
    # an agent of its own, whose kernel no test compiles
    A = np.array([[0.0, 2.0, 0.0], [-2.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    B = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    agent = ss.Agent(A, B, np.array([[0.0, 1.0, 1.0], [1.0, 0.0, 0.0]]))
    loop = ss.ClosedLoop(ss.design(agent), net)
    assert choose(loop, "auto", "auto", None)[:2] == ("scipy", "DOP853")
    assert choose(loop, "auto", "auto", None, threads=2)[:2] == ("numba", "MR")


@pytest.mark.parametrize(
    ("engine", "method"),
    [("numba", "MR"), ("numba", "EMR"), ("numba", "RK45"), ("numba", "RKC"), ("scipy", "RK45"),
     ("jax", "RK45")],
)  # fmt: skip
def test_records_are_the_t_eval_times_when_the_run_finishes(engine, method):
    """A run that reaches t_final records at t_eval and nowhere else."""
    if engine == "jax":
        pytest.importorskip("jax")
    d = ss.design(ss.example(1).agent)
    sim = simulate(d, ss.networks.paper_network(1), t_final=5.0, seed=1, engine=engine,
                      method=method, t_eval=[0.0, 1.0, 2.0], progress=False)  # fmt: skip
    assert sim.status == "finished"
    np.testing.assert_array_equal(sim.t, [0.0, 1.0, 2.0])


def test_the_first_of_several_crossings_in_one_step_is_the_event():
    """With the multirate method one global step can hold several dips of the error
    below `until` (here one step spans about 1.7 time units around t = 117). The step is
    sampled at eighths before the bracket is set, so the event is the first crossing: it
    agrees with a tight reference to 1e-4 (measured 2e-6; the later crossing lies 0.75
    later, 6e-3)."""
    d = ss.design(ss.example(1).agent)
    net = ss.networks.paper_network(1)
    kw = dict(t_final=400.0, seed=2, until=0.01, progress=False)
    ref = simulate(d, net, engine="scipy", method="DOP853", rtol=1e-10, **kw)
    mr = simulate(d, net, engine="numba", method="MR", **kw)
    assert ref.status == mr.status == "synchronized"
    assert mr.t[-1] == pytest.approx(ref.t[-1], rel=1e-4)
