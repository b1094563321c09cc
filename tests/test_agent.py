"""Agent validation: every malformed input is refused with a message naming it."""

import numpy as np
import pytest

import scalesync as ss

A2 = [[0.0, 1.0], [0.0, 0.0]]
B2 = [[0.0], [1.0]]
C2 = [[1.0, 0.0]]


def test_agent_holds_read_only_copies():
    A = np.array(A2)
    agent = ss.Agent(A, B2, C2)
    A[0, 1] = 5.0
    assert agent.A[0, 1] == 1.0
    with pytest.raises(ValueError, match="read-only"):
        agent.A[0, 0] = 1.0
    with pytest.raises(AttributeError):
        agent.A = np.eye(2)  # type: ignore[misc]


def test_C_omitted_means_full_state():
    agent = ss.Agent(A2, B2)
    assert agent.full_state and agent.p == 2
    assert not ss.Agent(A2, B2, C2).full_state


@pytest.mark.parametrize(
    ("A", "B", "C", "error", "match"),
    [
        ([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], B2, None, ss.DimensionError, r"`A` must be square"),
        (A2, [[0.0], [1.0], [2.0]], None, ss.DimensionError, r"`B` must have n=2 rows"),
        (A2, B2, [[1.0, 0.0, 0.0]], ss.DimensionError, r"`C` must have n=2 columns"),
        (A2, [0.0, 1.0], None, ss.DimensionError, r"`B` must be a 2-D array"),
        ([[np.nan, 1.0], [0.0, 0.0]], B2, None, ValueError, r"`A` has a non-finite entry"),
        ([[np.inf, 1.0], [0.0, 0.0]], B2, None, ValueError, r"`A` has a non-finite entry"),
        (A2, [[0.0], [1j]], None, ValueError, r"`B` has complex entries"),
        (A2, [["a"], ["b"]], None, ValueError, r"`B` must be numeric"),
        (A2, B2, np.zeros((0, 2)), ss.DimensionError, r"`C` is empty"),
    ],
)
def test_bad_shapes_and_values(A, B, C, error, match):
    with pytest.raises(error, match=match):
        ss.Agent(A, B, C)


def test_dimension_error_is_a_value_error():
    assert issubclass(ss.DimensionError, ValueError)
    assert issubclass(ss.AssumptionError, ss.ScalesyncError)


def test_real_valued_complex_dtype_is_accepted():
    agent = ss.Agent(np.array(A2, dtype=complex), B2, C2)
    assert agent.A.dtype == np.float64
