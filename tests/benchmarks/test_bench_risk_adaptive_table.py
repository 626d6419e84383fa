"""The README's levels x T table from a cell's samples.parquet (bench_risk_adaptive
--table K): each cell on its first K poses."""

from __future__ import annotations

import pandas as pd
import pytest

from benchmarks.bench_risk_adaptive import markdown_table, table_row
from stlmission.experiments.risk.replans import KEPT_MESSAGE


def _samples() -> pd.DataFrame:
    # 5 poses: the plan kept in two, one start_violates, one re-plan verified, one short
    return pd.DataFrame({
        "robustness": [0.3, -0.1, 0.25, -0.4, 0.1],
        "closed_robustness": [0.3, 0.4, 0.25, -0.4, 0.1],
        "success": [True, True, True, False, False],
        "cause": ["", "", "", "start_violates", ""],
        "message": [KEPT_MESSAGE, "verified", KEPT_MESSAGE, "kept: no continuation", "x"],
        "replan_cpu_time": [0.0, 0.5, 0.0, 0.0, 2.0]})


def test_a_row_counts_on_the_first_poses_only():
    row = table_row(_samples(), 4)
    assert row["K"] == 4
    assert row["open"] == pytest.approx(0.5) and row["closed"][0] == pytest.approx(0.25)
    assert row["closed"][1] < 0.25 < row["closed"][2]
    assert (row["start_violates"], row["proven_unsatisfiable"], row["fell_short"]) == (1, 0, 0)
    assert row["verified"] == pytest.approx(0.75)
    assert row["solved"] == 2 and row["cpu_s"] == pytest.approx(0.5)


def test_the_table_takes_cells_with_enough_poses(tmp_path):
    _samples().to_parquet(tmp_path / "p2_hum_attitude_mean_T5_K5.parquet")
    _samples().iloc[:3].to_parquet(tmp_path / "p1_hum_attitude_mean_T0_K3.parquet")
    lines = markdown_table(tmp_path, 4).splitlines()
    assert len(lines) == 3  # header, rule, the one cell with >= 4 poses
    assert lines[2].startswith("| 2 (0.25 m^2) | 5 s | 0.500 | 0.250 [")
