"""Design of all six protocols: the defining conditions, the paper's gains, quality, errors."""

import numpy as np
import pytest

import scalesync as ss
from conftest import ALL_PROTOCOLS, MODELS, agent_for, hide


@pytest.mark.parametrize(("number", "kind", "coupling"), ALL_PROTOCOLS)
def test_design_picks_the_protocol_and_every_check_passes(designs, number, kind, coupling):
    d = designs[number]
    assert d.protocol.number == number and d.protocol.kind == kind
    assert d.coupling == coupling
    assert d.checks and all(c.passed for c in d.checks)
    assert d.linear_decay_rate > 0
    assert (d.gains.F is not None) == (coupling == "partial")


@pytest.mark.parametrize("coupling", ["full", "partial"])
def test_neutral_P_solves_the_lyapunov_inequality(designs, coupling):
    d = designs[1 if coupling == "full" else 2]
    A, P = d.agent.A, d.gains.P
    np.testing.assert_allclose(P, P.T, atol=1e-14)
    assert np.linalg.eigvalsh(P).min() > 1e-3
    lyap = P @ A + A.T @ P
    assert np.linalg.eigvalsh(lyap).max() < 1e-12
    # normalisation: the feedback -ρBᵀP has gain ρ
    assert np.linalg.norm(d.agent.B.T @ P, 2) == pytest.approx(1.0)
    np.testing.assert_allclose(d.feedback, -d.agent.B.T @ P)


def test_neutral_P_with_defective_stable_modes_is_exact_on_the_oscillator():
    # A = blockdiag(oscillator, Jordan block at -1): on the oscillator PA + AᵀP must vanish.
    d = ss.design(agent_for("neutrally_stable", "full"))
    A, P = d.agent.A, d.gains.P
    lyap = P @ A + A.T @ P
    x = np.array([1.0, 0.0, 0.0, 0.0])
    # the oscillator subspace is invariant and PA + AᵀP ≤ 0 is zero on it (conservative)
    assert abs(x @ lyap @ x) < 1e-12


@pytest.mark.parametrize("seed", [0, 1])
def test_neutral_design_of_a_disguised_model(seed):
    A, B, C = MODELS["neutrally_stable"]
    agent = ss.Agent(*hide(A, B, C, cond=100.0, seed=seed))
    d = ss.design(agent)
    lyap = d.gains.P @ agent.A + agent.A.T @ d.gains.P
    assert np.linalg.eigvalsh(lyap).max() <= 1e-8 * np.linalg.norm(d.gains.P, 2) * np.linalg.norm(
        agent.A, 2
    )
    assert d.linear_decay_rate > 0


def test_double_integrator_default_is_critically_damped(designs):
    d = designs[4]
    np.testing.assert_allclose(d.gains.K, [[-1.0, -2.0]])
    np.testing.assert_allclose(np.poly(d.linear_loop_eigenvalues).real, [1, 2, 1], atol=1e-10)


def test_disguised_double_integrator_gets_the_same_loop():
    A, B, C = MODELS["double_integrator"]
    agent = ss.Agent(*hide(A, B, C, cond=30.0, seed=5))
    d = ss.design(agent)
    G = d.gains.Gamma_x
    np.testing.assert_allclose(G @ agent.A @ np.linalg.inv(G), [[0, 1], [0, 0]], atol=1e-10)
    np.testing.assert_allclose(G @ agent.B, [[0], [1]], atol=1e-10)
    # a defective double eigenvalue moves by about sqrt(δ) under a rounding δ; its sum and
    # product (the characteristic polynomial) move by δ only
    np.testing.assert_allclose(np.poly(d.linear_loop_eigenvalues).real, [1, 2, 1], atol=1e-8)


def _mixed_conditions(d):
    """Residual of (cond1) and largest eigenvalue of sym(K B̃), recomputed here."""
    G, K, P_d = d.gains.Gamma_x, d.gains.K, d.gains.P_d
    At = G @ d.agent.A @ np.linalg.inv(G)
    Bt = G @ d.agent.B
    n, q = At.shape[0], P_d.shape[0]
    m = d.agent.m
    Lam = np.zeros((n, n))
    Lam[q : 2 * q, q : 2 * q] = P_d
    Lam[q + m :, q + m :] = np.eye(n - q - m)
    cond1 = K @ At + Bt.T @ Lam
    KB = K @ Bt
    return np.abs(cond1).max(), np.linalg.eigvalsh(KB + KB.T).max(), At, q


