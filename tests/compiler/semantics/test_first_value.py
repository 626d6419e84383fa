"""The until and release value at k = 0 alone (`windows._first_value`): for a large batch
a scan across the batch, for a small one an accumulation along each row; both equal the
definition, with the end of the trace held and one side shared by every trace."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlmission.compiler.semantics.windows import ACROSS, release_window, until_window


def until_at_zero(lhs: np.ndarray, rhs: np.ndarray, width: int) -> np.ndarray:
    """max over k' in [0, width] of min(rhs(k'), min over [0, k'] of lhs), held past the end."""
    lhs, rhs = np.broadcast_arrays(lhs, rhs)
    last = lhs.shape[1] - 1
    return np.array([max(min(rhs[i, min(kp, last)], lhs[i, : min(kp, last) + 1].min())
                         for kp in range(width + 1)) for i in range(lhs.shape[0])])


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31), length=st.integers(1, 30), width=st.integers(0, 40),
       batch=st.sampled_from([1, 7, ACROSS - 1, ACROSS, ACROSS + 50]),
       shared=st.sampled_from(["none", "lhs", "rhs"]))
def test_the_value_at_zero_equals_the_definition(seed, length, width, batch, shared):
    rng = np.random.default_rng(seed)
    # few distinct values, so that ties between the sides and along the window occur; the
    # left side mostly high, so that the running min rarely hides the end of the window
    lhs = rng.choice([-2.0, 3.0], (1 if shared == "lhs" else batch, length), p=[0.05, 0.95])
    rhs = rng.integers(-3, 4, (1 if shared == "rhs" else batch, length)).astype(float)
    until = until_window(lhs, rhs, width, samples=1)
    assert until.shape == (batch, 1)
    np.testing.assert_array_equal(until[:, 0], until_at_zero(lhs, rhs, width))
    release = release_window(lhs, rhs, width, samples=1)
    np.testing.assert_array_equal(release[:, 0], -until_at_zero(-lhs, -rhs, width))


@pytest.mark.parametrize("batch", [ACROSS - 1, ACROSS])
def test_both_paths_keep_their_inputs(batch):
    rng = np.random.default_rng(0)
    lhs, rhs = rng.standard_normal((batch, 20)), rng.standard_normal((batch, 20))
    before = lhs.copy(), rhs.copy()
    until_window(lhs, rhs, 12, samples=1)
    np.testing.assert_array_equal(lhs, before[0])
    np.testing.assert_array_equal(rhs, before[1])
