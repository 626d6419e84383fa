"""The mission language: shipped missions, overrides, reuse, printing and normal form.

tests/fixtures/normalize/<case>.stl sits next to <case>.nnf, the normalised formula as
`stlmission check` prints it; STLMISSION_REGENERATE=1 rewrites the .nnf files.
"""

import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlmission.compiler import ir
from stlmission.compiler.language.errors import (
    FormulaDepthError,
    MissionError,
    ReservedNameError,
)
from stlmission.compiler.language.frontend import compile_file, compile_text, parse_formula
from stlmission.compiler.language.limits import MAX_DEPTH
from stlmission.compiler.language.units import ANGLE, DIMENSIONLESS, VELOCITY, display_quantity
from stlmission.compiler.language.unparse import formula_text, unparse
from stlmission.compiler.normalize import normalize
from stlmission.compiler.planning.options import PlannerOptions
from stlmission.compiler.semantics.trajectory import mission_margins, mission_robustness
from stlmission.compiler.walk import formula_horizon, subformulas
from stlmission.experiments.cli.main import main
from stlmission.mission import load_mission
from tests.support.paths import FIXTURES

MISSIONS = ["handover.stl", "examples/reach_avoid.stl", "examples/sequence.stl",
            "examples/either_or.stl"]


@pytest.mark.parametrize("name", MISSIONS)
def test_shipped_missions_check(specs, name):
    mission = load_mission(specs / name)
    assert formula_horizon(mission.formula, mission.ir.step) <= mission.ir.steps


@pytest.mark.parametrize("name", MISSIONS)
@pytest.mark.parametrize("approach", ["left", "front", "above"])
def test_print_then_parse_is_identity(specs, name, approach):
    params = {"approach": approach} if name == "handover.stl" else None
    mission = load_mission(specs / name, params)
    again = compile_text(unparse(mission.ir), str(specs / name)).source
    assert again == mission.ir


def test_handover_has_the_nine_predicates(specs):
    mission = load_mission(specs / "handover.stl")
    names = {d.name for d in mission.ir.definitions}
    assert {"ws", "obs", "beh", "vr", "pr", "vel", "pro", "vis", "ho"} <= names
    assert mission.ir.steps == 170 and mission.ir.step == pytest.approx(0.1)
    assert mission.ir.start.position == (-1.8, 0.0, 1.0)
    assert mission.ir.plan == ir.PlanSpec(energy_weight=0.5, kappa=0.2, smoothing=10.0)
    assert formula_horizon(mission.formula, 0.1) == 170


def test_approach_choice_swaps_corridors_only(specs):
    left = load_mission(specs / "handover.stl")
    front = load_mission(specs / "handover.stl", {"approach": "front"})
    assert left.ir.region("corridor1") != front.ir.region("corridor1")
    assert left.ir.region("handover") == front.ir.region("handover")
    assert left.content_hash != front.content_hash


def test_param_override_changes_bounds(specs):
    mission = load_mission(specs / "handover.stl", {"v_max": "0.3 m/s", "T_ho": "2 s"})
    vel = mission.ir.definition("vel")
    assert vel.rhs == ir.Const(0.3, ir.Dimension(length=1, time=-1))
    assert "always[0 s, 2 s] ho" in formula_text(mission.ir.spec, {})


def test_include_brings_declarations(tmp_path):
    (tmp_path / "common.stl").write_text(
        "horizon 5 s\nstep 0.5 s\nregion goal = box center (1, 0, 1) m size (1, 1, 1) m\n"
    )
    (tmp_path / "main.stl").write_text(
        'mission m\ninclude "common.stl"\nspec := eventually[0 s, 5 s] (position in goal)\n'
    )
    mission = load_mission(tmp_path / "main.stl")
    assert mission.ir.region("goal").shape == ir.Box((0.5, -0.5, 0.5), (1.5, 0.5, 1.5))


def test_include_cycle_is_an_error(tmp_path):
    (tmp_path / "a.stl").write_text('include "b.stl"\n')
    (tmp_path / "b.stl").write_text('include "a.stl"\n')
    with pytest.raises(Exception, match="includes itself"):
        load_mission(tmp_path / "a.stl")


def test_short_operator_forms_equal_long_ones():
    long = parse_formula("always[0 s, 2 s] eventually[0 s, 1 s] (x >= 0) until[0 s, 1 s] "
                         "next (y >= 0)", ["x", "y"])
    short = parse_formula("G[0 s, 2 s] F[0 s, 1 s] (x >= 0) U[0 s, 1 s] X (y >= 0)",
                          ["x", "y"])
    assert long == short


