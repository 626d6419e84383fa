"""The smooth algebra's min and max of two operands (every level of the until and release
recursion) and of a few (an n-ary and/or) equal the general form over a stacked axis bit
for bit, infinities included."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from stlmission.compiler.semantics.algebras import SmoothSemantics

values = st.one_of(st.floats(-50.0, 50.0), st.sampled_from([np.inf, -np.inf]))
traces = arrays(float, (3, 7), elements=values)


@settings(max_examples=200, deadline=None)
@given(traces, traces, st.sampled_from([0.5, 10.0, 100.0]))
def test_the_pair_equals_the_stacked_form(a, b, smoothing):
    sem = SmoothSemantics(smoothing)
    stacked = np.stack([a, b], axis=-1)
    with np.errstate(all="ignore"):
        np.testing.assert_array_equal(sem.minimum([a, b]), sem._soft_min(stacked))
        np.testing.assert_array_equal(sem.maximum([a, b]), sem._soft_max(stacked))


finite_traces = arrays(float, (3, 7), elements=st.floats(-50.0, 50.0))


@settings(max_examples=200, deadline=None)
@given(finite_traces, finite_traces, st.sampled_from([0.5, 10.0, 100.0]))
def test_the_pair_of_finite_traces_equals_the_stacked_form(a, b, smoothing):
    # all finite: the one-exponential form (the examples above mostly hold an infinity)
    sem = SmoothSemantics(smoothing)
    b[0, :3] = a[0, :3]  # ties
    stacked = np.stack([a, b], axis=-1)
    np.testing.assert_array_equal(sem.minimum([a, b]), sem._soft_min(stacked))
    np.testing.assert_array_equal(sem.maximum([a, b]), sem._soft_max(stacked))


def test_a_pair_whose_gap_overflows_equals_the_stacked_form():
    sem = SmoothSemantics(10.0)
    a, b = np.array([[1e308, 0.0, -1e308]]), np.array([[-1e308, 1.0, 1e308]])
    stacked = np.stack([a, b], axis=-1)
    with np.errstate(all="ignore"):
        np.testing.assert_array_equal(sem.minimum([a, b]), sem._soft_min(stacked))
        np.testing.assert_array_equal(sem.maximum([a, b]), sem._soft_max(stacked))


@settings(max_examples=200, deadline=None)
@given(st.data(), st.integers(1, 9), st.sampled_from([0.5, 10.0]), st.booleans())
def test_several_operands_equal_the_stacked_form(data, count, smoothing, infinite):
    # an n-ary and/or: unstacked up to `IN_ORDER` operands, one of them broadcast
    sem = SmoothSemantics(smoothing)
    elements = values if infinite else st.floats(-50.0, 50.0)
    operands = [data.draw(arrays(float, (1 if i == 1 else 3, 7), elements=elements))
                for i in range(count)]
    stacked = np.stack(np.broadcast_arrays(*operands), axis=-1)
    with np.errstate(all="ignore"):
        np.testing.assert_array_equal(sem.minimum(operands), sem._soft_min(stacked))
        np.testing.assert_array_equal(sem.maximum(operands), sem._soft_max(stacked))


def test_a_pair_broadcasts_like_the_stacked_form():
    sem = SmoothSemantics(10.0)
    a, b = np.array([[0.0, 1.0, 2.0]]), np.array([[0.5], [1.5]])
    assert sem.minimum([a, b]).shape == (2, 3)
    np.testing.assert_array_equal(
        sem.maximum([a, b]), sem._soft_max(np.stack(np.broadcast_arrays(a, b), axis=-1)))
