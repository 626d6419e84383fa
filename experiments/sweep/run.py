"""Run a sweep: expand a config into cells, run them on an executor, write their records.

`run_cell` is the unit of work an executor runs (a plain function of a picklable `Cell`):
it runs the stages (`sweep_stages`), writes every record of the cell atomically as soon as
the cell is done (the ``runs`` row last, then the cell's manifest with the hash of every
file) and returns the runs row. It never raises for a
problem of the cell itself: an exception or a failed solve becomes the cell's row with
``status``, ``stage`` and ``error``; the records of the stages that finished before it
(e.g. the plan and risk when a flight raised) are kept.

`run_sweep` drives the executor under the output folder's lock: it writes the sweep's
manifest (``out/sweep.json``: the config's name and hash, every cell, the start of each
session; `manifests.write_sweep_manifest`), skips finished cells when resuming (runs
again, and says so, a cell whose records fail their content check), shows a progress bar
(done, failed, running, time left), and on Ctrl-C cancels what has not started and waits
for nothing else (on a cluster it did not start: for its running cells,
`DaskExecutor.cancel`), and leaves only complete files behind.
"""

from __future__ import annotations

import os
import socket
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pandas as pd

from stlmission.experiments.sweep.cells import Cell
from stlmission.experiments.sweep.lock import output_lock
from stlmission.experiments.sweep.manifests import write_sweep_manifest
from stlmission.experiments.sweep.records import (
    COMMON_COLUMNS,
    cell_state,
    common_columns,
    finish_cell,
    remove_cell,
    write_record,
)
from stlmission.experiments.sweep.stage_clock import StageClock
from stlmission.experiments.sweep.stages import flight_seed, resolve_stages

__all__ = ["Selection", "SweepResult", "run_cell", "run_sweep", "select_cells"]

_COMMON = set(COMMON_COLUMNS)
OK = "ok"
SOLVER_FAILED = "solver_failed"
ERROR = "error"


def _plan_columns(outcome: Any) -> pd.DataFrame:
    row: dict[str, Any] = {"plan_key": outcome.key, "status": outcome.status,
                           "success": outcome.success, "robustness": outcome.robustness,
                           "solve_time": outcome.solve_time, "cached": outcome.cached}
    summary = outcome.summary.reset_index(drop=True).iloc[:1]
    for column in summary.columns:
        name = str(column)
        if name in row or name.startswith(("_", "param_")) or name in _COMMON:
            continue  # known already: the plan's own fields, the common columns
        row[name] = summary[column].iloc[0] if len(summary) else None
    return pd.DataFrame([row])


