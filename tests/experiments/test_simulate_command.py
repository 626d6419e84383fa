"""`stlmission simulate` end to end on a recorded stand-in plan."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.ndimage import gaussian_filter1d

from stlmission.experiments.cli.main import main
from stlmission.experiments.trajectory_grid import read_mission_trajectory
from stlmission.mission import load_mission
from stlmission.runtime.simulate import record_reference
from tests.experiments.viewer.flights import handover, planned_handover
from tests.support.paths import SPECS


def _plan(tmp_path: Path) -> Path:
    mission = load_mission(SPECS / "handover.stl")
    table = pd.read_csv(SPECS / "examples" / "handover_trajectory.csv")
    table["yaw"] = gaussian_filter1d(np.unwrap(table["yaw"]), 5, mode="nearest")
    plan = tmp_path / "plan"
    plan.mkdir()
    record_reference(mission.compiled, table).to_parquet(plan / "trajectory.parquet")
    return plan


def test_simulate_writes_tables_and_figures(tmp_path, capsys):
    plan = _plan(tmp_path)
    out = tmp_path / "out"
    code = main(["simulate", str(SPECS / "handover.stl"), "--plan", str(plan), "--disturbance",
                 str(SPECS / "disturbances" / "gust_toward_obstacle.toml"), "--out", str(out)])
    assert code == 0
    text = capsys.readouterr().out
    assert "robustness" in text and "summary:" in text and "solve_time_p50_ms" in text
    replans = pd.read_parquet(out / "replans.parquet")
    assert {"time", "reason", "deviation", "rho_hat_before", "rho_hat_after", "solve_time",
            "iterations", "status", "fallback"} <= set(replans.columns)
    assert len(replans) >= 1
    flight = pd.read_parquet(out / "flight.parquet")
    assert {"t", "p_x", "ref_p_x", "nom_p_x", "rho_hat", "segment"} <= set(flight.columns)
    assert (out / "flight.png").exists() and (out / "solve_times.png").exists()


def test_simulate_usage_errors(tmp_path, capsys):
    plan = _plan(tmp_path)
    bad = tmp_path / "bad.toml"
    bad.write_text("[[gust]]\nforce = [1, 2, 3]\nstart = -1\nduration = 1\n")
    code = main(["simulate", str(SPECS / "handover.stl"), "--plan", str(plan),
                 "--disturbance", str(bad), "--out", str(tmp_path / "o")])
    assert code == 2
    assert "gust[0].start: must not be negative" in capsys.readouterr().err
    code = main(["simulate", str(SPECS / "handover.stl"), "--plan", str(plan),
                 "--gust", "1,2", "--out", str(tmp_path / "o")])
    assert code == 2
    code = main(["simulate", str(SPECS / "handover.stl"), "--plan", str(plan),
                 "--runtime", "replanner.nope=1", "--out", str(tmp_path / "o")])
    assert code == 2
    assert "no such key" in capsys.readouterr().err


@pytest.fixture(scope="module")
def plan(tmp_path_factory) -> Path:
    return _plan(tmp_path_factory.mktemp("simulate"))


def _simulate(plan: Path, out: Path, *extra: str) -> int:
    return main(["simulate", str(SPECS / "handover.stl"), "--plan", str(plan), "--out",
                 str(out), "--no-figures", *extra])


def _strict(text: str) -> dict:
    def refuse(constant: str) -> None:
        raise ValueError(f"not JSON: {constant}")

    return json.loads(text, parse_constant=refuse)


def test_a_plan_that_ends_before_the_horizon_is_refused_before_flying(plan, tmp_path,
                                                                      capsys):
    short = tmp_path / "short.parquet"
    pd.read_parquet(plan / "trajectory.parquet").iloc[:100].to_parquet(short)
    assert _simulate(short, tmp_path / "o") == 2
    err = capsys.readouterr().err
    assert err.startswith(f"stlmission: error: {short}: too short")
    assert not (tmp_path / "o" / "summary.json").exists()


@pytest.mark.parametrize("column", ["xi_1", "omega_x", "u_2"])
def test_a_nan_in_a_column_the_flight_reads_is_refused_before_flying(plan, tmp_path, capsys,
                                                                     column):
    # the formula reads neither the rotor forces nor the body rates, but the flight does:
    # a NaN there was flown as it was (a trigger and a recovery that no plan asked for)
    table = pd.read_parquet(plan / "trajectory.parquet")
    table.loc[50, column] = float("nan")
    bad = tmp_path / "bad.parquet"
    table.to_parquet(bad)
    assert _simulate(bad, tmp_path / "o") == 2
    assert capsys.readouterr().err == (
        f"stlmission: error: {bad}: row 51 (t = 5 s): column '{column}' is empty or NaN; a "
        "trajectory's values must be finite numbers\n")
    assert not (tmp_path / "o" / "summary.json").exists()


def test_a_nan_gust_is_bad_input(plan, tmp_path, capsys):
    assert _simulate(plan, tmp_path / "o", "--gust", "nan,0,0,1,1") == 2
    assert capsys.readouterr().err == (
        "stlmission: error: --gust nan,0,0,1,1: gust[0].force: expected 3 finite numbers, "
        "got [nan, 0.0, 0.0]\n")


def test_a_gust_of_a_million_newtons_is_refused_with_the_limit(plan, tmp_path, capsys):
    assert _simulate(plan, tmp_path / "o", "--gust", "1e6,0,0,1,1") == 2
    err = capsys.readouterr().err
    assert "gust[0].force: 1e+06 N is beyond the physical range of this flight, 220.7 N" in err


def test_a_diverged_flight_fails_and_says_when(plan, tmp_path, capsys):
    out = tmp_path / "o"
    assert _simulate(plan, out, "--gust", "0,0,200,1,5", "--no-replan") == 1
    assert "DIVERGED at t=1.2" in capsys.readouterr().out
    summary = _strict((out / "summary.json").read_text())
    assert summary["status"] == "diverged"
    assert 1.0 < summary["diverged_at"] < 1.5
    assert summary["reason"].startswith("the speed")
    flight = pd.read_parquet(out / "flight.parquet")
    assert flight["t"].max() < summary["diverged_at"]


def test_summary_json_of_a_quiet_flight_is_strict_json(plan, tmp_path):
    out = tmp_path / "o"
    assert _simulate(plan, out, "--no-replan") == 0
    summary = _strict((out / "summary.json").read_text())
    assert summary["status"] == "completed"
    assert summary["diverged_at"] is None and summary["solve_time_max_ms"] is None


@pytest.mark.parametrize(("flags", "sentence"), [
    (["--set", "nosuch=1"], "--set nosuch: the mission has no param 'nosuch'"),
    (["--runtime", "replanner.nope=1"], "--runtime replanner.nope: no such key"),
    (["--set", "replanner.t_c=0.2"], "--set replanner.t_c: mission params have no dots; "
                                     "a runtime setting is --runtime replanner.t_c=VALUE"),
    (["--param", "approach=left"], "--param approach=left: that flag was removed; mission "
                                   "params are --set NAME=VALUE"),
    (["--runtime", "monitor.zeta=inf"],
     "--runtime monitor.zeta=inf: expected a finite number, got inf"),
])
def test_one_flag_convention(plan, tmp_path, capsys, flags, sentence):
    assert _simulate(plan, tmp_path / "o", *flags) == 2
    err = capsys.readouterr().err
    assert sentence in err
    assert err.count(flags[0] + " ") == 1


def test_an_adopted_mission_replan_is_written_as_a_trajectory_table(tmp_path, capsys):
    # the worker steps 0.6 m aside at t = 2 s: the mission is re-planned and adopted, and
    # the re-plan the vehicle flew is written beside the flight, a table --plan reads (the
    # re-plan's budget on the CPU clock and IPOPT's wall limit raised: a loaded machine
    # adopts the same re-plan)
    mission = handover()
    plan = tmp_path / "plan"
    plan.mkdir()
    planned_handover().to_parquet(plan / "trajectory.parquet")
    out = tmp_path / "out"
    code = main(["simulate", str(SPECS / "handover.stl"), "--plan", str(plan),
                 "--disturbance", str(SPECS / "disturbances" / "worker_steps_aside.toml"),
                 "--runtime", "worker.planner_max_wall_time=600",
                 "--runtime", "replanner.budget_clock=cpu", "--no-figures",
                 "--out", str(out)])
    assert code == 0
    events = pd.read_parquet(out / "replans.parquet")
    [index] = events.index[(events["kind"] == "mission") & (events["status"] == "adopted")]
    path = out / f"mission_plan_{index}.parquet"
    assert f"mission_plan_{index}.parquet" in capsys.readouterr().out
    replan, note = read_mission_trajectory(path, mission)
    assert note is None  # on the mission's grid as written, nothing resampled
    np.testing.assert_allclose(replan["t"], mission.compiled.step
                               * np.arange(mission.compiled.steps + 1), atol=1e-9)
    # from its junction on it is a plan for where the worker went: away from the old one
    later = replan["t"].to_numpy() >= events.loc[index, "t_start"] - 1e-9
    old = planned_handover()[["p_x", "p_y", "p_z"]].to_numpy()[later]
    assert np.linalg.norm(replan[["p_x", "p_y", "p_z"]].to_numpy()[later] - old, axis=1).max() \
        > 0.3
    assert len(list(out.glob("mission_plan_*.parquet"))) == 1  # one adopted re-plan
