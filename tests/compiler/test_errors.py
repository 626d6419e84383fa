"""Malformed missions: each golden fixture names the line, column and sentence expected.

tests/fixtures/bad/<case>.stl sits next to <case>.err, the first line the CLI prints
(without the file name). The CLI must exit 2, show the source line and a caret, and
never a traceback.
"""

import math
import os

import pytest

from stlmission.compiler.language.errors import (
    FormulaArgumentError,
    FormulaDepthError,
    MissionError,
    MissionFileError,
    MissionSyntaxError,
    NumberError,
    ParamOverrideError,
)
from stlmission.compiler.language.frontend import compile_text, parse_formula
from stlmission.compiler.language.limits import MAX_FILE_BYTES, MAX_LINE_CHARACTERS
from stlmission.experiments.cli.main import SHOWN_LINE, main, render_error
from stlmission.mission import load_mission
from tests.support.paths import FIXTURES

BAD = FIXTURES / "bad"
CASES = sorted(p.stem for p in BAD.glob("*.stl"))


def test_there_are_enough_cases():
    assert len(CASES) >= 25


@pytest.mark.parametrize("case", CASES)
def test_error_position_and_sentence(case):
    expected = (BAD / f"{case}.err").read_text().strip()
    with pytest.raises(MissionError) as caught:
        load_mission(BAD / f"{case}.stl")
    error = caught.value
    assert str(error) == f"{BAD / case}.stl:{expected}"
    line, column = (int(v) for v in expected.split(":")[:2])
    assert (error.span.line, error.span.column) == (line, column)


@pytest.mark.parametrize("case", ["unknown_region", "unclosed_interval", "empty_box"])
def test_cli_prints_caret_and_exits_2(case, capsys):
    assert main(["check", str(BAD / f"{case}.stl")]) == 2
    err = capsys.readouterr().err
    first, source, caret = err.splitlines()[:3]
    assert first.endswith((BAD / f"{case}.err").read_text().strip())
    assert "Traceback" not in err
    column = int(first.split(":")[2])
    assert caret.index("^") - 4 == column - 1
    assert source.startswith("    ")


def test_errors_are_collected_and_sorted(tmp_path):
    mission = tmp_path / "two.stl"
    mission.write_text(
        "mission m\nhorizon 10 s\nstep 0.1 s\n"
        "spec := eventually[0 s, 8 s] (position in gaol)\n"
        "region wall = box x [1, 0] y [0, 1] z [0, 1] m\n"
    )
    with pytest.raises(MissionError) as caught:
        load_mission(mission)
    errors = caught.value.errors
    assert [e.span.line for e in errors] == [4, 5]
    assert "unknown region 'gaol'" in str(errors[0])
    assert "region 'wall' is empty" in str(errors[1])


def test_override_with_wrong_unit(specs):
    with pytest.raises(MissionError, match=r"'v_max' is a velocity.*unit such as m/s"):
        load_mission(specs / "handover.stl", {"v_max": "3 s"})


def test_override_of_unknown_param(specs):
    with pytest.raises(MissionError, match=r"no param 'v_mx'.*did you mean 'v_max'"):
        load_mission(specs / "handover.stl", {"v_mx": "0.3 m/s"})


def test_override_choice_not_listed(specs):
    with pytest.raises(MissionError, match="'behind' is not one of left, front, above"):
        load_mission(specs / "handover.stl", {"approach": "behind"})


def test_cli_override_error_exits_2(specs, capsys):
    assert main(["check", str(specs / "handover.stl"), "--set", "v_max=3 s"]) == 2
    assert "Traceback" not in capsys.readouterr().err


# ----------------------------------------------------------------------------- hostile input
# (issue 16: every malformed mission file gives a clear error, never a traceback)

HEAD = ("mission m\nhorizon 10 s\nstep 0.1 s\n"
        "region goal = box center (3, 0, 1) m size (0.6, 0.6, 0.6) m\n")
SPEC = "spec := eventually[0 s, 8 s] (position in goal)\n"