def test_normal_form_has_no_implication_and_negation_only_on_predicates():
    f = parse_formula("not (always[0 s, 2 s] (x >= 0 -> y <= 1) or (x >= 2 until[0 s, 1 s] "
                      "not (y >= 3)))", ["x", "y"])
    for node in subformulas(f):
        assert not isinstance(node, ir.Implies)
        if isinstance(node, ir.Not):
            assert isinstance(node.arg, ir.PREDICATE_TYPES)
        if isinstance(node, ir.Always | ir.Eventually | ir.Until | ir.Release):
            assert isinstance(node.interval, ir.StepInterval)


def test_constants_fold():
    f = parse_formula("(x >= 1 + 2 and true) or false", ["x"])
    assert f == ir.Compare(ir.SignalRef("x"), ">=", ir.Const(3.0, ir.Dimension()))


def test_intervals_to_steps():
    f = parse_formula("always[0.5 s, 1.5 s] (x >= 0)", ["x"], step=0.5)
    assert f.interval == ir.StepInterval(1, 3)


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(["x >= 1", "x <= 2", "y >= 0.5", "x >= y"]),
       st.sampled_from(["always", "eventually"]), st.integers(0, 3), st.integers(0, 3))
def test_normalize_is_idempotent(atom, op, a, b):
    lo, hi = sorted((a, b))
    f = parse_formula(f"not {op}[{lo} s, {hi} s] ({atom} -> y <= 3)", ["x", "y"])
    assert normalize(f, 1.0) == f


def test_public_api_from_the_readme(specs):
    import numpy as np
    import pandas as pd

    import stlmission

    mission = stlmission.load_mission(specs / "handover.stl", params={"approach": "left"})
    flight = pd.read_csv(specs / "examples" / "handover_trajectory.csv")
    assert mission.robustness(flight) > 0
    batch = {c: np.stack([flight[c].to_numpy()] * 3) for c in flight.columns}
    np.testing.assert_allclose(mission.robustness(batch), [mission.robustness(flight)] * 3)
    margins = mission.margins(flight)
    assert min(margins.values()) == pytest.approx(mission.robustness(flight))


NORMALIZE = FIXTURES / "normalize"
NORMAL_FORM_CASES = sorted(p.stem for p in NORMALIZE.glob("*.stl"))


def test_there_are_enough_normal_form_cases():
    assert len(NORMAL_FORM_CASES) >= 12


@pytest.mark.parametrize("case", NORMAL_FORM_CASES)
def test_normal_form_matches_its_golden_file(case):
    text = formula_text(compile_file(NORMALIZE / f"{case}.stl").formula) + "\n"
    golden = NORMALIZE / f"{case}.nnf"
    if os.environ.get("STLMISSION_REGENERATE") == "1":
        golden.write_text(text)
    assert text == golden.read_text()


# ----------------------------------------------------------------------------- plan options

_PLANNED = ("mission m\nhorizon 10 s\nstep 0.1 s\n"
            "region goal = box center (3, 0, 1) m size (0.6, 0.6, 0.6) m\n"
            "spec := eventually[0 s, 8 s] (position in goal)\n"
            "plan\n  minimize -robustness\n")


def _plan_options(lines: str) -> tuple:
    return compile_text(_PLANNED + lines).source.plan.options


def test_plan_options_are_stored_with_their_types_in_order():
    options = _plan_options("  option nlp_substeps = 3\n  option compile = false\n"
                            "  option smooth_floor = choices\n  option milp_time_limit = 2\n")
    assert options == (("nlp_substeps", 3), ("compile", False), ("smooth_floor", "choices"),
                       ("milp_time_limit", 2.0))
    assert [type(v) for _, v in options] == [int, bool, str, float]


def test_plan_options_print_then_parse_is_identity():
    mission = compile_text(_PLANNED + "  option tilt_limit = 0.9\n  option compile = true\n"
                           "  option rounds = 2\n  option smooth_floor = choices\n").source
    again = compile_text(unparse(mission), "<mission>").source
    assert again == mission and again.plan.options == mission.plan.options


@pytest.mark.parametrize(("line", "column", "sentence"), [
    ("option compile = 1", 20, "option 'compile' takes true or false"),
    ("option smooth_floor = 2", 25, "option 'smooth_floor' takes a name"),
    ("option max_iter = fast", 21, "option 'max_iter' takes a whole number"),
    ("option tilt_limit = 1 rad", 23, "option 'tilt_limit' must be a plain number"),
])
def test_wrong_typed_option_is_an_error_at_the_value(line, column, sentence):
    with pytest.raises(MissionError, match=sentence) as caught:
        _plan_options(f"  {line}\n")
    assert (caught.value.span.line, caught.value.span.column) == (8, column)