@pytest.mark.parametrize("number", [5, 6])
def test_mixed_gains_satisfy_both_conditions(designs, number):
    d = designs[number]
    res1, top2, At, q = _mixed_conditions(d)
    assert res1 < 1e-9 and top2 < 0
    assert np.linalg.eigvalsh(d.gains.P_d).min() > 0
    # Γ_x brings A to blockdiag(A_S, A_F, A_ω) with A_ω skew
    m = d.agent.m
    np.testing.assert_allclose(At[:q, q : 2 * q], np.eye(q), atol=1e-10)
    Aw = At[q + m :, q + m :]
    np.testing.assert_allclose(Aw + Aw.T, 0.0, atol=1e-10)


def test_paper_example_1_gains_reproduce():
    ex = ss.example(1)
    d = ex.design()
    assert d.protocol.number == 4 and all(c.passed for c in d.checks)
    np.testing.assert_allclose(ex.agent.A - d.gains.F @ ex.agent.C, [[-1, 1], [-2, 0]])
    np.testing.assert_allclose(d.gains.P_d, [[10.0]])
    np.testing.assert_allclose(np.sort_complex(d.linear_loop_eigenvalues), [-1 - 3j, -1 + 3j])
    # A - FC = [[-1, 1], [-2, 0]]: s² + s + 2, eigenvalues -0.5 ± 1.32j
    np.testing.assert_allclose(
        np.sort_complex(d.observer_eigenvalues), [-0.5 - 1.3229j, -0.5 + 1.3229j], atol=1e-4
    )


def test_paper_example_2_gains_reproduce():
    ex = ss.example(2)
    d = ex.design()
    assert d.protocol.number == 6 and all(c.passed for c in d.checks)
    res1, _, _, q = _mixed_conditions(d)
    assert q == 2 and res1 < 1e-14
    KB = d.gains.K @ ex.agent.B
    np.testing.assert_allclose(
        np.sort(np.linalg.eigvalsh(KB + KB.T)), [-286.7, -17.8, -5.4], atol=0.1
    )
    assert d.linear_decay_rate == pytest.approx(0.187, abs=1e-3)
    assert np.abs(d.linear_loop_eigenvalues).max() == pytest.approx(143, abs=1)
    obs = np.sort(d.observer_eigenvalues.real)
    np.testing.assert_allclose(obs, -np.arange(7, 0, -1), atol=0.03)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_default_mixed_design_beats_the_paper_on_disguised_example_2(seed):
    ex = ss.example(2)
    agent = ss.Agent(*hide(ex.agent.A, ex.agent.B, ex.agent.C, cond=100.0, seed=seed))
    d = ss.design(agent)
    assert d.linear_decay_rate >= 0.187
    res1, top2, _, _ = _mixed_conditions(d)
    assert res1 < 1e-8 * np.linalg.norm(d.gains.K) * np.linalg.norm(agent.A) and top2 < 0
    # and it is less stiff than the paper's loop (fastest eigenvalue ≈ 143)
    assert np.abs(d.linear_loop_eigenvalues).max() < 143


def test_naive_family_member_is_much_slower():
    from scalesync._design._mixed import gains_from_family
    from scalesync._design._structure import mixed_form

    ex = ss.example(2)
    agent = ss.Agent(*hide(ex.agent.A, ex.agent.B, ex.agent.C, cond=100.0, seed=0))
    form = mixed_form(agent.A, agent.B, rtol=1e-9)
    K = gains_from_family(form, np.eye(2), np.eye(3), np.zeros((3, 3)))
    naive = -np.linalg.eigvals(agent.A + agent.B @ K @ form.Gamma_x).real.max()
    assert naive < 0.1 < ss.design(agent).linear_decay_rate