@pytest.mark.parametrize("case", CASES)
def test_every_fixture_exits_2_through_the_cli(case, capsys):
    assert main(["check", str(BAD / f"{case}.stl")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert err.startswith(f"{BAD / case}.stl:")


def test_a_byte_order_mark_is_accepted(tmp_path):
    path = tmp_path / "bom.stl"
    path.write_bytes(b"\xef\xbb\xbf" + (HEAD + SPEC).encode())
    assert load_mission(path).ir.name == "m"


def test_an_included_file_that_is_not_utf8_is_reported_at_its_byte(tmp_path):
    (tmp_path / "part.stl").write_bytes(b"param a = 1\n# na\xefve\n")
    path = tmp_path / "main.stl"
    path.write_text(HEAD + 'include "part.stl"\n' + SPEC)
    with pytest.raises(MissionFileError, match="not UTF-8 text: byte 0xef") as caught:
        load_mission(path)
    span = caught.value.span
    assert (span.file, span.line, span.column) == (str(tmp_path / "part.stl"), 2, 5)


def test_an_included_pipe_is_refused_at_the_include(tmp_path):
    os.mkfifo(tmp_path / "pipe.stl")
    path = tmp_path / "main.stl"
    path.write_text(HEAD + 'include "pipe.stl"\n' + SPEC)
    with pytest.raises(MissionFileError, match="'pipe.stl' is not a regular file") as caught:
        load_mission(path)
    assert (caught.value.span.line, caught.value.span.column) == (5, 1)


def test_an_included_file_over_the_size_limit_is_refused_at_the_include(tmp_path):
    (tmp_path / "big.stl").write_text("#" * MAX_FILE_BYTES + "\n")
    path = tmp_path / "main.stl"
    path.write_text(HEAD + 'include "big.stl"\n' + SPEC)
    with pytest.raises(MissionFileError, match=f"has {MAX_FILE_BYTES + 1} bytes") as caught:
        load_mission(path)
    assert caught.value.span.line == 5


def test_a_mission_file_over_the_size_limit_is_refused(tmp_path):
    path = tmp_path / "big.stl"
    path.write_text(HEAD + SPEC + "#" * MAX_FILE_BYTES + "\n")
    with pytest.raises(MissionFileError, match=f"at most {MAX_FILE_BYTES}"):
        load_mission(path)


def test_a_line_over_the_length_limit_is_refused_at_the_limit(tmp_path):
    path = tmp_path / "long.stl"
    path.write_text(HEAD + SPEC + "#" * (MAX_LINE_CHARACTERS + 5) + "\n")
    with pytest.raises(MissionFileError, match=f"the limit is {MAX_LINE_CHARACTERS}") as caught:
        load_mission(path)
    assert (caught.value.span.line, caught.value.span.column) == (6, MAX_LINE_CHARACTERS + 1)


def test_a_missing_mission_file_is_a_mission_error(tmp_path):
    with pytest.raises(MissionFileError, match="cannot read"):
        load_mission(tmp_path / "absent.stl")


def test_an_override_beyond_the_float_range_names_the_number(specs):
    with pytest.raises(ParamOverrideError, match=r"--set T_N=1e400 s: the number 1e400 is "
                       "not finite"):
        load_mission(specs / "handover.stl", {"T_N": "1e400 s"})


@pytest.mark.parametrize("value", [math.inf, -math.inf, math.nan])
def test_a_non_finite_float_override_is_refused(specs, value):
    with pytest.raises(NumberError, match="not finite"):
        load_mission(specs / "handover.stl", {"w": value})


def test_an_override_error_is_printed_once(specs, capsys):
    assert main(["check", str(specs / "handover.stl"), "--set", "v_max=3 s"]) == 2
    err = capsys.readouterr().err
    assert err.count("error:") == 1


def test_a_long_source_line_is_cut_around_the_caret(tmp_path):
    path = tmp_path / "long.stl"
    padding = " and ".join(["position.x >= 1 m"] * 300)
    path.write_text(HEAD + f"spec := {padding} and position in gaol and {padding}\n")
    with pytest.raises(MissionError) as caught:
        load_mission(path)
    _, source, caret = render_error(caught.value).splitlines()
    assert len(source) <= 4 + 3 + SHOWN_LINE + 3
    assert source.startswith("    ...") and source.endswith("...")
    column = caret.index("^")
    assert source[column:column + 4] == "gaol"


def test_a_too_deep_chain_of_names_is_a_depth_error():
    names = "".join(f"a{i} := not a{i - 1}\n" for i in range(1, 1500))
    with pytest.raises(FormulaDepthError, match="'a100' nests 101 levels deep with the names "
                       "it uses; the limit is 100") as caught:
        compile_text(HEAD + "a0 := position in goal\n" + names + "spec := a1499\n")
    assert caught.value.span.line == 5 + 100


@pytest.mark.parametrize("step", [0, 0.0, -0.1, math.nan, math.inf])
def test_parse_formula_refuses_a_step_that_is_not_positive_and_finite(step):
    with pytest.raises(FormulaArgumentError, match="the step must be positive and finite"):
        parse_formula("always[0 s, 2 s] (x >= 0.5)", signals=["x"], step=step)
    assert issubclass(FormulaArgumentError, ValueError)


def test_when_blocks_nested_beyond_the_limit_are_a_depth_error():
    body = "choice c = a of {a, b}\n" + "when c = a {\n" * 150 + SPEC + "}\n" * 150
    # 150 blocks, then `eventually` and `in`
    with pytest.raises(FormulaDepthError, match=r"the `when` blocks \(with what they hold\) "
                       "nest 152 levels deep") as caught:
        compile_text(HEAD + body)
    # the 101st block, on the 101st `when` line after the head and the choice
    assert caught.value.span.line == 4 + 1 + 101


def test_a_lone_formula_beyond_the_limit_is_a_depth_error():
    with pytest.raises(FormulaDepthError, match="nests 301 levels deep"):
        parse_formula("not (" * 300 + "x >= 0" + ")" * 300, signals=["x"])


def test_an_include_cycle_is_an_error_at_the_include(tmp_path):
    (tmp_path / "a.stl").write_text('include "b.stl"\n')
    (tmp_path / "b.stl").write_text('include "a.stl"\n')
    path = tmp_path / "main.stl"
    path.write_text(HEAD + 'include "a.stl"\n' + SPEC)
    with pytest.raises(MissionFileError, match="includes itself") as caught:
        load_mission(path)
    assert caught.value.span.file == str(tmp_path / "b.stl")


def test_a_chain_of_params_too_long_to_follow_is_an_error_at_its_first_name():
    # declared last-first, so resolving the first one follows the whole chain at once
    chain = "".join(f"param a{i} = a{i - 1} + 1 m\n" for i in range(1000, 0, -1))
    with pytest.raises(FormulaDepthError, match="'a1000' is defined through a chain of names "
                       "too long to follow") as caught:
        compile_text(HEAD + chain + "param a0 = 1 m\nspec := position.x <= a1000\n")
    assert (caught.value.span.line, caught.value.span.column) == (5, 7)


def test_an_error_shows_no_control_characters_and_keeps_the_caret_under_its_column(tmp_path):
    path = tmp_path / "tabs.stl"
    path.write_text(HEAD + '\tinclude "\x1b[31mred"\n' + SPEC)
    with pytest.raises(MissionError) as caught:
        load_mission(path)
    first, source, caret = render_error(caught.value).splitlines()
    assert "\x1b" not in first + source and "\\x1b" in first
    assert source[caret.index("^"):].startswith("include")


# str.splitlines breaks at these too; neither the parser nor an editor does
LINE_LOOKALIKES = ("\x0c", "\x1e", "\x85", "\u2028")


@pytest.mark.parametrize("char", LINE_LOOKALIKES, ids=[f"U+{ord(c):04X}" for c in LINE_LOOKALIKES])
def test_a_line_break_lookalike_in_a_comment_does_not_shift_the_shown_line(char, tmp_path,
                                                                          capsys):
    path = tmp_path / "m.stl"
    path.write_text(f"# a comment{char} that goes on\nmission m\nhorizon 10 q\n")
    assert main(["check", str(path)]) == 2
    first, shown, caret = capsys.readouterr().err.splitlines()[:3]
    assert first.startswith(f"{path}:3:12: error: unknown unit 'q'")
    assert shown == "    horizon 10 q"
    assert caret == " " * 15 + "^"


@pytest.mark.parametrize("char", LINE_LOOKALIKES, ids=[f"U+{ord(c):04X}" for c in LINE_LOOKALIKES])
def test_the_end_of_a_file_is_placed_on_its_last_newline_counted_line(char):
    # found by test_mission_fuzz: the end was placed one line below the file's last
    with pytest.raises(MissionSyntaxError) as caught:
        compile_text(f"#{char} comment\nmission m\ne", "m.stl")
    span = caught.value.span
    assert (span.line, span.column) == (3, 2)


def test_a_crlf_file_shows_its_line_without_the_carriage_return(tmp_path, capsys):
    path = tmp_path / "m.stl"
    path.write_bytes(b"# windows\r\nmission m\r\nhorizon 10 q\r\n")
    assert main(["check", str(path)]) == 2
    first, shown = capsys.readouterr().err.splitlines()[:2]
    assert first.startswith(f"{path}:3:")
    assert shown == "    horizon 10 q"


# ------------------------------------------------- one error where one thing is wrong
# (a vehicle file that does not load, an invalid choice: not a second, false error)

def _errors(path, overrides=None) -> list[MissionError]:
    with pytest.raises(MissionError) as caught:
        load_mission(path, overrides)
    return list(getattr(caught.value, "errors", [caught.value]))


def _mission(tmp_path, vehicle: str, spec: str, extra: str = "") -> object:
    path = tmp_path / "m.stl"
    path.write_text(f'mission m\nvehicle "{vehicle}"\nhorizon 10 s\nstep 0.1 s\n'
                    "region goal = box center (3, 0, 1) m size (0.6, 0.6, 0.6) m\n"
                    f"{extra}spec := eventually[0 s, 8 s] ({spec})\n")
    return path


def test_a_vehicle_that_cannot_lift_itself_is_the_only_error(tmp_path, specs):
    text = (specs / "vehicles" / "tilted_hexarotor.toml").read_text()
    (tmp_path / "weak.toml").write_text(text.replace("force_max = 11.5 ", "force_max = 1.15 "))
    path = _mission(tmp_path, "weak.toml", "position in goal and rotor_speed[2] <= 80 Hz")
    errors = _errors(path)
    assert [str(e) for e in errors] == [
        f"{path}:2:1: error: vehicle file: {tmp_path / 'weak.toml'}: force_max: 6 rotors of "
        "at most 1.15 N cannot lift the weight m g = 22.07 N"]
    assert main(["check", str(path)]) == 2


def test_a_urdf_vehicle_that_does_not_load_is_the_only_error(tmp_path, specs):
    text = (specs / "vehicles" / "tilted_hexarotor_tool.toml").read_text()
    (tmp_path / "tool.toml").write_text(text)  # its URDF is not beside it
    path = _mission(tmp_path, "tool.toml", "tool.position in goal and joint.elbow <= 1 rad")
    errors = _errors(path)
    assert len(errors) == 1 and isinstance(errors[0], MissionFileError)
    assert "urdf: cannot read" in errors[0].message
    assert "no frame of a vehicle" not in str(errors[0])


def test_a_broken_vehicle_of_another_kind_does_not_make_its_signals_unknown(tmp_path, specs):
    text = (specs / "benchmarks" / "vehicles" / "unicycle.toml").read_text()
    (tmp_path / "uni.toml").write_text(text.replace("input_cost = [1e-3, 1e-3]",
                                                    "input_cost = [1.0]"))
    path = tmp_path / "m.stl"
    path.write_text('mission m\nvehicle "uni.toml"\nhorizon 10 s\nstep 0.1 s\n'
                    "region goal = box x [3, 4] y [0, 1] m\n"
                    "spec := eventually[0 s, 8 s] (position in goal and heading <= 1 rad)\n")
    errors = _errors(path)
    assert len(errors) == 1 and "input_cost: expected 2 numbers >= 0" in errors[0].message


def test_real_errors_beside_a_broken_vehicle_are_still_reported(tmp_path, specs):
    text = (specs / "vehicles" / "tilted_hexarotor.toml").read_text()
    (tmp_path / "weak.toml").write_text(text.replace("force_max = 11.5 ", "force_max = 1.15 "))
    path = _mission(tmp_path, "weak.toml", "position in gaol and rotor_speed[2] <= 80 Hz")
    assert [e.message for e in _errors(path)][1:] == ["unknown region 'gaol'"]


def test_rotor_signals_without_a_vehicle_are_still_an_error(tmp_path):
    path = tmp_path / "m.stl"
    path.write_text(HEAD + "spec := eventually[0 s, 8 s] (rotor_speed[1] <= 80 Hz)\n")
    assert [e.message for e in _errors(path)] == [
        "'rotor_speed' needs a vehicle with rotors (a `vehicle` line)"]


def test_an_invalid_choice_is_the_only_error(specs, capsys):
    errors = _errors(specs / "handover.stl", {"approach": "back"})
    assert len(errors) == 1 and isinstance(errors[0], ParamOverrideError)
    assert errors[0].message == "--set approach=back: 'back' is not one of left, front, above"
    assert main(["check", str(specs / "handover.stl"), "--set", "approach=back"]) == 2
    assert "corridor1" not in capsys.readouterr().err


def test_an_invalid_default_choice_is_the_only_error(tmp_path):
    path = tmp_path / "m.stl"
    path.write_text("mission m\nhorizon 10 s\nstep 0.1 s\nchoice side = middle of {left, right}\n"
                    "when side = left {\n  region goal = box x [3, 4] y [0, 1] z [0, 1] m\n}\n"
                    "when side = right {\n  region goal = box x [3, 4] y [2, 3] z [0, 1] m\n}\n"
                    "spec := eventually[0 s, 8 s] (position in goal)\n")
    assert [e.message for e in _errors(path)] == [
        "the default 'middle' is not among the choices (left, right)"]


# ------------------------------------------------------------- the objective's weight

def test_a_negative_energy_weight_from_set_names_the_flag_at_the_param(specs, capsys,
                                                                       tmp_path):
    with pytest.raises(ParamOverrideError) as caught:
        load_mission(specs / "handover.stl", {"w": "-1"})
    assert caught.value.message == ("--set w=-1: the energy weight must be a finite number "
                                    ">= 0, got -1")
    assert (caught.value.span.line, caught.value.span.column) == (21, 7)
    assert main(["plan", str(specs / "handover.stl"), "--set", "w=-1", "--no-figure",
                 "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"{specs / 'handover.stl'}:21:7: error: --set w=-1: the energy "
                          "weight must be a finite number >= 0, got -1\n")
    assert not (tmp_path / "out").exists()


def test_a_zero_energy_weight_is_robustness_only(specs):
    assert load_mission(specs / "handover.stl", {"w": "0"}).ir.plan.energy_weight == 0.0


def test_an_infinite_energy_weight_is_refused_at_the_objective(tmp_path):
    path = tmp_path / "m.stl"
    path.write_text(HEAD + SPEC + "plan\n  minimize energy - 1e-310 * robustness\n")
    with pytest.raises(MissionError, match=r"the energy weight must be a finite number >= 0, "
                       r"got inf") as caught:
        load_mission(path)
    assert (caught.value.span.line, caught.value.span.column) == (7, 12)
