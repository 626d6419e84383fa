"""The sweep's wall time and its split by stage: each cell's runs row times its stages
(`stage_clock`), the findings add them up (`stage_times`), the report and the CLI say
them. The planner and simulator are the stand-ins of ``tests/support/sweep_standins.py``;
the risk analysis, the records and the executor are real."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd
import pytest

from stlmission.experiments.cli.main import main
from stlmission.experiments.sweep import records
from stlmission.experiments.sweep.config import expand_cells, load_sweep_config
from stlmission.experiments.sweep.executors import SerialExecutor
from stlmission.experiments.sweep.findings import compute_findings
from stlmission.experiments.sweep.run import run_sweep
from stlmission.experiments.sweep.stage_clock import CELL_STAGES, StageClock, stage_columns
from stlmission.experiments.sweep.stage_times import stage_sentence, stage_table
from tests.support.paths import ROOT

MISSION = ROOT / "specs" / "handover.stl"
STANDINS = ROOT / "tests" / "support" / "sweep_standins.py"
SLEEP = 0.3  # [s] the stand-in planner's solve


def _config(tmp_path: Path) -> Path:
    path = tmp_path / "timed.toml"
    path.write_text(f"""[sweep]
name = "timed"
missions = ["{MISSION}"]
output = "out"
granularity = "task"
stages = "{STANDINS}:StandInStages"

[params]
approach = "left"

[plan]
energy_weight = 0.5
sleep = {SLEEP}

[risk]
samples = 200
position_variances = [0.125]

