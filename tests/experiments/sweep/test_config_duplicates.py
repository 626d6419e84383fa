"""A config that would give the same cells twice, merge two flights or two risk levels
under one name, or fail in every cell is a `SweepConfigError` when it is read, at the
file, line and key, in one sentence: duplicate axis values, a mission named twice, two
flights of one name, two levels of one name, an unknown ``[plan]`` key of the real
stages (and an invalid planner option).

Every config is a real file in ``tmp_path`` read by the real loader (or ``--dry-run``).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from stlmission.experiments.cli.main import main
from stlmission.experiments.sweep.config import (
    SweepConfigError,
    expand_cells,
    load_sweep_config,
)
from tests.support.paths import ROOT, SPECS

MISSION = SPECS / "handover.stl"
STANDINS = ROOT / "tests" / "support" / "sweep_standins.py"
GUST = "[[gust]]\nforce = [0.0, -14.0, 0.0]\nstart = 2.0\nduration = 1.5\n"
HEAD = f'[sweep]\nmissions = ["{MISSION}"]\nstages = "{STANDINS}:StandInStages"\n'


def _error(path: Path, text: str) -> SweepConfigError:
    path.write_text(text)
    with pytest.raises(SweepConfigError) as caught:
        load_sweep_config(path)
    error = caught.value
    assert error.span is not None and error.span.file == str(path)
    assert "\n" not in error.message and str(error).startswith(f"{path}:{error.span.line}:")
    return error


@pytest.mark.parametrize(("body", "line", "words"), [
    ("[plan]\nenergy_weight = [0.5, 0.5]\n", 5, "plan.energy_weight: lists a value twice (0.5)"),
    ("[plan]\nenergy_weight = [0, 0.0]\n", 5, "plan.energy_weight: lists a value twice (0.0)"),
    ('[plan]\nmethod = ["exact", "smooth", "exact"]\n', 5,
     'plan.method: lists a value twice ("exact")'),
    ("[plan]\noptions = [{nlp_substeps = 3}, {nlp_substeps = 3}]\n", 5,
     "plan.options: lists a value twice ({nlp_substeps = 3})"),
    ("[[zip]]\nT_vr = [\"5 s\", \"4 s\", \"5 s\"]\nT_ap = [\"4 s\", \"5 s\", \"4 s\"]\n", 4,
     "zip.0: lists a combination twice (T_vr = \"5 s\", T_ap = \"4 s\")"),
    ("[risk]\nbetas = [0.9, 0.9]\n", 5, "risk.betas: lists a value twice (0.9)"),
    ("[risk]\nposition_variances = [0.125, 0.125]\n", 5,
     "risk.position_variances: lists a value twice (0.125)"),
    ("[risk]\nposition_variances = [0.1, 0.1000001, 0.75]\n", 5,
     "risk.position_variances: 0.1 and 0.1000001 both give the level name 'var0.1'"),
])
def test_a_value_listed_twice_is_an_error_at_its_key(tmp_path: Path, body: str, line: int,
                                                     words: str) -> None:
    error = _error(tmp_path / "dup.toml", HEAD + body)
    assert error.span.line == line and words in error.message, error.message


def test_the_zip_lists_may_repeat_values_in_different_combinations(tmp_path: Path) -> None:
    # only a repeated combination is a duplicate cell ...
    path = tmp_path / "zip.toml"
    path.write_text(HEAD + '[[zip]]\nT_vr = ["5 s", "5 s"]\nT_ap = ["4 s", "5 s"]\n')
    assert len(expand_cells(load_sweep_config(path))) == 2
    # ... and a repeated one is refused
    error = _error(path, HEAD + '[[zip]]\nT_vr = ["5 s", "5 s"]\nT_ap = ["4 s", "4 s"]\n')
    assert "zip.0: lists a combination twice" in error.message


def test_the_same_mission_by_two_paths_is_an_error(tmp_path: Path) -> None:
    relative = os.path.relpath(MISSION, tmp_path)  # ../../.../specs/handover.stl
    assert (tmp_path / relative).resolve() == MISSION.resolve()
    error = _error(tmp_path / "m.toml", f'[sweep]\nmissions = ["{MISSION}", "{relative}"]\n')
    assert error.span.line == 2
    assert (f"sweep.missions: lists the mission file '{relative}' twice ('{MISSION}' and "
            f"'{relative}' are the same file)") in error.message


def test_two_scenarios_of_one_name_are_an_error_naming_both(tmp_path: Path) -> None:
    (tmp_path / "other").mkdir()
    (tmp_path / "gust.toml").write_text(GUST)
    (tmp_path / "other" / "gust.toml").write_text(GUST.replace("-14.0", "-20.0"))
    error = _error(tmp_path / "two.toml", HEAD + '[plan]\nenergy_weight = [0.0, 0.5]\n'
                   '[flights]\nscenarios = ["gust.toml", "other/gust.toml"]\n')
    assert error.span.line == 7
    assert ("flights.scenarios: 'gust.toml' and 'other/gust.toml' both give a flight named "
            "'gust'") in error.message and "rename one of the files" in error.message


def test_one_scenario_file_listed_twice_is_an_error(tmp_path: Path) -> None:
    (tmp_path / "gust.toml").write_text(GUST)
    error = _error(tmp_path / "twice.toml", HEAD +
                   f'[flights]\nscenarios = ["gust.toml", "{tmp_path / "gust.toml"}"]\n')
    assert "flights.scenarios: lists the disturbance file" in error.message
    assert "are the same file" in error.message


def test_families_of_one_kind_number_their_flights_on(tmp_path: Path) -> None:
    path = tmp_path / "families.toml"
    path.write_text(HEAD + '[flights]\nfamilies = [{kind = "gust", runs = 2}, '
                           '{kind = "worker"}, {kind = "gust", runs = 2}]\n')
    flights = expand_cells(load_sweep_config(path))[0].flights.flights
    assert [f.name for f in flights] == ["gust000", "gust001", "worker000", "gust002",
                                         "gust003"]
    assert [f.ordinal for f in flights] == [0, 1, 2, 3, 4]  # each its own seed


def test_a_scenario_named_like_a_family_flight_is_an_error(tmp_path: Path) -> None:
    (tmp_path / "gust000.toml").write_text(GUST)
    error = _error(tmp_path / "clash.toml", HEAD + '[flights]\nscenarios = ["gust000.toml"]\n'
                   'families = [{kind = "gust", runs = 2}]\n')
    assert error.span.line == 6
    assert ("flights.families.0: its flight 'gust000' has the name of the flight of the "
            "scenario 'gust000.toml'") in error.message


REAL = f'[sweep]\nmissions = ["{MISSION}"]\n[plan]\nenergy_weight = 0.5\n'


@pytest.mark.parametrize(("line", "words"), [
    ("nlp_substeps = 3", "plan.nlp_substeps: unknown key; 'nlp_substeps' is a planner option: "
                         "set it in the options table, options = {nlp_substeps = 3}"),
    ("energy_wieght = 0", "plan.energy_wieght: unknown key (did you mean 'energy_weight'?)"),
    ("options = {nlp_substep = 3}", "plan.options.nlp_substep: unknown planner option "
                                    "(did you mean 'nlp_substeps'?)"),
    ("options = {nlp_substeps = 0}", "plan.options.nlp_substeps: planner option "
                                     "'nlp_substeps' takes an integer >= 1, got 0"),
])
def test_a_plan_key_the_planner_does_not_take_is_an_error_at_load(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], line: str, words: str) -> None:
    path = tmp_path / "plan.toml"
    error = _error(path, REAL + line + "\n")
    assert error.span.line == 5 and words in error.message, error.message
    assert main(["sweep", str(path), "--dry-run"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"{path}:5:") and f" error: {words}" in err
    # a config's own stages read [plan] keys of their own (the stand-ins' `sleep`)
    path.write_text(HEAD + "[plan]\nenergy_weight = 0.5\nsleep = 0.1\n")
    assert expand_cells(load_sweep_config(path))[0].plan_options_dict["sleep"] == 0.1


def test_a_param_the_mission_lacks_is_an_error_at_load(tmp_path: Path) -> None:
    # with the real stages every cell would fail, "unknown param 'aproach'", at run time
    head = f'[sweep]\nmissions = ["{MISSION}"]\n'
    error = _error(tmp_path / "typo.toml", head + '[params]\naproach = ["left", "front"]\n')
    assert (error.span.line, error.message) == (4, (
        "params.aproach: the mission handover.stl has no param 'aproach' (did you mean "
        "'approach'?); its params: T_N, T_ap, T_ho, T_reach, T_vr, approach, f_max, f_min, "
        "gamma, sigma2_xy, v_max, v_moving, w"))
    zipped = _error(tmp_path / "zip.toml", head + '[[zip]]\nT_vr = ["5 s"]\nT_x = ["4 s"]\n')
    assert zipped.span.line == 5  # the T_x line
    assert zipped.message.startswith("zip.0.T_x: the mission handover.stl has no param 'T_x'")
    # a config's own stages read params of their own
    own = tmp_path / "own.toml"
    own.write_text(HEAD + '[params]\naproach = ["left"]\n')
    assert load_sweep_config(own).param_axes
