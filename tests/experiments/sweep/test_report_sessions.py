"""A resumed sweep's wall time and workers: the time cells were running (the union of the
cells' [start, end], not first start to last end across the sessions) and the most cells
running at once (not every worker process that ever ran one). By hand, then a real sweep
resumed after a pause (stand-ins of ``tests/support/sweep_standins.py``)."""

from __future__ import annotations

import html
import re
import time
from pathlib import Path

import pandas as pd
import pytest

from stlmission.experiments.cli.main import main
from stlmission.experiments.sweep.findings import compute_findings
from stlmission.experiments.sweep.records import read_records
from stlmission.experiments.sweep.stage_clock import stage_columns
from tests.support.paths import ROOT

HANDOVER = ROOT / "specs" / "handover.stl"
STANDINS = ROOT / "tests" / "support" / "sweep_standins.py"
PAUSE = 4.0  # [s] between the two sessions


def _runs(cells: list[tuple[str, str, float]]) -> pd.DataFrame:
    """Runs rows (worker, start, wall time [s]), every stage time 0 but the plan's."""
    zero = dict.fromkeys(stage_columns(), 0.0)
    return pd.DataFrame([{**zero, "status": "ok", "worker": worker, "started_at": start,
                          "wall_time": wall, "plan_time": wall, "cpu_time": wall}
                         for worker, start, wall in cells])


def test_two_sessions_by_hand_count_the_running_time_and_the_busiest_moment() -> None:
    """Session 1: one cell of 10 s on worker h:1; 100 s later session 2: one of 5 s on a
    new worker h:2. 15 s of wall time with 1 worker at a time, not 115 s on 2 workers."""
    runs = _runs([("h:1", "2026-01-01T00:00:00.000+00:00", 10.0),
                  ("h:2", "2026-01-01T00:01:50.000+00:00", 5.0)])
    sessions = ("2026-01-01T00:00:00.000+00:00", "2026-01-01T00:01:49.500+00:00")
    findings = compute_findings({"runs": runs}, sessions)
    assert findings.sweep_wall_time == pytest.approx(15.0)
    (sentence,) = [s for s in findings.sentences if s.startswith("The sweep ran")]
    assert sentence.startswith(
        "The sweep ran 2 cells (0 failed) in 2 sessions (resumed), at most 1 at once, in "
        "15 s wall time while cells ran (the pauses between the sessions not counted); ")
    # without sessions (a folder older than sweep.json): the same time and workers
    (sentence,) = [s for s in compute_findings({"runs": runs}).sentences
                   if s.startswith("The sweep ran")]
    assert sentence.startswith("The sweep ran 2 cells (0 failed) on 1 worker in 15 s wall "
                               "time; ")


def test_overlapping_cells_are_the_workers_running_at_once() -> None:
    """Three workers' processes, at most two cells at once; a cell that starts as another
    ends (same millisecond) does not count as running beside it."""
    runs = _runs([("h:1", "2026-01-01T00:00:00.000+00:00", 10.0),
                  ("h:2", "2026-01-01T00:00:02.000+00:00", 3.0),
                  ("h:3", "2026-01-01T00:00:05.000+00:00", 7.0),
                  ("h:2", "2026-01-01T00:00:12.000+00:00", 1.0)])
    findings = compute_findings({"runs": runs})
    assert findings.sweep_wall_time == pytest.approx(13.0)  # [0, 12] and [12, 13]
    (sentence,) = [s for s in findings.sentences if s.startswith("The sweep ran")]
    assert sentence.startswith("The sweep ran 4 cells (0 failed) on 2 workers in 13 s wall "
                               "time; ")


def test_a_resumed_sweep_after_a_pause_says_its_running_time(tmp_path: Path) -> None:
    """One cell, a pause, a second cell with --resume (serial both times): the wall time
    is about the two cells' own, not the pause."""
    path = tmp_path / "c7.toml"
    body = f"""[sweep]
name = "c7"
missions = ["{HANDOVER}"]
output = "out"
stages = "{STANDINS}:StandInStages"

[params]
approach = "left"

[plan]
energy_weight = WEIGHTS
"""
    path.write_text(body.replace("WEIGHTS", "[0.0]"))
    assert main(["sweep", str(path), "--workers", "0", "--no-progress", "--no-report"]) == 0
    time.sleep(PAUSE)
    path.write_text(body.replace("WEIGHTS", "[0.0, 0.5]"))
    assert main(["sweep", str(path), "--workers", "0", "--no-progress", "--resume"]) == 0
    out = tmp_path / "out"
    runs = read_records(out, "runs")
    text = html.unescape((out / "report.html").read_text())
    (sentence,) = re.findall(r"<li>(The sweep ran [^<]*)</li>", text)
    assert sentence.startswith("The sweep ran 2 cells (0 failed) in 2 sessions (resumed), "
                               "at most 1 at once, in ")
    shown = float(re.search(r"in (\d+) s wall time while cells ran", sentence).group(1))
    assert abs(shown - runs["wall_time"].sum()) <= 1.0  # rounded to the second
    assert shown < PAUSE
