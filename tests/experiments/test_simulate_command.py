"""`stlmission simulate` end to end on a recorded stand-in plan."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from scipy.ndimage import gaussian_filter1d

from stlmission.experiments.cli.main import main
from stlmission.mission import load_mission
from stlmission.runtime.simulate import record_reference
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
                 "--set", "replanner.nope=1", "--out", str(tmp_path / "o")])
    assert code == 2
    assert "no such key" in capsys.readouterr().err