def run_cell(cell: Cell) -> dict[str, Any]:
    """Run every stage of ``cell``, write its records, return its runs row (never raises
    for the cell's own problems; see the module docstring). The row carries the wall and
    CPU time of each stage (`stage_clock`)."""
    started = time.perf_counter()
    started_cpu = time.process_time()
    started_at = datetime.now(UTC).isoformat(timespec="milliseconds")
    clock = StageClock()
    out = Path(cell.output)
    remove_cell(out, cell)
    common = common_columns(cell, cell.mission_stem, "")
    row: dict[str, Any] = {"part": cell.part, "status": OK, "error": "", "stage": "",
                           "plan_key": "", "recomputed": "",
                           "plan_cached": False, "plan_robustness": float("nan"),
                           "risk_levels": 0, "flights": 0}
    pending: list[tuple[str, pd.DataFrame]] = []
    stage = "load"
    try:
        with clock("load"):
            stages = resolve_stages(cell.stages)
            mission = stages.load(cell.mission_path, cell.params_dict)
            plan_spec = getattr(mission.ir, "plan", None)
            common = common_columns(cell, mission.name, mission.content_hash,
                                    getattr(plan_spec, "energy_weight", None))
        stage = "plan"
        with clock("plan"):
            plan = stages.plan(mission, cell.plan_options_dict, Path(cell.plan_cache))
        row.update(plan_key=plan.key, plan_cached=plan.cached,
                   plan_robustness=plan.robustness,
                   recomputed=str(getattr(plan, "recomputed", "") or ""))
        if cell.writes_plan:
            pending.append(("plans", _plan_columns(plan)))
        if not plan.success:
            message = (str(plan.summary["message"].iloc[0])
                       if "message" in plan.summary and len(plan.summary) else "")
            row.update(status=SOLVER_FAILED, stage=stage,
                       error=f"planner did not succeed: {plan.status}"
                       + (f" ({message})" if message else ""))
        else:
            if cell.writes_plan:
                pending.append(("trajectories", plan.trajectory.assign(plan_key=plan.key)))
            if cell.risk is not None:
                stage = "risk"
                with clock("risk"):
                    pending += _risk_records(stages, mission, plan, cell, row)
            if cell.flights is not None:
                stage = "flights"
                with clock("flights"):
                    pending += _flight_records(stages, mission, plan, cell, row)
    except Exception as error:  # a cell's failure is a row, never a crashed sweep
        row.update(status=ERROR, stage=stage,
                   error=f"{type(error).__name__}: {error}".strip()
                   + _where(error))
    with clock("records"):
        written = {kind: write_record(out, kind, cell, frame, common)
                   for kind, frame in pending
                   if len(frame)}  # no file for no rows (e.g. no replanning events)
    row.update(wall_time=time.perf_counter() - started,
               cpu_time=time.process_time() - started_cpu, **clock.columns(),
               started_at=started_at, worker=f"{socket.gethostname()}:{os.getpid()}")
    written["runs"] = write_record(out, "runs", cell, pd.DataFrame([row]), common)
    finish_cell(out, cell, row["status"], written)
    return {**common, **row}


def _risk_records(stages: Any, mission: Any, plan: Any, cell: Cell, row: dict[str, Any]
                  ) -> list[tuple[str, pd.DataFrame]]:
    """The risk table and samples of the plan at every level (``row``: risk_levels)."""
    table, samples = stages.risk(mission, plan.trajectory, cell.risk, cell.seed, plan.key,
                                 plan.summary)
    table = table.drop(columns=["seed"], errors="ignore").assign(plan_key=plan.key)
    row["risk_levels"] = int(table["level"].nunique()) if "level" in table else 0
    return [("risk", table), ("samples", samples.assign(plan_key=plan.key))]


def _flight_records(stages: Any, mission: Any, plan: Any, cell: Cell, row: dict[str, Any]
                    ) -> list[tuple[str, pd.DataFrame]]:
    """Every flight of the cell and its replanning events (``row``: flights)."""
    flights, replans = [], []
    config = stages.runtime_config(cell.flights)
    for spec in cell.flights.flights:
        seed = flight_seed(cell.seed, spec.ordinal)
        outcome = stages.fly(mission, plan.trajectory, spec, seed, config)
        tags = {"flight": spec.name, "disturbance": spec.scenario or spec.family or "",
                "flight_seed": seed, "plan_key": plan.key}
        flights.append(outcome.flight.assign(**tags))
        replans.append(outcome.replans.assign(**tags))
    row["flights"] = len(cell.flights.flights)
    return [("flights", pd.concat(flights, ignore_index=True)),
            ("replans", pd.concat(replans, ignore_index=True))]


def _where(error: BaseException) -> str:
    frames = traceback.extract_tb(error.__traceback__)
    if not frames:
        return ""
    last = frames[-1]
    return f" (at {Path(last.filename).name}:{last.lineno})"


@dataclass(frozen=True)
class Selection:
    """The cells a run still has to do: ``todo``, how many were ``skipped`` as finished,
    and the ``damaged`` ones (cell, why) whose records failed their content check, which
    are in ``todo`` again."""

    todo: list[Cell]
    skipped: int
    damaged: list[tuple[Cell, str]]