[flights]
families = [{{kind = "gust", runs = 2}}]
""")
    return path


@pytest.fixture(scope="module")
def timed_sweep(tmp_path_factory) -> Path:
    """One plan + risk cell and two flight cells, run in this process."""
    folder = tmp_path_factory.mktemp("timed")
    cells = expand_cells(load_sweep_config(_config(folder)))
    out = Path(cells[0].output)
    assert run_sweep(cells, out, SerialExecutor(), progress=False).failed == 0
    return out


def test_every_runs_row_times_each_stage(timed_sweep: Path) -> None:
    runs = records.read_records(timed_sweep, "runs").set_index("part")
    assert set(stage_columns()) <= set(runs.columns)
    assert set(stage_columns()) <= set(records.TIMING_COLUMNS)
    plan, flights = runs.loc["plan"], runs.loc[["flight:gust000", "flight:gust001"]]
    assert plan["plan_time"] >= SLEEP  # the solve happened in the plan cell
    assert plan["risk_time"] > 0 and plan["flights_time"] == 0
    assert (flights["risk_time"] == 0).all() and (flights["flights_time"] > 0).all()
    assert not flights["plan_cached"].eq(False).any()  # flights read the plan
    staged = runs[[f"{stage}_time" for stage in CELL_STAGES]].sum(axis=1)
    assert (staged <= runs["wall_time"]).all()
    assert (runs[[f"{stage}_cpu_time" for stage in CELL_STAGES]] >= 0).all(axis=None)
    assert (runs["cpu_time"] > 0).all()


def test_the_findings_add_up_the_records(timed_sweep: Path) -> None:
    data = {kind: records.read_records(timed_sweep, kind) for kind in records.KINDS}
    findings = compute_findings(data)
    runs = data["runs"]
    table = findings.stages.set_index("stage")
    for stage, name in (("plan", "plans"), ("risk", "risk"), ("flights", "flights")):
        assert table.loc[name, "total_s"] == pytest.approx(runs[f"{stage}_time"].sum())
        assert table.loc[name, "cpu_s"] == pytest.approx(runs[f"{stage}_cpu_time"].sum())
    assert table.loc["risk", "cells"] == 1 and table.loc["flights", "cells"] == 2
    assert table["share"].drop("of which planning (solver)", errors="ignore").sum() == \
        pytest.approx(100.0)
    (sentence,) = [s for s in findings.sentences if s.startswith("The sweep ran")]
    assert sentence.startswith("The sweep ran 3 cells (0 failed) on 1 worker in ")
    assert "plans " in sentence and "risk " in sentence and "flights " in sentence
    assert not any("risk stage's own time" in m for m in findings.missing)


def test_the_report_shows_the_split(timed_sweep: Path) -> None:
    from stlmission.experiments.sweep.report import write_report

    html = write_report(timed_sweep, timed_sweep / "r.html", lambda line: None).read_text()
    summary = html.split('id="summary"', 1)[1].split('id="comparisons"', 1)[0]
    assert "The sweep ran 3 cells (0 failed) on 1 worker in" in summary
    assert "Wall time by stage" in summary and "writing records" in summary


def test_stage_table_by_hand() -> None:
    """Two cells, by hand: a plan + risk cell of 10 s and a flight cell of 5 s."""
    zero = dict.fromkeys(stage_columns(), 0.0)
    runs = pd.DataFrame([
        {**zero, "status": "ok", "worker": "h:1", "wall_time": 10.0, "cpu_time": 9.0,
         "started_at": "2026-01-01T00:00:00.000+00:00", "load_time": 0.5,
         "load_cpu_time": 0.5, "plan_time": 3.0, "plan_cpu_time": 2.0, "risk_time": 6.0,
         "risk_cpu_time": 6.0, "records_time": 0.25, "records_cpu_time": 0.25},
        {**zero, "status": "ok", "worker": "h:2", "wall_time": 5.0, "cpu_time": 4.25,
         "started_at": "2026-01-01T00:00:02.500+00:00", "load_time": 0.5,
         "load_cpu_time": 0.25, "plan_time": 0.5, "plan_cpu_time": 0.5,
         "flights_time": 3.5, "flights_cpu_time": 3.0, "records_time": 0.25,
         "records_cpu_time": 0.25},
    ])
    plans = pd.DataFrame({"cached": [False], "total_time": [2.5]})
    table, wall = stage_table(runs, plans)
    assert wall == 10.0  # 00:00:00 to 00:00:10 (the second cell ends at 7.5 s)
    assert list(table["stage"]) == ["mission load", "plans", "of which planning (solver)",
                                    "risk", "flights", "writing records", "rest of the cell"]
    by = table.set_index("stage")
    assert by.loc["plans", "total_s"] == 3.5 and by.loc["plans", "cells"] == 2
    assert by.loc["plans", "cpu_s"] == 2.5 and by.loc["plans", "max_s"] == 3.0
    assert by.loc["of which planning (solver)", "total_s"] == 2.5
    assert by.loc["risk", "cells"] == 1 and by.loc["risk", "share"] == pytest.approx(40.0)
    assert by.loc["rest of the cell", "total_s"] == pytest.approx(0.25 + 0.25)
    assert by.loc["rest of the cell", "cpu_s"] == pytest.approx(0.25 + 0.25)
    assert stage_sentence(runs, table, wall) == (
        "The sweep ran 2 cells (0 failed) on 2 workers in 10 s wall time; the workers' time "
        "by stage: mission load 1 s, plans 4 s, risk 6 s, flights 4 s, writing records 0 s, "
        "rest of the cell 0 s (15 s summed over the cells, 13 s of it on the CPU).")


def test_records_without_stage_times_are_split_by_cell() -> None:
    runs = pd.DataFrame({"status": ["ok", "ok"], "part": ["plan", "flight:gust000"],
                         "wall_time": [10.0, 4.0]})
    table, wall = stage_table(runs)
    assert list(table["stage"]) == ["plan + risk", "flights"] and math.isnan(wall)
    assert table.set_index("stage").loc["flights", "total_s"] == 4.0


def test_a_stage_that_raises_keeps_its_time() -> None:
    clock = StageClock()
    with pytest.raises(RuntimeError), clock("risk"):
        raise RuntimeError("risk failed")
    columns = clock.columns()
    assert columns["risk_time"] > 0 and columns["plan_time"] == 0.0
    with pytest.raises(ValueError, match="unknown stage 'fly'"), clock("fly"):
        pass


def test_the_cli_prints_the_wall_time_and_the_split(tmp_path: Path, capsys) -> None:
    config = _config(tmp_path)
    code = main(["sweep", str(config), "--workers", "0", "--no-report", "--no-progress"])
    assert code == 0
    line = next(line for line in capsys.readouterr().out.splitlines()
                if line.startswith("time: "))
    assert " wall on 1 worker; by stage (summed over the cells): mission load " in line
    assert ", plans " in line and ", risk " in line and ", flights " in line
