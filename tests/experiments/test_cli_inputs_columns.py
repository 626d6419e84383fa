"""The columns a signal is read from (`experiments.trajectory_grid.mission_columns`,
`compiler.semantics.signals.signal_recipe`): a multirotor's speed is |v| whatever other
columns the table has, a unicycle's is its `speed` column; an arm's joint signals are
their `q_` columns, checked and reported as every other column (docs/cli.md)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from stlmission.experiments.cli.main import main
from stlmission.mission import load_mission
from stlmission.runtime.joint_reference import JointReference
from tests.support.paths import SPECS

HANDOVER = SPECS / "handover.stl"
ARM = SPECS / "handover_arm.stl"
EXAMPLE = SPECS / "examples" / "handover_trajectory.csv"


def _robustness(mission: Path, table: pd.DataFrame, path: Path, capsys) -> tuple[int, str,
                                                                                  str]:
    table.to_csv(path, index=False)
    code = main(["robustness", str(mission), "--trajectory", str(path)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


# -- speed (item 2) -------------------------------------------------------------------------


def test_a_speed_column_does_not_replace_a_multirotors_velocity(tmp_path, capsys):
    table = pd.read_csv(EXAMPLE)
    code, plain, _ = _robustness(HANDOVER, table, tmp_path / "plain.csv", capsys)
    assert code == 0 and plain.startswith("robustness ")
    code, out, err = _robustness(HANDOVER, table.assign(speed=100.0),
                                 tmp_path / "speed.csv", capsys)
    assert (code, out, err) == (0, plain, "")
    mission = load_mission(HANDOVER)
    assert mission.robustness(table.assign(speed=100.0)) == mission.robustness(table)


UNICYCLE = """\
mission slow_unicycle
vehicle "{vehicle}"
horizon 1 s
step 0.1 s
start position (1, 2) m
slow := speed <= 2 m/s
spec := always[0 s, 1 s] slow
"""


def test_a_unicycle_reads_its_speed_column(tmp_path, capsys):
    mission = tmp_path / "unicycle.stl"
    mission.write_text(UNICYCLE.format(
        vehicle=SPECS / "benchmarks" / "vehicles" / "unicycle.toml"))
    t = np.round(np.arange(11) * 0.1, 10)
    table = pd.DataFrame({"t": t, "p_x": 1 + t, "p_y": 2.0 + 0 * t, "heading": 0 * t,
                          "speed": 1.0 + 0.5 * t, "turn_rate": 0 * t})
    code, out, err = _robustness(mission, table, tmp_path / "u.csv", capsys)
    assert (code, err) == (0, "")
    assert out.startswith("robustness 0.5000  (satisfied)")  # 2 - max speed 1.5 m/s
    path = tmp_path / "no_speed.csv"
    code, _, err = _robustness(mission, table.drop(columns="speed"), path, capsys)
    assert code == 2
    assert err.startswith(f"stlmission: error: {path}: the trajectory has no column 'speed'")


# -- an arm's joint columns (item 5) --------------------------------------------------------


@pytest.fixture(scope="module")
def arm_table() -> pd.DataFrame:
    """The handover example's first 12 s at 1.9 m, both joints at 0 rad (a table the arm
    mission scores: robustness -1, the tool never reaches the handover box)."""
    table = pd.read_csv(EXAMPLE).iloc[:121].copy()
    table["p_z"] = 1.9
    for joint in ("shoulder", "elbow"):
        table[f"q_{joint}"] = 0.0
        table[f"qd_{joint}"] = 0.0
        table[f"tau_{joint}"] = 0.0
    return table


def test_the_arm_table_scores(arm_table, tmp_path, capsys):
    code, out, err = _robustness(ARM, arm_table, tmp_path / "arm.csv", capsys)
    assert (code, err) == (1, "")
    assert out.startswith("robustness -1.0000  (VIOLATED)")


@pytest.mark.parametrize(("value", "shown"), [(np.nan, "empty or NaN"), (np.inf, "inf"),
                                              (-np.inf, "-inf")])
def test_a_non_finite_joint_angle_is_named_with_its_row(arm_table, tmp_path, capsys, value,
                                                        shown):
    table = arm_table.copy()
    table.loc[50, "q_shoulder"] = value
    path = tmp_path / "arm.csv"
    assert _robustness(ARM, table, path, capsys)[::2] == (
        2, f"stlmission: error: {path}: row 51 (t = 5 s): column 'q_shoulder' is {shown}; a "
        "trajectory's values must be finite numbers\n")


def test_text_in_a_joint_column_is_named_with_its_row(arm_table, tmp_path, capsys):
    table = arm_table.astype({"q_shoulder": object})
    table.loc[7, "q_shoulder"] = "abc"
    path = tmp_path / "arm.csv"
    assert _robustness(ARM, table, path, capsys)[::2] == (
        2, f"stlmission: error: {path}: row 8: column 'q_shoulder' is 'abc', not a number\n")


def test_a_missing_joint_column_names_the_file(arm_table, tmp_path, capsys):
    path = tmp_path / "arm.csv"
    code, _, err = _robustness(ARM, arm_table.drop(columns="q_elbow"), path, capsys)
    assert code == 2
    assert err.startswith(f"stlmission: error: {path}: the trajectory has no column "
                          "'q_elbow' (its ")


def test_simulate_refuses_a_non_finite_joint_torque_before_flying(arm_table, tmp_path,
                                                                  capsys):
    # the formula reads no torque, the flight does: it is checked like the state columns
    mission = load_mission(ARM)
    from stlmission.runtime.simulate import record_reference

    table = record_reference(mission.compiled, arm_table)
    for joint in ("shoulder", "elbow"):
        table[f"q_{joint}"], table[f"qd_{joint}"] = 0.0, 0.0
        table[f"tau_{joint}"] = 0.0
    table.loc[29, "tau_elbow"] = np.nan
    path = tmp_path / "plan.parquet"
    table.to_parquet(path)
    out = tmp_path / "o"
    assert main(["simulate", str(ARM), "--plan", str(path), "--out", str(out),
                 "--no-figures"]) == 2
    assert capsys.readouterr().err == (
        f"stlmission: error: {path}: row 30 (t = 2.9 s): column 'tau_elbow' is empty or NaN; "
        "a trajectory's values must be finite numbers\n")
    assert not out.exists()


def test_the_joint_reference_names_the_table_column_and_row(arm_table):
    table = arm_table.copy()
    table.loc[29, "qd_elbow"] = np.nan
    with pytest.raises(ValueError) as caught:
        JointReference.from_table(table, ("shoulder", "elbow"), "plan.parquet")
    assert str(caught.value) == ("plan.parquet: row 30 (t = 2.9 s): column 'qd_elbow' is "
                                 "empty or NaN; a trajectory's values must be finite numbers")
    with pytest.raises(ValueError, match=r"^plan\.parquet: the trajectory has no column "
                                         r"'tau_elbow' \(the arm's joints shoulder, elbow\)$"):
        JointReference.from_table(table.drop(columns="tau_elbow"), ("shoulder", "elbow"),
                                  "plan.parquet")
