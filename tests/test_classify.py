"""Classification: the paper's classes, invariance under disguise, and exact failure reasons."""

import numpy as np
import pytest

import scalesync as ss
from conftest import MODELS, double_integrator_model, hide, neutral_model


def test_paper_examples_are_in_their_classes():
    assert ss.example(1).agent.kind == "double_integrator"
    assert ss.example(2).agent.kind == "mixed"
    report = ss.example(1).agent.report
    assert report.classes == ("double_integrator", "mixed")


def test_neutral_model_and_single_integrator():
    A, B, C = neutral_model()
    assert ss.classify(A, B, C).kind == "neutrally_stable"
    # A single integrator is neutrally stable (0 is semisimple) and also Assumption 2 (q=0).
    report = ss.classify([[0.0]], [[1.0]])
    assert report.classes == ("neutrally_stable", "mixed")


@pytest.mark.parametrize("kind", sorted(MODELS))
@pytest.mark.parametrize("cond", [1.0, 10.0, 1e2, 1e3])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_classes_survive_similarity_transforms(kind, cond, seed):
    A, B, C = MODELS[kind]
    Ah, Bh, Ch = hide(A, B, C, cond=cond, seed=seed)
    assert ss.classify(Ah, Bh, Ch).kind == kind


def test_double_integrator_with_two_inputs_disguised():
    A, B, C = double_integrator_model(2)
    Ah, Bh, Ch = hide(A, B, C, cond=50.0, seed=4)
    assert ss.Agent(Ah, Bh, Ch).kind == "double_integrator"


def _failure(report, kind, name):
    return next(c for c in report.checks[kind] if c.name == name)


def test_unstable_model_names_the_eigenvalue():
    A = [[0.5, 0.0], [0.0, -1.0]]
    with pytest.raises(ss.AssumptionError, match=r"positive real part: 0\.5"):
        ss.Agent(A, [[1.0], [1.0]])


def test_defective_imaginary_eigenvalue_is_not_neutral():
    report = ss.classify([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]])
    check = _failure(report, "neutrally_stable", "imaginary_axis_semisimple")
    assert not check.passed and check.eigenvalues == (0j,)
    assert "Jordan block" in check.detail


def test_uncontrollable_pair():
    A = np.diag([0.0, -1.0])
    B = [[1.0], [0.0]]
    with pytest.raises(
        ss.AssumptionError, match=r"controllable fails \(PBH test\) at eigenvalue -1"
    ):
        ss.Agent(A, B)


def test_unobservable_pair():
    A = [[0.0, 1.0], [-1.0, 0.0]]
    B = [[0.0], [1.0]]
    C = [[0.0, 0.0]]
    with pytest.raises(ss.AssumptionError, match=r"observable fails"):
        ss.Agent(A, B, C)


def test_triple_integrator_is_in_no_class():
    A = np.diag([1.0, 1.0], k=1)
    B = [[0.0], [0.0], [1.0]]
    report = ss.classify(A, B, [[1.0, 0.0, 0.0]])
    assert report.kind is None
    assert not _failure(report, "mixed", "zero_jordan_blocks_at_most_2").passed
    assert not _failure(report, "double_integrator", "n_equals_2m").passed
    with pytest.raises(ss.AssumptionError, match=r"Jordan block of size 3 or more"):
        report.require()


def test_repeated_oscillator_fails_assumption_2_not_1():
    # Two oscillators at the same frequency: semisimple (Assumption 1) but not simple.
    W = np.array([[0.0, 1.0], [-1.0, 0.0]])
    A = np.block([[W, np.zeros((2, 2))], [np.zeros((2, 2)), W]])
    B = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
    report = ss.classify(A, B)
    assert report.kind == "neutrally_stable"
    check = _failure(report, "mixed", "other_eigenvalues_simple_imaginary")
    assert not check.passed and "repeated" in check.detail


