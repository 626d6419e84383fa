"""Units and value ranges as the front end reads them, and the promise for bad ones: a unit
the language does not know (`1 km`, `1 ft/s`, `1 m/h`, `2 sec`) is "unknown unit" at the
unit, listing the units there are; a reversed range `e in [hi, lo]` of constants is an
error at the range; a missing angle unit suggests `deg`. Each error is one sentence at its
`file:line:col`, the source line with the caret under the offending text, exit status 2.

The golden fixtures `tests/fixtures/bad/unit_unknown*`, `range_reversed` and `rpy_no_unit`
hold the missions; here the whole of what `stlmission check` prints is checked."""

from __future__ import annotations

import re

import pytest

from stlmission.compiler import ir
from stlmission.compiler.language import parse
from stlmission.compiler.language.errors import (
    IntervalError,
    MissionError,
    MissionSyntaxError,
    ParamOverrideError,
    UnitMismatchError,
)
from stlmission.compiler.language.frontend import compile_file, compile_text, parse_formula
from stlmission.compiler.language.units import (
    ACCELERATION,
    ANGLE,
    ANGULAR_VELOCITY,
    DIMENSIONLESS,
    FORCE,
    FREQUENCY,
    LENGTH,
    MASS,
    TIME,
    TORQUE,
    UNIT_SYMBOLS,
    VELOCITY,
    Dimension,
    example_unit,
    parse_unit,
)
from stlmission.experiments.cli.main import main
from tests.support.paths import FIXTURES, SPECS

BAD = FIXTURES / "bad"
HEAD = ("mission m\nhorizon 10 s\nstep 0.1 s\n"
        "region goal = box center (3, 0, 1) m size (0.6, 0.6, 0.6) m\n")
UNITS = "the units are m, cm, mm, s, ms, min, rad, deg, kg, Hz and N"

