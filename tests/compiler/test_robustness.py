"""Exact and smooth robustness: hand-computed cases and properties."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from stlmission.compiler import ir
from stlmission.compiler.language.frontend import parse_formula
from stlmission.compiler.language.parse import parse_formula_text
from stlmission.compiler.language.resolve import resolve_formula
from stlmission.compiler.normalize import intervals_to_steps
from stlmission.compiler.semantics.bounds import robustness_bounds
from stlmission.compiler.semantics.geometry import FramePose, rotation_matrix
from stlmission.compiler.semantics.robustness import (
    ExactSemantics,
    MonitorError,
    SmoothSemantics,
    evaluate,
    robustness,
)

XS = np.array([0.6, 0.7, 0.8, 0.9, 1.5, 2.0])
YS = np.array([-1.0, -1.0, 0.2, -1.0, -1.0, -1.0])


def rho(text, step=1.0, **signals):
    return robustness(parse_formula(text, list(signals), step), signals)


def raw(text, names, step=1.0):
    """Resolved but not normalised (intervals in steps only)."""
    return intervals_to_steps(resolve_formula(parse_formula_text(text), names, step), step)


# -- hand-computed, one operator at a time ---------------------------------------------
def test_predicate_is_the_margin_at_zero():
    assert rho("x >= 0.5", x=XS) == pytest.approx(0.1)
    assert rho("x <= 0.5", x=XS) == pytest.approx(-0.1)
    assert rho("x in [0.5, 0.7]", x=XS) == pytest.approx(0.1)
    assert rho("x >= 0.5 scale 0.1", x=XS) == pytest.approx(1.0)


def test_boolean_operators():
    assert rho("not (x >= 0.5)", x=XS) == pytest.approx(-0.1)
    assert rho("x >= 0.5 and y >= -2", x=XS, y=YS) == pytest.approx(0.1)
    assert rho("x >= 0.5 or y >= -2", x=XS, y=YS) == pytest.approx(1.0)
    assert rho("x >= 1 -> y >= 0", x=XS, y=YS) == pytest.approx(0.4)  # max(-(0.6-1), -1)
    assert rho("true", x=XS) == np.inf and rho("false", x=XS) == -np.inf


def test_temporal_operators():
    assert rho("always[0 s, 2 s] (x >= 0.5)", x=XS) == pytest.approx(0.1)
    assert rho("always[1 s, 3 s] (x >= 0.5)", x=XS) == pytest.approx(0.2)
    assert rho("eventually[0 s, 3 s] (y >= 0)", y=YS) == pytest.approx(0.2)
    assert rho("eventually[3 s, 5 s] (y >= 0)", y=YS) == pytest.approx(-1.0)
    assert rho("next (x >= 0.5)", x=XS) == pytest.approx(0.2)
    assert rho("next next (x >= 0.5)", x=XS) == pytest.approx(0.3)


def test_until_uses_the_inclusive_window():
    # k'=2: min(y(2)=0.2, min x<=1 on [0,2] = 0.2) = 0.2; k'=0,1: y=-1
    assert rho("(x <= 1) until[0 s, 3 s] (y >= 0)", x=XS, y=YS) == pytest.approx(0.2)
    # lhs fails at k'' = 2 (x = 0.8 > 0.75): min(0.2, -0.05) at k' = 2
    assert rho("(x <= 0.75) until[0 s, 3 s] (y >= 0)", x=XS, y=YS) == pytest.approx(-0.05)
    # a lower bound of 2 steps: k' in [2, 3]
    assert rho("(x <= 1) until[2 s, 3 s] (y >= 0)", x=XS, y=YS) == pytest.approx(0.2)
    assert rho("(x <= 1) until[3 s, 4 s] (y >= 0)", x=XS, y=YS) == pytest.approx(-1.0)


def test_whole_trace_over_k():
    f = parse_formula("always[0 s, 1 s] (x >= 0.5)", ["x"])
    trace = robustness(f, {"x": XS}, trace=True)
    np.testing.assert_allclose(trace, [0.1, 0.2, 0.3, 0.4, 1.0, 1.5])


def test_issue_example():
    f = parse_formula("always[0 s, 2 s] (x >= 0.5) and ((x <= 1) until[0 s, 3 s] (y >= 0))",
                      signals=["x", "y"], step=1.0)
    assert robustness(f, {"x": XS, "y": YS}) == pytest.approx(0.1)
    batch = robustness(f, {"x": np.stack([XS, XS + 1]), "y": np.stack([YS, YS])})
    np.testing.assert_allclose(batch, [0.1, min(1.1, -0.8)])


def test_region_in_a_rotated_translated_frame():
    region = ir.Region("box", ir.Box((0.0, 0.0, 0.0), (2.0, 1.0, 1.0)), frame="f")
    f = ir.InRegion(ir.SignalRef("position"), "box")
    pose = FramePose(np.array([1.0, 1.0, 0.0]), rotation_matrix(0.0, 0.0, np.pi / 2))
    # frame x axis = world y: the box spans world x in [0, 1], y in [1, 3], z in [0, 1]
    points = np.array([[0.5, 2.0, 0.5], [0.5, 1.1, 0.5], [2.0, 2.0, 0.5]])
    values = robustness(f, {"position": points[:, None, :]}, regions={region.name: region},
                        frames={"f": pose})
    np.testing.assert_allclose(values, [0.5, 0.1, -1.0])


# -- properties ----------------------------------------------------------------------------
ATOMS = ["x >= 0.2", "x <= 0.8", "y >= -0.3", "y <= x", "x in [0, 0.5]"]


@st.composite
def formulas(draw, depth=3):
    if depth == 0 or draw(st.booleans()):
        return draw(st.sampled_from(ATOMS))
    a, b = sorted(draw(st.tuples(st.integers(0, 3), st.integers(0, 3))))
    op = draw(st.sampled_from(["not", "and", "or", "->", "G", "F", "U", "X"]))
    f = draw(formulas(depth=depth - 1))
    if op == "not":
        return f"not ({f})"
    if op in {"G", "F"}:
        return f"{op}[{a} s, {b} s] ({f})"
    if op == "X":
        return f"X ({f})"
    g = draw(formulas(depth=depth - 1))
    if op == "U":
        return f"({f}) U[{a} s, {b} s] ({g})"
    return f"({f}) {op} ({g})"


signals = arrays(np.float64, (3, 12), elements=st.floats(-1, 1, width=32))


@settings(max_examples=150, deadline=None)
@given(formulas(), signals)
def test_normalisation_keeps_robustness(text, values):
    data = {"x": values[0], "y": values[1]}
    before = robustness(raw(text, ["x", "y"]), data)
    after = robustness(parse_formula(text, ["x", "y"]), data)
    assert after == pytest.approx(before, abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(formulas(), signals)
def test_negation_flips_sign(text, values):
    data = {"x": values[0], "y": values[1]}
    assert rho(f"not ({text})", **data) == pytest.approx(-rho(text, **data), abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(formulas(), signals, st.integers(0, 3), st.integers(0, 3))
def test_always_eventually_duality(text, values, a, b):
    a, b = sorted((a, b))
    data = {"x": values[0], "y": values[1]}
    g = rho(f"G[{a} s, {b} s] ({text})", **data)
    f = rho(f"not F[{a} s, {b} s] (not ({text}))", **data)
    assert g == pytest.approx(f, abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(formulas(), signals, st.integers(0, 3), st.integers(0, 3), st.integers(0, 2))
def test_widening_always_never_raises(text, values, a, b, extra):
    a, b = sorted((a, b))
    data = {"x": values[0], "y": values[1]}
    narrow = rho(f"G[{a} s, {b} s] ({text})", **data)
    wide = rho(f"G[{a} s, {b + extra} s] ({text})", **data)
    assert wide <= narrow + 1e-12


@settings(max_examples=50, deadline=None)
@given(formulas(), arrays(np.float64, (4, 2, 12), elements=st.floats(-1, 1, width=32)))
def test_batch_equals_one_by_one(text, values):
    f = parse_formula(text, ["x", "y"])
    batch = robustness(f, {"x": values[:, 0], "y": values[:, 1]})
    single = [robustness(f, {"x": v[0], "y": v[1]}) for v in values]
    np.testing.assert_allclose(batch, single, atol=1e-12)
    traces = robustness(f, {"x": values[:, 0], "y": values[:, 1]}, trace=True)
    assert traces.shape == (4, 12)
    np.testing.assert_allclose(traces[:, 0], batch, atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(formulas(), arrays(np.float64, (2, 7, 12), elements=st.floats(-1, 1, width=32)),
       st.integers(1, 7), st.booleans())
def test_a_batch_in_chunks_equals_the_whole_batch(text, values, chunk, trace):
    # a batch of trajectories is evaluated a chunk of rows at a time (to stay in cache)
    f = intervals_to_steps(parse_formula(text, ["x", "y"]), 1.0)
    signals = {"x": values[0][None], "y": values[1][None]}
    np.testing.assert_array_equal(evaluate(f, signals, trace=trace, chunk=chunk),
                                  evaluate(f, signals, trace=trace, chunk=7))


@settings(max_examples=150, deadline=None)
@given(formulas(), signals, st.sampled_from([1.0, 5.0, 10.0, 50.0]))
def test_smooth_never_exceeds_exact_on_nnf(text, values, smoothing):
    f = parse_formula(text, ["x", "y"])  # negation normal form
    data = {"x": values[0], "y": values[1]}
    exact = robustness(f, data)
    smooth = robustness(f, data, semantics=SmoothSemantics(smoothing))
    if np.isfinite(exact):
        assert smooth <= exact + 1e-9


def test_smooth_gap_closes_as_smoothing_grows():
    rng = np.random.default_rng(3)
    f = parse_formula("G[0 s, 5 s] (x >= 0.2 or y <= 0.1) and F[2 s, 6 s] (x >= y)",
                      ["x", "y"])
    data = {"x": rng.uniform(-1, 1, (50, 12)), "y": rng.uniform(-1, 1, (50, 12))}
    exact = robustness(f, data)
    gaps = [np.max(exact - robustness(f, data, semantics=SmoothSemantics(l)))
            for l in (1.0, 10.0, 100.0, 1000.0)]
    assert all(g >= -1e-9 for g in gaps)
    assert gaps == sorted(gaps, reverse=True)
    assert gaps[-1] < 0.01


def _until_by_definition(lhs, rhs, lo, hi):
    """Straight from the paper: max over k' in [k+lo, k+hi] of min(rhs(k'), min over
    k'' in [k, k'] of lhs(k'')), with the last sample held past the end."""
    n = len(lhs)
    held = lambda a, i: a[min(i, n - 1)]  # noqa: E731
    out = []
    for k in range(n):
        out.append(max(min(held(rhs, kp), min(held(lhs, j) for j in range(k, kp + 1)))
                       for kp in range(k + lo, k + hi + 1)))
    return np.array(out)


@settings(max_examples=120, deadline=None)
@given(arrays(np.float64, (2, 30), elements=st.floats(-1, 1, width=32)),
       st.integers(0, 12), st.integers(0, 20))
def test_until_matches_the_definition(values, lo, width):
    hi = lo + width
    f = parse_formula(f"(x >= 0) until[{lo} s, {hi} s] (y >= 0)", ["x", "y"])
    trace = robustness(f, {"x": values[0], "y": values[1]}, trace=True)
    np.testing.assert_allclose(trace, _until_by_definition(values[0], values[1], lo, hi))


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, 30, elements=st.floats(-1, 1, width=32)),
       st.integers(0, 12), st.integers(0, 20))