def test_design_is_deterministic():
    ex = ss.example(2)
    agent = ss.Agent(*hide(ex.agent.A, ex.agent.B, ex.agent.C, cond=10.0, seed=3))
    np.testing.assert_array_equal(ss.design(agent).gains.K, ss.design(agent).gains.K)


@pytest.mark.parametrize("number", [2, 4, 6])
def test_observer_is_exactly_as_fast_as_asked(designs, number):
    d = designs[number]
    ev = d.observer_eigenvalues
    assert ev.real.max() <= -0.5 + 1e-6
    # no faster than needed: the Riccati gain stays within a few times the requested rate
    assert np.abs(ev).max() < 5.0


def test_observer_decay_option():
    agent = ss.example(1).agent
    d = ss.design(agent, observer_decay=2.0)
    # a double eigenvalue at -4, compared through the characteristic polynomial (see
    # above); the least-effort Riccati gain reaches it to 3e-7 in the coefficients
    # (measured), bound 1e-5
    np.testing.assert_allclose(np.poly(d.observer_eigenvalues).real, [1, 8, 16], atol=1e-5)


def test_rho_scales_the_feedback():
    agent = ss.example(1).agent
    d1, d3 = ss.design(agent, rho=1.0), ss.design(agent, rho=3.0)
    np.testing.assert_allclose(d3.feedback, 3.0 * d1.feedback)
    np.testing.assert_allclose(d3.gains.K, d1.gains.K)


@pytest.mark.parametrize("rho", [0.0, -1.0, float("nan"), float("inf"), "x"])
def test_rho_must_be_positive(rho):
    with pytest.raises(ValueError, match=r"`rho` must be"):
        ss.design(ss.example(1).agent, rho=rho)


def test_full_state_needs_identity_C():
    with pytest.raises(ValueError, match=r"full-state coupling needs C = I"):
        ss.design(ss.example(1).agent, coupling="full")
    with pytest.raises(ValueError, match=r"`coupling` must be one of"):
        ss.design(ss.example(1).agent, coupling="half")


def test_supplied_gains_are_checked():
    agent = ss.example(1).agent
    with pytest.raises(
        ss.GainError,
        match=r"K2_negative_definite: largest eigenvalue of \(K2 \+ K2ᵀ\)/2 is 1\.000e\+00",
    ):
        ss.design(agent, K=[[-1.0, 1.0]])
    with pytest.raises(ss.GainError, match=r"K1_negative_definite"):
        ss.design(agent, K=[[2.0, -1.0]])
    with pytest.raises(ss.GainError, match=r"A - F C has spectral abscissa 0"):
        ss.design(agent, F=[[0.0], [0.0]])
    with pytest.raises(ss.GainError, match=r"`P` is not a gain of Protocol 4"):
        ss.design(agent, P=np.eye(2))
    with pytest.raises(ss.DimensionError, match=r"`K` must have shape \(1, 2\)"):
        ss.design(agent, K=[[-1.0, -2.0, 0.0]])
    with pytest.raises(ss.GainError, match=r"`Gamma_x` must be non-singular"):
        ss.design(agent, Gamma_x=np.zeros((2, 2)))


def test_supplied_P_is_checked():
    agent = agent_for("neutrally_stable", "full")
    with pytest.raises(ss.GainError, match=r"P_positive_definite: smallest eigenvalue of P is -1"):
        ss.design(agent, P=-np.eye(4))
    with pytest.raises(
        ss.GainError, match=r"lyapunov_inequality: .* \(must be <= 0; exceeds by 1\.000e\+00\)"
    ):
        ss.design(agent, P=np.diag([1.0, 2.0, 1.0, 1.0]))
    with pytest.raises(ss.GainError, match=r"P_symmetric"):
        ss.design(agent, P=np.eye(4) + np.triu(np.ones((4, 4)), 1))


