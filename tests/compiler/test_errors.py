"""Malformed missions: each golden fixture names the line, column and sentence expected.

tests/fixtures/bad/<case>.stl sits next to <case>.err, the first line the CLI prints
(without the file name). The CLI must exit 2, show the source line and a caret, and
never a traceback.
"""


import pytest

from stlmission.compiler.language.errors import MissionError
from stlmission.experiments.cli.main import main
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