def test_always_matches_the_definition(values, lo, width):
    hi = lo + width
    trace = robustness(parse_formula(f"always[{lo} s, {hi} s] (x >= 0)", ["x"]),
                       {"x": values}, trace=True)
    expected = [min(values[min(j, 29)] for j in range(k + lo, k + hi + 1)) for k in range(30)]
    np.testing.assert_allclose(trace, expected)


# -- the algebra's optional fast forms and batches of frame poses -------------------------
class _NoFastForm(ExactSemantics):
    """The exact algebra without fast until/release: the walk's recursion runs instead."""

    def fast_until(self, lhs, rhs, width, samples=None):
        return None

    def fast_release(self, lhs, rhs, width, samples=None):
        return None


@settings(max_examples=80, deadline=None)
@given(arrays(np.float64, (2, 5, 30), elements=st.floats(-1, 1, width=32)),
       st.integers(0, 6), st.integers(0, 20), st.sampled_from(["until", "release"]),
       st.booleans())
def test_fast_until_and_release_equal_the_recursion(values, lo, width, op, shared):
    # shared: lhs is one trace for the whole batch (the fast form's other branch)
    hi = lo + width
    f = parse_formula(f"(x >= 0) {op}[{lo} s, {hi} s] (y >= 0)", ["x", "y"])
    data = {"x": values[0, :1] if shared else values[0], "y": values[1]}
    fast = robustness(f, data, trace=True)
    slow = robustness(f, data, trace=True, semantics=_NoFastForm())
    np.testing.assert_array_equal(fast, slow)
    if op == "until":
        lhs = np.broadcast_to(data["x"], values[1].shape)
        expected = [_until_by_definition(a, b, lo, hi) for a, b in zip(lhs, values[1], strict=True)]
        np.testing.assert_allclose(fast, expected)