# fixture -> (line, column, the sentence, the text the caret and its tildes are under)
CASES = {
    "unit_unknown": (5, 38, f"unknown unit 'km'; {UNITS}", "km"),
    "unit_unknown_at_end_of_file": (5, 20, f"unknown unit 'km'; {UNITS}", "km"),
    "unit_unknown_in_quotient": (5, 38, f"unknown unit 'ft'; {UNITS}", "ft"),
    "unit_unknown_after_slash": (5, 40, f"unknown unit 'h'; {UNITS}", "h"),
    "unit_unknown_word": (5, 37, f"unknown unit 'degrees'; {UNITS}", "degrees"),
    "unit_unknown_in_interval": (5, 23, f"unknown unit 'sec'; {UNITS}", "sec"),
    "unit_unknown_of_vector": (5, 26, f"unknown unit 'ft'; {UNITS}", "ft"),
    "range_reversed": (5, 36, "the range [0.4 m/s, 0.1 m/s] has its lower bound above its "
                       "upper bound", "[0.4 m/s, 0.1 m/s]"),
    "rpy_no_unit": (5, 35, "the roll, pitch, yaw of 'f' is an angle: give it a unit, e.g. "
                    "90 deg", "90"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_check_prints_the_sentence_the_line_and_a_caret_under_the_offending_text(case,
                                                                                 capsys):
    line, column, sentence, underlined = CASES[case]
    path = BAD / f"{case}.stl"
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    first, shown, caret = err.splitlines()[:3]
    assert first == f"{path}:{line}:{column}: error: {sentence}"
    assert (BAD / f"{case}.err").read_text().strip() == f"{line}:{column}: error: {sentence}"
    source = path.read_text().splitlines()[line - 1]
    assert shown == f"    {source}"
    assert re.fullmatch(r" *\^~*", caret)
    start = caret.index("^") - 4
    assert start == column - 1
    assert source[start:start + len(caret.strip())] == underlined


def test_the_units_listed_are_the_languages_own():
    with pytest.raises(UnitMismatchError) as caught:
        compile_text(HEAD + "spec := always[0 s, 8 s] (speed <= 1 km)\n")
    listed = caught.value.message.split("the units are ", 1)[1]
    assert re.split(r", | and ", listed) == list(UNIT_SYMBOLS)


@pytest.mark.parametrize(("formula", "column", "unit"), [
    ("x <= 1 km", 8, "km"),
    ("always[0 s, 2 sec] (x <= 1)", 15, "sec"),
    ("x <= 2 N*ft", 10, "ft"),
    ("x <= 1 m/h", 10, "h"),
    ("x <= 1 Nm^2", 8, "Nm"),
])
def test_a_lone_formula_names_the_unknown_unit_at_its_column(formula, column, unit):
    with pytest.raises(UnitMismatchError) as caught:
        parse_formula(formula, signals=["x"], step=1.0)
    span = caught.value.span
    assert caught.value.message == f"unknown unit '{unit}'; {UNITS}"
    assert (span.line, span.column, span.end_column) == (1, column, column + len(unit))


@pytest.mark.parametrize(("body", "where", "unit"), [
    ("param d = 1 km.5\nspec := position in goal\n", (5, 13), "km"),
    ("param s2 = 0.1deg25 m^2\nspec := position in goal\n", (5, 15), "deg25"),
    ("region r = box x [0, 1] y [0, 1] z [0, 2] mm2 in f\nspec := position in goal\n",
     (5, 43), "mm2"),
])
def test_an_unknown_unit_is_the_error_rather_than_the_syntax_error_it_leads_to(body, where,
                                                                              unit):
    with pytest.raises(UnitMismatchError) as caught:
        compile_text(HEAD + body)
    assert (caught.value.span.line, caught.value.span.column) == where
    assert caught.value.message == f"unknown unit '{unit}'; {UNITS}"


def test_a_word_where_the_grammar_takes_no_unit_is_the_syntax_error_it_was():
    with pytest.raises(MissionSyntaxError) as caught:
        compile_text(HEAD + "region r = box x [0, 1] yfoo [0, 1]\nspec := position in r\n")
    assert str(caught.value) == "<mission>:5:25: error: unexpected `yfoo`; expected `y`"


def test_an_override_with_an_unknown_unit_says_so():
    with pytest.raises(ParamOverrideError, match=f"--set v_max=1 km/h: unknown unit 'km'; "
                       f"{UNITS}$"):
        compile_file(SPECS / "handover.stl", {"v_max": "1 km/h"})


def test_a_misspelt_name_after_a_unit_gets_a_did_you_mean():
    with pytest.raises(UnitMismatchError) as caught:
        compile_text(HEAD + "param T_max = 5 s\n"
                     "spec := always[0 s, 8 s] (speed <= 10 m/T_mx)\n")
    assert str(caught.value).endswith(f"unknown unit 'T_mx'; {UNITS} (did you mean 'T_max'?)")


# ----------------------------------------------------------------- what still reads as before


def _spec(body: str) -> ir.Formula:
    return compile_text(HEAD + body).source.spec


@pytest.mark.parametrize("written", ["10 m/T", "10 m /T", "10 m/ T", "(10 m)/T"])
def test_a_unit_against_a_param_still_divides_by_it(written):
    params = "param T = 5 s\n"
    assert _spec(f"{params}spec := always[0 s, 8 s] (speed <= {written})\n") == \
        _spec(f"{params}spec := always[0 s, 8 s] (speed <= 10 m / T)\n")


def test_a_unit_against_a_param_keeps_the_precedence_of_the_operators():
    # ((k / 1 m) / T) * T, not k / ((1 m / T) * T)
    params = "param T = 4 s\nparam k = 2 m^2/s\n"
    assert _spec(f"{params}spec := always[0 s, 8 s] (speed <= k / 1 m/T*T)\n") == \
        _spec(f"{params}spec := always[0 s, 8 s] (speed <= ((k / (1 m)) / T) * T)\n")


@pytest.mark.parametrize("body", [
    "param a = 3 spec := position in goal\n",  # a name followed by `:=` is a definition
    "param a = 3 # a comment\nspec := position in goal\n",
    "param a = 3 spec # a comment\n:= position in goal\n",
    "param a = 2\n\nfoo\n:= position in goal\nspec := foo\n",
    "param v_max = 0.4 m/s\nspec := always[0 s, 8 s] (speed in [0, v_max] scale 0.1 m/s)\n",
    "frame f at (1, 2, 3) m rpy (0, 0, 90) deg\nspec := position in goal\n",
    "spec := always[0 s, 8 s] (speed <= 0 U[0 s, 1 s] speed >= 0)\n",
    "spec := always[0 s, 8 s] speed <= 1 m/s and speed >= 0 or position in goal\n",
    "region r = box x [0, 1] y [0, 1] z [0, 1] m in f\nframe f at (0, 0, 0) m\n"
    "spec := position in r\n",
    "spec := always[0 s, 8 s] speed <= 1 m/s\nplan\n  minimize 0.5 * energy - robustness\n"
    "  robustness >= 0.2\n  smoothing 10\n  method exact\n  option nlp_substeps = 3\n",
])
def test_words_after_numbers_that_are_no_units_still_parse(body):
    compile_text(HEAD + body)


def test_a_name_on_the_line_after_a_number_is_no_unit():
    # a missing `:` in the next declaration is reported as before, not as a unit 'ws'
    with pytest.raises(MissionSyntaxError) as caught:
        compile_text(HEAD + "param T = 5\nws = position in goal\n")
    assert str(caught.value) == "<mission>:6:4: error: unexpected `=`; expected `:=`"


def test_every_shipped_mission_still_compiles():
    missions = sorted(SPECS.rglob("*.stl"))
    assert len(missions) >= 4
    for path in missions:
        compile_file(path)


def test_no_keyword_of_the_grammar_reads_as_a_unit():
    lark = parse._parser()
    unit = next(t for t in lark.terminals if t.name == "UNIT").pattern.to_regexp()
    keywords = set()
    for terminal in lark.terminals:
        pattern = terminal.pattern
        if pattern.type == "str" and re.fullmatch(r"[A-Za-z_]\w*", pattern.value):
            keywords.add(pattern.value)
        elif terminal.name not in {"UNIT", "NAME"} and (
                words := re.match(r"\(?([A-Za-z_|]+)\)?\(\?!", pattern.value)):
            keywords.update(words.group(1).split("|"))
    assert {"and", "scale", "rpy", "size", "G", "U", "hold", "position"} <= keywords
    assert [k for k in sorted(keywords) if re.fullmatch(unit, k)] == []


# ----------------------------------------------------------------------------- value ranges


def test_a_reversed_range_of_params_is_an_error_at_the_range():
    with pytest.raises(IntervalError) as caught:
        compile_text(HEAD + "param lo = 1 m/s\n"
                     "spec := eventually[0 s, 8 s] (speed in [lo, lo - 0.5 m/s])\n")
    span = caught.value.span
    assert str(caught.value) == ("<mission>:6:40: error: the range [1 m/s, 0.5 m/s] has its "
                                 "lower bound above its upper bound")
    assert (span.line, span.column, span.end_column) == (6, 40, 58)


def test_an_override_that_reverses_a_range_is_an_error_at_the_range():
    text = (HEAD + "param v_max = 0.4 m/s\n"
            "spec := always[0 s, 8 s] (speed in [0, v_max])\n")
    compile_text(text)
    with pytest.raises(IntervalError, match=r"the range \[0 m/s, -0.1 m/s\] has its lower "
                       "bound above its upper bound") as caught:
        compile_text(text, params={"v_max": "-0.1 m/s"})
    assert (caught.value.span.line, caught.value.span.column) == (6, 36)


def test_a_reversed_angle_range_is_shown_in_degrees():
    with pytest.raises(IntervalError, match=r"the range \[90 deg, 10 deg\] has its lower"):
        compile_text(HEAD + "spec := eventually[0 s, 8 s] (yaw in [90 deg, 10 deg])\n")


@pytest.mark.parametrize("target", ["[0.1 m/s, 0.1 m/s]", "[0, 0.1 m/s]", "[speed, 0.1 m/s]",
                                    "[0.5 m/s, speed]"])
def test_a_range_of_one_value_or_with_a_signal_bound_is_accepted(target):
    _spec(f"spec := eventually[0 s, 8 s] (speed in {target})\n")


# ------------------------------------------------------------------------- suggested units


@pytest.mark.parametrize(("dimension", "unit"), [
    (ANGLE, "deg"), (ANGULAR_VELOCITY, "deg/s"), (ANGLE / TIME**2, "deg/s^2"),
    (LENGTH, "m"), (TIME, "s"), (MASS, "kg"), (VELOCITY, "m/s"), (ACCELERATION, "m/s^2"),
    (FREQUENCY, "Hz"), (FORCE, "N"), (TORQUE, "N*m"),
])
def test_the_suggested_unit_is_the_natural_one_and_parses_back(dimension: Dimension, unit):
    assert example_unit(dimension) == unit
    assert parse_unit(unit)[0] == dimension


def test_a_plain_number_has_no_unit_to_suggest():
    assert example_unit(DIMENSIONLESS) == "(no unit)"


def test_an_angle_override_without_a_unit_suggests_degrees():
    with pytest.raises(ParamOverrideError) as caught:
        compile_file(SPECS / "handover.stl", {"gamma": "30"})
    assert caught.value.message == ("--set gamma=30: 'gamma' is an angle, so the value needs a "
                                    "unit such as deg")


def test_an_angle_compared_with_a_bare_number_suggests_degrees():
    with pytest.raises(MissionError) as caught:
        compile_text(HEAD + "spec := always[0 s, 8 s] (yaw <= 30)\n")
    assert caught.value.message == ("this number needs a unit: the other side is an angle "
                                    "(e.g. deg)")
    assert (caught.value.span.line, caught.value.span.column) == (5, 34)
