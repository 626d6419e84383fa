"""A plan folder is flown and scored only for the mission it was made for, and only when its
two files are of one plan (`experiments.risk.plan_folder`): `simulate --plan DIR` checks it
as `risk --plan DIR` does, with the same `--allow-mismatch`; the mismatch names the params
as `--set` takes them; `simulate --seed` is checked up front."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.ndimage import gaussian_filter1d

from stlmission.experiments.cli.main import main
from stlmission.mission import load_mission
from stlmission.runtime.simulate import record_reference
from tests.support.paths import SPECS

HANDOVER = SPECS / "handover.stl"
PLAN_ID = "made-by-hand-0001"


def _plan_folder(folder: Path, trajectory_plan_id: str = PLAN_ID) -> Path:
    """A plan folder as `stlmission plan` writes it: trajectory.parquet with its plan_id
    column, plan.parquet with the plan_id, the mission hash, path and params."""
    mission = load_mission(HANDOVER)
    table = pd.read_csv(SPECS / "examples" / "handover_trajectory.csv")
    table["yaw"] = gaussian_filter1d(np.unwrap(table["yaw"]), 5, mode="nearest")
    folder.mkdir(parents=True)
    trajectory = record_reference(mission.compiled, table)
    trajectory["plan_id"] = trajectory_plan_id
    trajectory.to_parquet(folder / "trajectory.parquet")
    summary = {"mission_hash": mission.content_hash, "mission": "specs/handover.stl",
               **{f"param_{name}": value for name, value in mission.params.items()},
               "plan_id": PLAN_ID}
    pd.DataFrame([summary]).to_parquet(folder / "plan.parquet")
    return folder


@pytest.fixture(scope="module")
def plan(tmp_path_factory) -> Path:
    return _plan_folder(tmp_path_factory.mktemp("plans") / "plan")


@pytest.fixture(scope="module")
def mixed(tmp_path_factory) -> Path:
    """A folder whose trajectory is of another plan than its summary (a `plan` killed
    between its two writes)."""
    return _plan_folder(tmp_path_factory.mktemp("plans") / "mixed", "another-plan-0002")


def _simulate(mission: Path, plan: Path, out: Path, *extra: str) -> int:
    return main(["simulate", str(mission), "--plan", str(plan), "--out", str(out),
                 "--no-figures", "--no-replan", *extra])


# -- simulate checks the plan's mission (item 1) --------------------------------------------


def test_simulate_refuses_a_plan_made_for_other_params(plan, tmp_path, capsys):
    assert _simulate(HANDOVER, plan, tmp_path / "o", "--set", "approach=front") == 2
    assert capsys.readouterr().err == (
        "stlmission: error: the plan was made for other params: approach = left in the "
        "plan, front here (give the plan's --set values, or --allow-mismatch to fly it "
        "anyway)\n")
    assert not (tmp_path / "o").exists()


def test_simulate_refuses_a_plan_of_another_mission(plan, tmp_path, capsys):
    tool = SPECS / "handover_tool.stl"
    assert _simulate(tool, plan, tmp_path / "o") == 2
    err = capsys.readouterr().err
    assert err.startswith("stlmission: error: the plan was made for mission hash "
                          f"{load_mission(HANDOVER).content_hash} (specs/handover.stl), the "
                          f"mission as loaded ({tool}) has ")
    assert err.endswith("(its text or vehicle differs, not its params) (plan this mission, "
                        "or --allow-mismatch to fly it anyway)\n")
    assert not (tmp_path / "o").exists()


def test_simulate_flies_a_mismatched_plan_with_allow_mismatch_and_says_so(plan, tmp_path,
                                                                         capsys):
    out = tmp_path / "o"
    assert _simulate(HANDOVER, plan, out, "--set", "approach=front", "--allow-mismatch") in (0,
                                                                                         1)
    assert capsys.readouterr().err == (
        "stlmission: note: the plan was made for other params: approach = left in the "
        "plan, front here; flown anyway (--allow-mismatch)\n")
    assert (out / "summary.json").exists()


def test_simulate_flies_its_own_plan_folder_without_a_note(plan, tmp_path, capsys):
    assert _simulate(HANDOVER, plan, tmp_path / "o", "--set", "approach=left") == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    assert f"flew {plan / 'trajectory.parquet'}" in captured.out


# -- the two files of a folder are of one plan (item 3) -------------------------------------


def _mixed_error(mixed: Path) -> str:
    return (f"stlmission: error: {mixed / 'trajectory.parquet'} holds plan_id "
            f"'another-plan-0002', but {mixed / 'plan.parquet'} is the summary of plan_id "
            f"'{PLAN_ID}': the two files are of different plans (a `stlmission plan` stopped "
            "between its two writes?); plan again into this folder\n")


def test_risk_refuses_a_folder_whose_trajectory_is_of_another_plan(mixed, tmp_path, capsys):
    assert main(["risk", str(HANDOVER), "--plan", str(mixed), "--samples", "5", "--out",
                 str(tmp_path / "risk")]) == 2
    assert capsys.readouterr().err == _mixed_error(mixed)
    assert not (tmp_path / "risk").exists()


def test_simulate_refuses_a_folder_whose_trajectory_is_of_another_plan(mixed, tmp_path,
                                                                       capsys):
    assert _simulate(HANDOVER, mixed, tmp_path / "o") == 2
    assert capsys.readouterr().err == _mixed_error(mixed)
    assert not (tmp_path / "o").exists()


def test_risk_records_the_plan_it_scored(plan, tmp_path):
    out = tmp_path / "risk"
    assert main(["risk", str(HANDOVER), "--plan", str(plan), "--samples", "5", "--out",
                 str(out)]) == 0
    assert set(pd.read_parquet(out / "risk.parquet")["plan_id"]) == {PLAN_ID}


# -- the mismatch names params as --set takes them (item 12) --------------------------------


def test_the_mismatch_shows_values_with_their_units(plan, tmp_path, capsys):
    argv = ["risk", str(HANDOVER), "--plan", str(plan), "--samples", "5", "--out",
            str(tmp_path / "risk"), "--set", "gamma=40 deg", "--set", "v_max=0.5 m/s"]
    assert main(argv) == 2
    assert capsys.readouterr().err == (
        "stlmission: error: the plan was made for other params: gamma = 30 deg in the plan, "
        "40 deg here; v_max = 0.4 m/s in the plan, 0.5 m/s here (give the plan's --set "
        "values, or --allow-mismatch to score it anyway)\n")
    # the advice can be followed: the values as printed are accepted by --set
    assert main([*argv[:-4], "--set", "gamma=30 deg", "--set", "v_max=0.4 m/s"]) == 0
    assert "note" not in capsys.readouterr().err


# -- simulate's numbers (item 14) -----------------------------------------------------------


@pytest.mark.parametrize(("flag", "message"), [
    ("--seed", "--seed must be a non-negative integer, got -1"),
    ("--random-gusts", "--random-gusts must be a non-negative integer, got -1"),
])
def test_simulate_refuses_a_negative_count_naming_the_flag(plan, tmp_path, capsys, flag,
                                                           message):
    assert _simulate(HANDOVER, plan, tmp_path / "o", flag, "-1") == 2
    assert capsys.readouterr().err == f"stlmission: error: {message}\n"
    assert not (tmp_path / "o").exists()