def test_a_batch_of_frame_poses_equals_pose_by_pose():
    box = ir.Region("box", ir.Box((-1.0, -0.5, 0.0), (1.0, 0.5, 2.0)), frame="f")
    wedge = ir.Region("wedge", ir.Polytope(((1.0, 1.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
                                           (1.0, 0.5, 1.0)), frame="f")
    position_ref = ir.SignalRef("position")
    f = ir.And((
        ir.Eventually(ir.StepInterval(0, 3), ir.InRegion(position_ref, "box")),
        ir.Or((ir.InRegion(position_ref, "wedge"),
               parse_formula("x >= 0.9", ["x"]))),
    ))
    rng = np.random.default_rng(1)
    position = rng.uniform(-1, 1, (8, 3))
    x = rng.uniform(0, 1, 8)
    K = 7
    poses = FramePose(rng.normal(0, 0.3, (K, 3)),
                      np.stack([rotation_matrix(*rng.normal(0, 0.5, 3)) for _ in range(K)]))
    regions = {"box": box, "wedge": wedge}
    signals = {"position": position[None], "x": x[None]}
    one_by_one = [robustness(f, signals, regions=regions,
                             frames={"f": FramePose(poses.position[k], poses.rotation[k])})
                  for k in range(K)]
    batched = evaluate(f, {"position": position.T[:, None, :], "x": x[None, None, :]},
                       regions=regions, frames={"f": poses}, chunk=3)
    assert batched.shape == (K,)
    np.testing.assert_allclose(batched, np.ravel(one_by_one), atol=1e-12)


def test_bounds_over_every_pose_of_a_frame():
    box = ir.Region("box", ir.Box((0.0, 0.0, 0.0), (2.0, 1.0, 4.0)), frame="f")  # inradius 0.5
    inside = ir.InRegion(ir.SignalRef("position"), "box", scale=0.5)
    high = parse_formula("x >= 0.2", ["x"])
    signals = {"position": np.zeros((3, 1, 4)), "x": np.full((1, 1, 4), 0.5)}
    frames = {"f": FramePose(np.zeros(3), np.eye(3))}

    def bounds(f):
        return robustness_bounds(f, signals, {"box": box}, frames, {"f"})

    assert bounds(inside) == (-np.inf, pytest.approx(1.0))
    assert bounds(ir.Not(inside)) == (pytest.approx(-1.0), np.inf)  # negation swaps them
    assert bounds(ir.And((high, inside))) == (-np.inf, pytest.approx(0.3))
    assert bounds(ir.Or((high, inside))) == (pytest.approx(0.3), pytest.approx(1.0))
    assert bounds(high) == (pytest.approx(0.3), pytest.approx(0.3))


# -- bad samples are refused, never scored ---------------------------------------------
@pytest.mark.parametrize(("samples", "sentence"), [
    (np.array([0.6, np.nan, 0.8]), "signal 'x' has the non-finite value nan at index 1"),
    (np.array([[0.6, 0.7], [0.8, -np.inf]]),
     "signal 'x' has the non-finite value -inf at index (1, 1)"),
    (np.array([]), "signal 'x' has no samples"),
    (["a", "b"], "signal 'x' is not an array of numbers"),
])
def test_bad_samples_are_a_monitor_error(samples, sentence):
    formula = parse_formula("x >= 0.5", ["x"], 1.0)
    with pytest.raises(MonitorError) as error:
        robustness(formula, {"x": samples})
    assert str(error.value) == sentence


def test_a_large_batch_of_trajectory_columns_equals_the_whole_batch_at_once():
    # more than TRACE_CHUNK elements: signals and robustness a chunk of rows at a time
    from pathlib import Path

    import pandas as pd

    from stlmission.compiler.semantics.robustness import TRACE_CHUNK
    from stlmission.compiler.semantics.trajectory import mission_signals
    from stlmission.mission import load_mission

    root = Path(__file__).resolve().parents[2]
    mission = load_mission(root / "specs" / "handover.stl")
    base = pd.read_csv(root / "specs" / "examples" / "handover_trajectory.csv")
    count = 2 * TRACE_CHUNK // len(base) + 7
    rng = np.random.default_rng(3)
    batch = {c: base[c].to_numpy() + 0.05 * rng.standard_normal((count, 1))
             for c in base.columns if c != "t"}
    batch["t"] = base["t"].to_numpy()  # one time column for every row
    values, _ = mission_signals(mission.compiled, batch)
    whole = evaluate(mission.formula, values, regions=mission.compiled.regions,
                     frames=mission.compiled.frame_poses(), chunk=count)
    np.testing.assert_array_equal(mission.robustness(batch), whole)
    assert np.unique(whole).size > 10


# -- undefined and unbounded values --------------------------------------------------------
def test_a_division_by_a_signal_that_reaches_zero_is_an_error_naming_it():
    # 0 / 0 gave nan and 1 / 0 gave -inf: scores that read as a verdict
    for x in ([0.5, 0.0, 0.5], [0.5, 1.0, 0.5]):
        with pytest.raises(MonitorError, match=r"^'x / y' divides by zero: 'y' is 0 at a "
                           r"sample of the trajectory$"):
            rho("always[0 s, 2 s] (x / y <= 2)", x=np.array(x), y=np.array([1.0, 0.0, 1.0]))
    assert rho("always[0 s, 2 s] (x / y <= 2)", x=np.array([0.5, 1.0, 0.5]),
               y=np.array([1.0, 2.0, 1.0])) == pytest.approx(1.5)


@pytest.mark.parametrize(("text", "expected"), [
    ("(x >= 0) until[0 s, 1 s] true", 0.5),
    ("true release[0 s, 1 s] (x >= 0)", np.inf),
    ("(x >= 0) or true", np.inf),
])
def test_smooth_robustness_of_an_unbounded_operand_is_the_exact_limit(text, expected):
    # the Boltzmann mean's weight of a +inf operand is inf, and inf * 0 gave nan
    x = np.array([0.5, 1.0, 2.0])
    formula = parse_formula(text, ["x"], 1.0)
    exact = robustness(formula, {"x": x})
    smooth = robustness(formula, {"x": x}, semantics=SmoothSemantics(10.0))
    assert exact == expected and smooth == pytest.approx(expected)