def test_geometric_multiplicity_must_equal_inputs():
    # A = 0 (2x2) with one input: dim ker A = 2 but m = 1.
    report = ss.classify(np.zeros((2, 2)), [[1.0], [1.0]])
    assert not _failure(report, "mixed", "zero_geometric_multiplicity").passed


def test_stable_mode_excluded_by_assumption_2():
    A = np.diag([0.0, -1.0])
    B = np.eye(2)
    report = ss.classify(A, B)
    assert report.kind == "neutrally_stable"
    check = _failure(report, "mixed", "other_eigenvalues_simple_imaginary")
    assert not check.passed and check.eigenvalues == (-1 + 0j,)


def test_ambiguous_rank_is_refused():
    # A controllability margin right at the rank threshold is ambiguous, not "controllable".
    eps = 3e-9
    A = np.diag([0.0, -1.0])
    B = [[1.0], [eps]]
    report = ss.classify(A, B)
    check = _failure(report, "neutrally_stable", "controllable")
    assert not check.passed and "ambiguous" in check.detail


def test_summary_lists_every_check():
    text = ss.example(2).agent.report.summary()
    assert "mixed holds" in text and "[FAIL] n_equals_2m" in text


def test_require_unknown_kind():
    with pytest.raises(ValueError, match="unknown agent class"):
        ss.example(1).agent.report.require("triple")
    with pytest.raises(ss.AssumptionError, match="not in class 'neutrally_stable'"):
        ss.example(1).agent.report.require("neutrally_stable")


def test_tolerances_are_validated():
    with pytest.raises(ValueError, match="tolerance `rank` must lie in"):
        ss.Tolerances(rank=0.0)


def test_eigenvalue_next_to_zero_is_ambiguous_not_mixed():
    """An unstable eigenvalue at +1e-6 sits inside the cluster tolerance of zero (1e-5)
    and within a factor 10 of the imaginary-axis threshold (1e-7): every class that looks
    at it fails as ambiguous, with the numbers, and design names the reason."""
    A = [[0.0, 1.0], [0.0, 1e-6]]
    report = ss.classify(A, [[0.0], [1.0]], [[1.0, 0.0]])
    assert report.kind is None and report.classes == ()
    mixed = _failure(report, "mixed", "zero_algebraic_multiplicity")
    assert not mixed.passed and "numerically ambiguous" in mixed.detail
    assert "1e-06" in mixed.detail and "count 1 zero eigenvalue" in mixed.detail
    lhp = _failure(report, "neutrally_stable", "closed_left_half_plane")
    assert not lhp.passed and "numerically ambiguous" in lhp.detail
    with pytest.raises(ss.AssumptionError, match=r"mixed: .*numerically ambiguous"):
        ss.Agent(A, [[0.0], [1.0]], [[1.0, 0.0]])


@pytest.mark.parametrize("eps", [1e-3, 1e-10])
def test_eigenvalues_clear_of_the_band_are_decided(eps):
    """Outside the band the decision is made: +1e-3 is unstable (not mixed), and +1e-10 is
    far below every threshold, so the model is a double integrator up to rounding."""
    A = [[0.0, 1.0], [0.0, eps]]
    report = ss.classify(A, [[0.0], [1.0]], [[1.0, 0.0]])
    if eps > 1e-5:
        assert report.kind is None
        assert (
            "positive real part"
            in _failure(report, "neutrally_stable", "closed_left_half_plane").detail
        )
    else:
        assert "mixed" in report.classes


def test_ambiguous_rank_says_so_in_the_mixed_checks():
    """A second singular value of A right at the rank threshold (1e-9): the geometric
    multiplicity check fails and says it is ambiguous."""
    A = np.diag([0.0, 2e-9, 0.0, 0.0])
    A[2, 3] = 1.0
    report = ss.classify(A, np.eye(4)[:, :2] + 0.1, np.eye(4))
    check = _failure(report, "mixed", "zero_geometric_multiplicity")
    assert not check.passed and check.detail.startswith("numerically ambiguous")
