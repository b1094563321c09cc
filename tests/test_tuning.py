"""The tuner: inside the family, reproducible, and no worse than where it starts."""

import math

import numpy as np
import pytest

import scalesync as ss
from scalesync._tuning import settling_times

TRAIN = [ss.networks.paper_network(1), ss.networks.forest(6, n_roots=2, extra_edges=2, seed=0)]


@pytest.fixture(scope="module")
def tuned():
    return ss.tune(
        ss.example(1).agent,
        evaluations=6,
        training=TRAIN,
        magnitudes=(10.0,),
        t_cap=2e4,
        progress=False,
    )


def test_tuned_design_is_in_the_family_and_no_slower(tuned):
    assert tuned.protocol.number == 4 and all(c.passed for c in tuned.checks)
    info = tuned.tuning
    assert info.evaluations == 6 and len(info.history) == 6
    assert info.objective_value <= 1.0 and all(s >= 1.0 for s in info.speedup.values())
    assert set(info.value) == {10.0}
    assert set(info.parameters) == {"a", "b", "coupling_gain", "observer_decay"}
    assert info.start == {"a": 1.0, "b": 2.0, "coupling_gain": 1.0, "observer_decay": 0.5}
    assert info.training_networks == tuple(n.name for n in TRAIN)
    K = tuned.gains.K
    np.testing.assert_allclose(K, [[-info.parameters["a"], -info.parameters["b"]]])
    assert tuned.coupling_gain == pytest.approx(info.parameters["coupling_gain"])
    assert -tuned.observer_eigenvalues.real.max() >= info.parameters["observer_decay"] - 1e-6


def test_objective_is_the_worst_ratio_of_geometric_mean_settling_times(tuned):
    info = tuned.tuning
    times = settling_times(tuned, TRAIN, (10.0,), seed=0, tol=1e-3, t_cap=2e4, rtol=1e-4)
    assert math.exp(np.mean(np.log(times))) == pytest.approx(info.value[10.0], rel=1e-9)
    base = ss.design(ss.example(1).agent)
    start = settling_times(base, TRAIN, (10.0,), seed=0, tol=1e-3, t_cap=2e4, rtol=1e-4)
    assert math.exp(np.mean(np.log(start))) == pytest.approx(info.baseline[10.0], rel=1e-9)
    assert info.objective_value == pytest.approx(info.value[10.0] / info.baseline[10.0])


def test_tuning_is_reproducible(tuned):
    again = ss.tune(
        ss.example(1).agent,
        evaluations=6,
        training=TRAIN,
        magnitudes=(10.0,),
        t_cap=2e4,
        progress=False,
    )
    assert again.tuning.parameters == tuned.tuning.parameters


def test_mixed_and_neutral_classes_tune_rho():
    d = ss.tune(
        ss.example(2).agent,
        evaluations=2,
        training=TRAIN[:1],
        magnitudes=(1.0,),
        t_cap=2e3,
        progress=False,
    )
    assert set(d.tuning.parameters) == {"r", "p", "rho", "coupling_gain", "observer_decay"}
    assert all(c.passed for c in d.checks)
    # the start (r = p = ρ = c = 1) reproduces the default design's K exactly
    from scalesync._tuning import _candidate, _start

    base = ss.design(ss.example(2).agent)
    again = _candidate(base, _start(base))
    np.testing.assert_allclose(again.gains.K, base.gains.K, atol=1e-10)
    neutral = ss.Agent([[0.0, 1.0], [-1.0, 0.0]], [[0.0], [1.0]])  # full-state oscillator
    d = ss.tune(
        neutral, evaluations=2, training=TRAIN[:1], magnitudes=(1.0,), t_cap=2e3, progress=False
    )
    assert d.protocol.number == 1 and set(d.tuning.parameters) == {"rho", "coupling_gain"}


def test_design_tune_option_is_validated():
    agent = ss.example(1).agent
    with pytest.raises(ValueError, match=r"`tune` must be 'fast' or None"):
        ss.design(agent, tune="slow")
    with pytest.raises(ValueError, match=r"chooses the gains itself; do not pass \['K'\]"):
        ss.design(agent, tune="fast", K=[[-1.0, -2.0]])
    with pytest.raises(ValueError, match=r"do not pass \['rho'\]"):
        ss.design(agent, tune="fast", rho=2.0)