def test_supplied_mixed_gains_are_checked():
    ex = ss.example(2)
    bad = ex.gains["K"].copy()
    bad[:, 0] = 0.0  # K_S1 no longer equals -B_S2ᵀ P_d
    with pytest.raises(ss.GainError, match=r"cond1: max \|K Ã \+ B̃ᵀ Λ\| = "):
        ss.design(ex.agent, K=bad, Gamma_x=np.eye(7), P_d=np.eye(2))
    with pytest.raises(ss.GainError, match=r"P_d_positive_definite"):
        ss.design(ex.agent, K=ex.gains["K"], Gamma_x=np.eye(7), P_d=-np.eye(2))
    with pytest.raises(ss.DimensionError, match=r"`P_d` must have shape \(2, 2\)"):
        ss.design(ex.agent, K=ex.gains["K"], Gamma_x=np.eye(7), P_d=np.eye(3))
    with pytest.raises(ss.GainError, match=r"`P_d` was given without `K`"):
        ss.design(ex.agent, P_d=np.eye(2))
    weak = ex.gains["K"].copy()
    weak[:, 4] = 0.0  # K_F = 0 keeps (cond1) but breaks (cond2)
    with pytest.raises(ss.GainError, match=r"cond2_negative_definite: .* \(must be < 0\)"):
        ss.design(ex.agent, K=weak, Gamma_x=np.eye(7), P_d=np.eye(2))


def test_mixed_K_without_gamma_needs_normal_form():
    ex = ss.example(2)
    d = ss.design(ex.agent, K=ex.gains["K"])  # A is in the block form: Γ_x = I
    np.testing.assert_allclose(d.gains.Gamma_x, np.eye(7))
    np.testing.assert_allclose(d.gains.P_d, np.eye(2), atol=1e-12)
    hidden = ss.Agent(*hide(ex.agent.A, ex.agent.B, ex.agent.C, cond=10.0, seed=0))
    with pytest.raises(ss.GainError, match=r"pass the `Gamma_x` your K refers to"):
        ss.design(hidden, K=ex.gains["K"])


def test_kind_override():
    agent = ss.example(1).agent
    d = ss.design(agent, kind="mixed")
    assert d.protocol.number == 6 and all(c.passed for c in d.checks)
    with pytest.raises(ss.AssumptionError, match="not in class 'neutrally_stable'"):
        ss.design(agent, kind="neutrally_stable")


def test_design_rejects_non_agents():
    with pytest.raises(TypeError, match=r"must be a scalesync\.Agent"):
        ss.design(np.eye(2))  # type: ignore[arg-type]


def test_gains_are_frozen_and_named():
    d = ss.example(1).design()
    assert set(d.gains.as_dict()) == {"K", "Gamma_x", "P_d", "F"}
    with pytest.raises(ValueError, match="read-only"):
        d.gains.K[0, 0] = 1.0
    with pytest.raises(KeyError, match="'P' is not part of this protocol"):
        d.gains["P"]
    assert "Protocol 4" in d.summary()


def test_coupling_gain_is_validated_and_kept():
    agent = ss.example(1).agent
    d = ss.design(agent, coupling_gain=3.0)
    assert d.coupling_gain == 3.0 and "coupling gain c = 3" in d.summary()
    np.testing.assert_allclose(d.controller().D_c[2:, :2], -3.0 * np.eye(2))
    with pytest.raises(ValueError, match=r"`coupling_gain` must be a finite number > 0"):
        ss.design(agent, coupling_gain=0.0)


@pytest.mark.parametrize("coupling", ["full", "partial"])
def test_neutral_agent_with_an_integrator_beside_oscillators(coupling):
    """Two oscillators and an integrator mode: the eigenspace weight of the zero
    eigenvalue has the right length (it once had the wrong one and NumPy refused to
    stack it), and every condition of Protocols 1-2 holds."""
    from scipy import linalg

    rng = np.random.default_rng(7)
    A = linalg.block_diag([[0, 2.42], [-2.42, 0]], [[0, 0.815], [-0.815, 0]], [[0]])
    B = rng.standard_normal((5, 2))
    C = rng.standard_normal((3, 5))
    d = ss.design(ss.Agent(A, B, None if coupling == "full" else C), coupling=coupling)
    assert d.protocol.kind == "neutrally_stable" and all(c.passed for c in d.checks)
    P = d.gains.P
    lyap = P @ A + A.T @ P
    assert np.linalg.eigvalsh(lyap).max() <= 1e-10 * np.linalg.norm(P)
