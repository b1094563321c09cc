"""Every agent class on random models: classified, designed, checked and synchronized.

The models have the class's block structure with random sizes and frequencies, generic
B and C, and are hidden by a random similarity transform (see ``conftest.random_model``).
Hypothesis draws the seeds, deterministically (the ``scalesync`` profile).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import scalesync as ss
from conftest import random_model

KINDS = ["neutrally_stable", "double_integrator", "mixed"]


@pytest.mark.parametrize("kind", KINDS)
@given(seed=st.integers(0, 2**31 - 1), cond=st.sampled_from([1.0, 3.0, 10.0]))
@settings(max_examples=25)
def test_random_models_are_classified_and_designed(kind, seed, cond):
    """Each random model is in its class (a mixed model without double-integrator pairs is
    also neutrally stable, a double integrator also mixed), and both couplings design the
    class's protocol with every condition passing."""
    A, B, C = random_model(kind, seed, cond=cond)
    report = ss.classify(A, B, C)
    assert kind in report.classes, report.summary()
    for coupling, out in (("full", None), ("partial", C)):
        d = ss.design(ss.Agent(A, B, out), coupling=coupling, kind=kind)
        assert d.protocol.kind == kind
        assert all(c.passed for c in d.checks)
        # the linear-regime agent loop is Hurwitz (neutral agents: closed left half plane
        # with only the loop's controllable part pushed inside)
        assert np.all(d.linear_loop_eigenvalues.real < 0), d.summary()
        if coupling == "partial":
            assert np.all(d.observer_eigenvalues.real < 0)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("coupling", ["full", "partial"])
@given(seed=st.integers(0, 2**31 - 1))
@settings(max_examples=8)
def test_random_models_synchronize(kind, coupling, seed):
    """The designed protocol synchronizes a random 6-agent tree from initial entries of
    size 0.1-0.5. The relative error must fall to 1e-3; SciPy's RK45 at rtol 1e-6 resolves
    that level with a margin of 10³. (From larger entries, deep in saturation, some mixed
    models settle far more slowly than a unit test can wait: see docs/design.md.)"""
    A, B, C = random_model(kind, seed, cond=10.0)
    agent = ss.Agent(A, B, None if coupling == "full" else C)
    d = ss.design(agent, coupling=coupling, kind=kind)
    net = ss.networks.random_tree(6, extra_edges=3, seed=seed % 1000)
    sim = ss.simulate(
        d, net, t_final=3000.0, until=1e-3, seed=seed, ic_size=(0.1, 0.5),
        engine="scipy", method="auto", progress=False, error_estimate=False,
    )  # fmt: skip
    assert sim.status == "synchronized", (sim.message, d.summary())
    assert sim.sync_error(relative=True)[-1] <= 1e-3 * (1 + 1e-6)
