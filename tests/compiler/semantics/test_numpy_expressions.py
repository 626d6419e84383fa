"""The NumPy expression algebra's fast forms equal the plain NumPy they replace bit for bit:
the angle wrap (one addition or subtraction of 2 pi instead of fmod) and the sum of
squares (in place instead of sum() of new arrays)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from stlmission.compiler.semantics.expressions import NUMPY, wrap

TURN = 2 * np.pi


def wrap_by_mod(angle: np.ndarray) -> np.ndarray:
    """The previous definition: mod(angle + pi, 2 pi) - pi."""
    return np.mod(angle + np.pi, TURN) - np.pi


# the bounds of the fast range, their neighbours, and the points where the mod wraps
EDGES = np.array([-np.pi, np.pi, -3 * np.pi, 3 * np.pi, -2 * np.pi, 2 * np.pi, 0.0, -0.0,
                  -3 * np.pi + 1e-15, 3 * np.pi - 1e-15, np.nextafter(-np.pi, 0),
                  np.nextafter(np.pi, 0), np.nextafter(-3 * np.pi, -4), np.nextafter(
                      3 * np.pi, 4), -TURN - np.pi, TURN + np.pi, np.nextafter(TURN - np.pi, 0)])


@settings(max_examples=200, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 4), st.integers(1, 30)),
              elements=st.one_of(st.floats(-4 * np.pi, 4 * np.pi),
                                 st.sampled_from(EDGES.tolist()),
                                 st.floats(-1e6, 1e6))))
def test_wrap_equals_the_mod_bit_for_bit(angle):
    np.testing.assert_array_equal(wrap(angle), wrap_by_mod(angle))


def test_wrap_of_angle_differences_on_the_wrap_points():
    difference = EDGES[:, None] - np.array([[-np.pi, 0.0, np.pi]])
    np.testing.assert_array_equal(wrap(difference), wrap_by_mod(difference))
    assert wrap(np.array([3 * np.pi / 2]))[0] == wrap_by_mod(np.array([3 * np.pi / 2]))[0]


def test_wrap_passes_nan_and_inf_through_the_mod():
    angle = np.array([[0.5, np.nan, np.inf, -np.inf]])
    with np.errstate(invalid="ignore"):
        np.testing.assert_array_equal(wrap(angle), wrap_by_mod(angle))


def test_wrap_does_not_write_into_its_argument():
    angle = np.array([[3.0, -3.0, 6.0]])
    before = angle.copy()
    wrap(angle)
    np.testing.assert_array_equal(angle, before)


@settings(max_examples=100, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 3), st.integers(1, 4), st.integers(1, 20)),
              elements=st.floats(-1e3, 1e3)))
def test_sum_of_squares_equals_python_sum(vector):
    expected = sum(component**2 for component in vector)
    np.testing.assert_array_equal(NUMPY.sum_squares(list(vector)), expected)
    np.testing.assert_array_equal(NUMPY.sum_squares(vector), expected)
