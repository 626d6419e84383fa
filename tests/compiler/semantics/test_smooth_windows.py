"""The smooth algebra's windows (always/eventually) equal the smooth min/max over every
window listed explicitly, the end of the trace held, bit for bit: whichever way the true
min/max that shifts the log-sum-exp is found, and for the first ``samples`` values only."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from stlmission.compiler.semantics.algebras import SmoothSemantics

finite = st.floats(-50.0, 50.0)
values = st.one_of(finite, finite, finite, st.sampled_from([np.inf, -np.inf]))


def listed_windows(trace: np.ndarray, lo: int, hi: int) -> np.ndarray:
    """(K, L, hi - lo + 1): trace[:, min(k + j, L - 1)] for j in lo..hi, C-ordered (a sum
    over the last axis of another layout adds in another order)."""
    last = trace.shape[1] - 1
    index = np.minimum(np.arange(trace.shape[1])[:, None] + np.arange(lo, hi + 1), last)
    return np.ascontiguousarray(trace[:, index])


@settings(max_examples=200, deadline=None)
@given(st.data(), st.integers(1, 40), st.integers(0, 5), st.integers(0, 30),
       st.sampled_from([0.5, 10.0]), st.booleans())
def test_windows_equal_the_listed_windows(data, length, lo, width, smoothing, infinite):
    trace = data.draw(arrays(float, (3, length), elements=values if infinite else finite))
    samples = data.draw(st.none() | st.integers(1, length))
    hi = lo + width
    sem = SmoothSemantics(smoothing)
    listed = listed_windows(trace, lo, hi)[:, :samples]
    with np.errstate(all="ignore"):
        np.testing.assert_array_equal(sem.window_min(trace, lo, hi, samples)[:, :samples],
                                      sem._soft_min(listed))
        np.testing.assert_array_equal(sem.window_max(trace, lo, hi, samples)[:, :samples],
                                      sem._soft_max(listed))


def test_a_wide_window_by_hand():
    # min over {0, 1} with lambda = 1: -log(e^0 + e^-1); the last sample held
    sem = SmoothSemantics(1.0)
    trace = np.array([[0.0, 1.0, 1.0, 1.0, 1.0, 1.0]])
    expected = -np.log(1.0 + 5 * np.exp(-1.0))
    np.testing.assert_allclose(sem.window_min(trace, 0, 5)[0, 0], expected, rtol=1e-15)
    np.testing.assert_allclose(sem.window_min(trace, 1, 4)[0, 5], 1.0 - np.log(4.0), rtol=1e-15)