def select_cells(cells: Sequence[Cell], out: Path, resume: bool,
                 retry_failed: bool = False) -> Selection:
    """The cells still to run: without ``resume`` all of them; with it every cell whose
    manifest is missing, or whose records do not match their content hashes (a damaged
    cell), and with ``retry_failed`` also the finished cells that did not end "ok"."""
    if not resume:
        return Selection(list(cells), 0, [])
    todo: list[Cell] = []
    damaged: list[tuple[Cell, str]] = []
    for cell in cells:
        state = cell_state(out, cell)
        if state.problem:
            damaged.append((cell, state.problem))
        if not state.finished or (retry_failed and state.status != OK):
            todo.append(cell)
    return Selection(todo, len(cells) - len(todo), damaged)


@dataclass
class SweepResult:
    """What a sweep did: the runs rows of the cells it ran, and counts."""

    rows: list[dict[str, Any]] = field(default_factory=list)
    skipped: int = 0
    interrupted: bool = False
    damaged: int = 0  # cells run again because their records failed the content check
    # on Ctrl-C: the cells of this run whose records are saved (a cluster's running cells
    # finish while the interrupted sweep waits for them; their rows never reach it)
    saved: int = 0

    @property
    def failed(self) -> int:
        return sum(1 for row in self.rows if row.get("status") != OK)

    @property
    def recomputed(self) -> int:
        """Cells recomputed after a failed content check: damaged records, or a cached
        plan that no longer matched its hash."""
        return self.damaged + sum(1 for row in self.rows if row.get("recomputed"))


def _warn(line: str) -> None:
    from tqdm import tqdm

    tqdm.write(line, file=sys.stderr)  # above the progress bar, which stays intact


def run_sweep(cells: Sequence[Cell], out: Path, executor: Any, *, resume: bool = False,
              retry_failed: bool = False, progress: bool = True,
              on_row: Callable[[dict[str, Any]], None] | None = None,
              warn: Callable[[str], None] = _warn) -> SweepResult:
    """Run ``cells`` on ``executor`` (`stlmission.experiments.sweep.executors`), writing under
    ``out`` while holding its lock (`lock.output_lock`). Every cell recomputed after a
    failed content check is one ``warn`` line. Raises KeyboardInterrupt after a clean stop
    on Ctrl-C (result attached as ``error.sweep_result``), `lock.OutputFolderBusyError`
    when another sweep writes into ``out``."""
    with output_lock(Path(out), warn):
        return _run_locked(cells, Path(out), executor, resume, retry_failed, progress,
                           on_row, warn)


def _run_locked(cells: Sequence[Cell], out: Path, executor: Any, resume: bool,
                retry_failed: bool, progress: bool,
                on_row: Callable[[dict[str, Any]], None] | None,
                warn: Callable[[str], None]) -> SweepResult:
    from tqdm import tqdm

    if cells:  # which cells the report is about (records of other configs stay out)
        write_sweep_manifest(out, cells[0].sweep, cells[0].config_hash,
                             (cell.cell_id for cell in cells),
                             datetime.now(UTC).isoformat(timespec="milliseconds"), resume)
    selection = select_cells(cells, out, resume, retry_failed)
    for cell, problem in selection.damaged:
        warn(f"stlmission: warning: cell {cell.cell_id}: {problem}; running it again")
    skipped = selection.skipped
    result = SweepResult(skipped=skipped, damaged=len(selection.damaged))
    bar = tqdm(total=len(cells), initial=skipped, unit="cell", disable=not progress,
               smoothing=0.1)
    bar.set_postfix_str(f"done {skipped}, failed 0, running 0")
    try:
        handles = executor.submit_all(run_cell, selection.todo)
        for row in executor.completed(handles):
            result.rows.append(row)
            if row.get("recomputed"):
                warn(f"stlmission: warning: cell {row.get('run_id')}: {row['recomputed']}")
            bar.update(1)
            bar.set_postfix_str(
                f"done {skipped + len(result.rows)}, failed {result.failed}, "
                f"running {executor.running(handles)}")
            if on_row is not None:
                on_row(row)
    except KeyboardInterrupt as interrupt:
        result.interrupted = True
        executor.cancel()
        result.saved = sum(1 for cell in selection.todo if cell_state(out, cell).finished)
        bar.close()
        interrupt.sweep_result = result  # type: ignore[attr-defined]
        raise
    finally:
        bar.close()
    return result
