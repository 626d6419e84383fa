"""The exact windows (`semantics.windows`): until, release, always and eventually equal the
recursion the evaluator used before and the definition by brute force, with the end of the
trace held; nested formulas through `robustness(...)` equal the definition too."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from stlmission.compiler import ir
from stlmission.compiler.language.frontend import parse_formula
from stlmission.compiler.semantics.robustness import EXACT, SmoothSemantics, robustness
from stlmission.compiler.semantics.windows import (
    release_window,
    until_window,
    window_max,
    window_min,
)


def recursive_until(lhs: np.ndarray, rhs: np.ndarray, width: int) -> np.ndarray:
    """The previous implementation: U_0 = min(lhs, rhs),
    U_j(k) = min(lhs(k), max(rhs(k), U_{j-1}(k + 1))), the last sample held."""
    out = np.minimum(lhs, rhs)
    for _ in range(width):
        later = np.concatenate([out[:, 1:], out[:, -1:]], axis=1)
        out = np.minimum(lhs, np.maximum(rhs, later))
    return out


def until_by_definition(lhs: np.ndarray, rhs: np.ndarray, lo: int, hi: int) -> np.ndarray:
    """max over k' in [k + lo, k + hi] of min(rhs(k'), min over [k, k'] of lhs), samples
    past the end held."""
    lhs, rhs = np.broadcast_arrays(lhs, rhs)
    last = lhs.shape[1] - 1
    out = np.empty(lhs.shape)
    for i in range(lhs.shape[0]):
        for k in range(lhs.shape[1]):
            out[i, k] = max(min(rhs[i, min(kp, last)], lhs[i, k : min(kp, last) + 1].min())
                            for kp in range(k + lo, k + hi + 1))
    return out


def release_by_definition(lhs: np.ndarray, rhs: np.ndarray, lo: int, hi: int) -> np.ndarray:
    """min over k' in [k + lo, k + hi] of max(rhs(k'), max over [k, k'] of lhs)."""
    return -until_by_definition(-lhs, -rhs, lo, hi)


values = st.floats(-1e3, 1e3, allow_nan=False) | st.sampled_from([np.inf, -np.inf, 0.0])


@st.composite
def operands(draw) -> tuple[np.ndarray, np.ndarray, int]:
    """lhs, rhs of K or 1 traces of L samples, and a width up to L + a few."""
    batch = draw(st.integers(1, 4))
    length = draw(st.integers(1, 40))
    rows = [draw(st.sampled_from([1, batch])) for _ in range(2)]
    lhs = draw(arrays(np.float64, (rows[0], length), elements=values))
    rhs = draw(arrays(np.float64, (rows[1], length), elements=values))
    return lhs, rhs, draw(st.integers(0, length + 5))


@settings(max_examples=300, deadline=None)
@given(operands())
def test_until_equals_the_recursion_and_the_definition(case):
    lhs, rhs, width = case
    out = until_window(lhs, rhs, width)
    expected = until_by_definition(lhs, rhs, 0, width)
    assert out.shape == expected.shape
    np.testing.assert_allclose(out, recursive_until(lhs, rhs, width), rtol=0, atol=1e-12)
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-12)


@settings(max_examples=300, deadline=None)
@given(operands())
def test_release_equals_the_dual_recursion_and_the_definition(case):
    lhs, rhs, width = case
    out = release_window(lhs, rhs, width)
    np.testing.assert_allclose(out, -recursive_until(-lhs, -rhs, width), rtol=0, atol=1e-12)
    np.testing.assert_allclose(out, release_by_definition(lhs, rhs, 0, width),
                               rtol=0, atol=1e-12)


@settings(max_examples=300, deadline=None)
@given(operands(), st.data())
def test_the_first_values_of_until_and_release_equal_the_definition(case, data):
    # the walk asks for the first `samples` values only (1: one scan of the first window)
    lhs, rhs, width = case
    samples = data.draw(st.integers(1, lhs.shape[1]))
    expected = until_by_definition(lhs, rhs, 0, width)[:, :samples]
    np.testing.assert_array_equal(until_window(lhs, rhs, width, samples)[:, :samples], expected)
    np.testing.assert_array_equal(release_window(lhs, rhs, width, samples)[:, :samples],
                                  release_by_definition(lhs, rhs, 0, width)[:, :samples])
    np.testing.assert_array_equal(window_min(rhs, 0, width, samples)[:, :samples],
                                  window_min(rhs, 0, width)[:, :samples])


@settings(max_examples=200, deadline=None)
@given(operands(), st.integers(0, 8))
def test_windows_equal_the_definition(case, lo):
    trace, _, width = case
    hi = lo + width
    last = trace.shape[1] - 1
    held = [[trace[i, [min(j, last) for j in range(k + lo, k + hi + 1)]]
             for k in range(trace.shape[1])] for i in range(trace.shape[0])]
    np.testing.assert_array_equal(window_min(trace, lo, hi),
                                  [[w.min() for w in row] for row in held])
    np.testing.assert_array_equal(window_max(trace, lo, hi),
                                  [[w.max() for w in row] for row in held])