def test_unknown_option_is_an_error_at_the_name_with_a_hint():
    with pytest.raises(MissionError, match="unknown planner option 'rouns'") as caught:
        _plan_options("  option rouns = 2\n")
    assert (caught.value.span.line, caught.value.span.column) == (8, 10)
    assert caught.value.hint == "did you mean 'rounds'?"


def test_option_set_twice_is_an_error():
    with pytest.raises(MissionError, match="option 'rounds' is already set at 8:3"):
        _plan_options("  option rounds = 2\n  option rounds = 3\n")


def test_planner_options_value_error_is_reported_at_the_value(monkeypatch):
    def refuse(self, settings):
        raise ValueError("rounds must be at least 1")

    monkeypatch.setattr(PlannerOptions, "with_settings", refuse)
    with pytest.raises(MissionError) as caught:
        _plan_options("  option rounds = 0\n")
    assert caught.value.message == "rounds must be at least 1"
    assert (caught.value.span.line, caught.value.span.column) == (8, 19)


# ----------------------------------------------------------------------------- reserved names

@pytest.mark.parametrize(("declaration", "column"), [
    ("param robustness = 1", 7),
    ("region energy = box center (0, 0, 1) m size (1, 1, 1) m", 8),
    ("frame robustness at (0, 0, 0) m", 7),
    ("energy := speed <= 1 m/s", 1),
])
def test_reserved_names_cannot_be_declared(declaration, column):
    text = _PLANNED.replace("plan\n", f"{declaration}\nplan\n")
    with pytest.raises(ReservedNameError, match="is reserved") as caught:
        compile_text(text)
    assert (caught.value.span.line, caught.value.span.column) == (6, column)


# ----------------------------------------------------------------------------- deep formulas
# Deep formulas are legitimate up to `limits.MAX_DEPTH` levels; every backend walks them.

DEEP_HEAD = ("mission deep\nhorizon 10 s\nstep 0.1 s\nextend hold\n"
             "region goal = box center (3, 0, 1) m size (0.6, 0.6, 0.6) m\n")
# x goes from 0 to 5 m over the 101 samples: `position.x >= 1 m` has robustness x_k - 1
RAMP = {"p_x": np.linspace(0.0, 5.0, 101), "p_y": np.zeros(101), "p_z": np.ones(101)}
BASE = "position.x >= 1 m"


def _nested(prefix: str, levels: int) -> str:
    """``levels`` operators ``prefix (`` around the base predicate (one more level)."""
    return prefix * levels + BASE + ")" * levels


# (formula at exactly MAX_DEPTH levels, its robustness on RAMP by hand)
AT_THE_LIMIT = {
    # an odd number of negations: -(x_0 - 1)
    "not": (_nested("not (", MAX_DEPTH - 1), 1.0),
    # next^99 reads sample 99: x_99 - 1
    "next": (_nested("next (", MAX_DEPTH - 1), 5.0 * 99 / 100 - 1.0),
    # each always[0, 0.1 s] widens the window by one sample; the minimum is at k = 0
    "always": (_nested("always[0 s, 0.1 s] (", MAX_DEPTH - 1), -1.0),
    # eventually over 99 samples: the maximum x_99 - 1
    "eventually": (_nested("eventually[0 s, 0.1 s] (", MAX_DEPTH - 1), 5.0 * 99 / 100 - 1.0),
    # 98 additions of 0 m inside one comparison (the comparison is the 100th level)
    "arithmetic": ("position.x " + "+ 0 m " * (MAX_DEPTH - 1) + ">= 1 m", -1.0),
}


@pytest.mark.parametrize("kind", sorted(AT_THE_LIMIT))
def test_a_formula_at_the_depth_limit_goes_through_every_backend(kind):
    text, expected = AT_THE_LIMIT[kind]
    mission = compile_text(DEEP_HEAD + f"spec := {text}\ncritical := {BASE}\n")
    assert mission_robustness(mission, RAMP) == pytest.approx(expected)
    assert mission_margins(mission, RAMP) is not None
    again = compile_text(unparse(mission.source), "<again>").source
    assert again.spec == mission.source.spec
    assert hash(normalize(again.spec, 0.1)) == hash(mission.formula)


def test_one_level_beyond_the_limit_is_an_error_at_the_first_too_deep_operator():
    text = _nested("not (", MAX_DEPTH)
    with pytest.raises(FormulaDepthError) as caught:
        compile_text(DEEP_HEAD + f"spec := {text}\n")
    error = caught.value
    assert error.message == f"the formula nests {MAX_DEPTH + 1} levels deep; the limit is " \
        f"{MAX_DEPTH}"
    # the (MAX_DEPTH + 1)-th `not`, after `spec := ` (8 characters) and MAX_DEPTH `not (`
    assert (error.span.line, error.span.column) == (6, 9 + 5 * MAX_DEPTH)


def test_a_flat_chain_of_500_ands_is_one_conjunction():
    chain = " and ".join(f"position.x >= {i} m" for i in range(500))
    mission = compile_text(DEEP_HEAD + f"spec := {chain}\n")
    assert isinstance(mission.source.spec, ir.And) and len(mission.source.spec.args) == 500
    # the minimum over i of x_0 - i
    assert mission_robustness(mission, RAMP) == pytest.approx(-499.0)


def test_a_flat_chain_of_5000_ors_is_one_disjunction():
    chain = " or\n".join(f"position.x >= {i} m" for i in range(5000))
    mission = compile_text(DEEP_HEAD + f"spec := {chain}\n")
    assert isinstance(mission.source.spec, ir.Or) and len(mission.source.spec.args) == 5000


def test_a_thousand_parentheses_are_no_nesting():
    mission = compile_text(DEEP_HEAD + "spec := " + "(" * 1000 + BASE + ")" * 1000 + "\n")
    assert mission_robustness(mission, RAMP) == pytest.approx(-1.0)


# ----------------------------------------------------------------------------- display


@pytest.mark.parametrize(("value", "dimension", "text"), [
    (0.30000000000000004, VELOCITY, "0.3 m/s"),
    (0.5235987755982988, ANGLE, "30 deg"),
    (1 / 3, DIMENSIONLESS, "0.333333"),
    (-0.0, VELOCITY, "0 m/s"),
    (123456789.0, DIMENSIONLESS, "1.23457e+08"),
])
def test_values_display_with_six_significant_digits(value, dimension, text):
    assert display_quantity(value, dimension) == text


def test_check_prints_params_as_a_user_reads_them(specs, capsys):
    assert main(["check", str(specs / "handover.stl"), "--set", "v_max=0.1 m/s + 0.2 m/s"]) \
        == 0
    out = capsys.readouterr().out
    assert "v_max=0.3 m/s" in out and "gamma=30 deg" in out
    assert "vel := speed <= 0.3 m/s scale 0.1 m/s" in out
    assert "abs(wrap(yaw - course)) <= 30 deg" in out


@pytest.mark.parametrize("predicate", [
    "position.x >= -1 m", "position.x >= -0 m", "position.x + -2.5 m >= 0 m",
    "speed <= (-(-0.3 m/s))", "position.x >= low", "position.x * low >= -0 m^2",
])
def test_negative_constants_print_back_to_the_same_mission(predicate):
    mission = compile_text(DEEP_HEAD + f"param low = -1 m\nspec := {predicate}\n")
    assert compile_text(unparse(mission.source)).source == mission.source


def test_a_polytope_with_unit_normals_prints_back_to_the_same_mission():
    region = ("region wall = polytope (1, 1, 0) <= 1 m, (-1, 0, 0) <= 1 m, (0, -1, 0) <= 1 m, "
              "(0, 0, 1) <= 1 m, (0, 0, -1) <= 1 m\n")
    mission = compile_text(DEEP_HEAD + region + "spec := position outside wall\n")
    assert compile_text(unparse(mission.source)).source == mission.source


def test_the_mission_hash_follows_the_vehicle_file_not_its_location(specs, tmp_path):
    # a cached plan is found by this hash: an edited vehicle must not find the old plan,
    # the same files in another checkout must
    def copy_to(folder, mass):
        (folder / "vehicles").mkdir(parents=True)
        text = (specs / "vehicles" / "tilted_hexarotor.toml").read_text()
        assert "mass = 2.25 " in text
        (folder / "vehicles" / "tilted_hexarotor.toml").write_text(
            text.replace("mass = 2.25 ", f"mass = {mass} "))
        (folder / "handover.stl").write_text((specs / "handover.stl").read_text())
        return load_mission(folder / "handover.stl").content_hash

    shipped = load_mission(specs / "handover.stl").content_hash
    assert copy_to(tmp_path / "elsewhere", 2.25) == shipped
    assert copy_to(tmp_path / "heavier", 2.5) != shipped