def test_until_by_hand():
    # lhs holds until sample 3; rhs peaks at sample 4 (after lhs failed) and at sample 1
    lhs = np.array([[1.0, 2.0, 3.0, -1.0, 5.0, 5.0]])
    rhs = np.array([[0.0, 0.5, 0.0, 0.0, 9.0, 0.0]])
    np.testing.assert_array_equal(until_window(lhs, rhs, 5),
                                  [[0.5, 0.5, 0.0, -1.0, 5.0, 0.0]])
    np.testing.assert_array_equal(release_window(-lhs, -rhs, 5),
                                  [[-0.5, -0.5, -0.0, 1.0, -5.0, -0.0]])


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, (3, 3, 45), elements=st.floats(-1, 1, width=32)),
       st.integers(0, 4), st.integers(0, 12), st.integers(0, 5), st.integers(0, 5))
def test_nested_until_through_robustness_equals_the_definition(signals, lo, width, ev, al):
    # until over eventually-always, on a batch of three traces of 45 samples
    f = parse_formula(f"(x >= 0) until[{lo} s, {lo + width} s] "
                      f"(eventually[0 s, {ev} s] always[0 s, {al} s] (y >= z))",
                      ["x", "y", "z"])
    trace = robustness(f, {"x": signals[0], "y": signals[1], "z": signals[2]}, trace=True)
    inner = signals[1] - signals[2]
    last = inner.shape[1] - 1
    held = [[inner[:, min(j, last)] for j in range(k, k + ev + al + 1)]
            for k in range(inner.shape[1])]
    eventually_always = np.stack(
        [np.max([np.min(np.stack(window[d : d + al + 1]), axis=0) for d in range(ev + 1)],
                axis=0) for window in held], axis=1)
    expected = until_by_definition(signals[0], eventually_always, lo, lo + width)
    np.testing.assert_allclose(trace, expected, rtol=0, atol=1e-12)


FORMULAS = st.sampled_from([
    "(x >= 0) until[{a} s, {b} s] (eventually[0 s, {c} s] always[{a} s, {b} s] (y >= z))",
    "(x >= 0) release[{a} s, {b} s] (next (y >= 0) or always[0 s, {c} s] (z >= 0))",
    "always[{a} s, {b} s] ((x >= 0) -> eventually[{c} s, {d} s] (y >= z))",
    "eventually[0 s, {c} s] ((x >= y) until[0 s, {b} s] (z >= 0)) and not (x >= 0.5)",
])


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, (3, 4, 25), elements=st.floats(-1, 1, width=32)), FORMULAS,
       st.integers(0, 4), st.integers(0, 14), st.integers(0, 6),
       st.sampled_from([EXACT, SmoothSemantics(10.0), SmoothSemantics(0.5)]))
def test_the_value_at_0_equals_the_trace_at_0(signals, text, a, width, c, semantics):
    # without a trace each subformula, window and until level is computed only on the
    # samples the value needs: the same operations on those samples, so the same bits
    f = parse_formula(text.format(a=a, b=a + width, c=c, d=c + width), ["x", "y", "z"])
    values = {"x": signals[0], "y": signals[1], "z": signals[2]}
    np.testing.assert_array_equal(robustness(f, values, semantics=semantics),
                                  robustness(f, values, trace=True, semantics=semantics)[:, 0])


def test_windows_of_a_batch_larger_than_a_cached_chunk_equal_the_definition():
    # 5000 traces of 40 samples are evaluated in chunks of rows
    trace = np.random.default_rng(4).standard_normal((5000, 40))
    held = np.concatenate([trace, np.repeat(trace[:, -1:], 12, axis=1)], axis=1)
    windows = np.lib.stride_tricks.sliding_window_view(held[:, 3:], 10, axis=1)[:, :40]
    np.testing.assert_array_equal(window_min(trace, 3, 12), windows.min(axis=2))
    np.testing.assert_array_equal(window_max(trace, 3, 12), windows.max(axis=2))


def test_box_distances_of_a_batch_larger_than_a_cached_chunk_equal_the_definition():
    # 1000 traces of 100 samples: the box's margins are computed in chunks of rows
    position = np.random.default_rng(5).uniform(-2, 2, (1000, 100, 3))
    region = ir.Region("box", ir.Box((-1.0, -0.5, 0.0), (1.0, 0.5, 2.0)))
    f = ir.Always(ir.StepInterval(0, 99), ir.InRegion(ir.SignalRef("position"), "box"))
    centre, half = np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.5, 1.0])
    distance = np.min(half - np.abs(position - centre), axis=2)
    np.testing.assert_array_equal(
        robustness(f, {"position": position}, regions={"box": region}), distance.min(axis=1))
