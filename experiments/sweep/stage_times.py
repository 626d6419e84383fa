"""Where a sweep's time went, from its runs records: the sweep's wall time (the time any
cell was running: the union of the cells' [start, end], so a resumed sweep's pause between
its sessions is not counted), the most cells running at once, and the cells' time by
stage (mission load, plans, risk, flights, writing records, the rest of the cell), wall
and CPU, summed over the workers [s].

Records written before the runs carried per-stage times (``<stage>_time``) are split by
the kind of cell instead (plan + risk cells, flight cells)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd

from stlmission.experiments.sweep.stage_clock import CELL_STAGES

__all__ = ["STAGE_NAMES", "cell_intervals", "duration", "peak_workers", "session_count",
           "stage_sentence", "stage_split", "stage_table", "sweep_wall_time"]

# how the table and the sentences name each stage of `stage_clock.CELL_STAGES`
STAGE_NAMES: dict[str, str] = {"load": "mission load", "plan": "plans", "risk": "risk",
                               "flights": "flights", "records": "writing records"}
REST = "rest of the cell"  # the cell's wall time outside its stages (clearing old files)
SOLVER = "of which planning (solver)"
_COLUMNS = ["stage", "cells", "total_s", "cpu_s", "max_s", "share"]


def duration(seconds: float) -> str:
    """``seconds`` in words: "42 s", "3.5 min", "1.2 h"."""
    if seconds < 120:
        return f"{seconds:.0f} s"
    return f"{seconds / 60:.1f} min" if seconds < 7200 else f"{seconds / 3600:.1f} h"


# [s] taken off each end of a cell's [start, end] before counting overlaps: a start time is
# recorded to the millisecond, so a cell that starts as its worker's last one ends must not
# look as if both ran at once
_OVERLAP_SLACK = 0.005


def cell_intervals(runs: pd.DataFrame) -> pd.DataFrame | None:
    """Each cell's ``start`` and ``end`` [s since the epoch] (``started_at`` +
    ``wall_time``), sorted by start; None when a start time or wall time is missing or
    unreadable."""
    if "started_at" not in runs or "wall_time" not in runs or not len(runs) or not (
            runs["started_at"].notna().all() and runs["wall_time"].notna().all()):
        return None
    try:
        start = pd.to_datetime(runs["started_at"], utc=True, format="ISO8601")
        wall = pd.to_numeric(runs["wall_time"]).to_numpy(dtype=float)
    except (ValueError, TypeError):
        return None
    seconds = (start - pd.Timestamp(0, tz="UTC")).dt.total_seconds().to_numpy(dtype=float)
    frame = pd.DataFrame({"start": seconds, "end": seconds + wall})
    return frame.sort_values("start", kind="stable").reset_index(drop=True)


def sweep_wall_time(runs: pd.DataFrame) -> float:
    """The time any cell was running [s]: the length of the union of the cells' [start,
    end] (`cell_intervals`), so the pause between the sessions of a resumed sweep is not
    counted; NaN when a start time is missing or unreadable."""
    intervals = cell_intervals(runs)
    if intervals is None:
        return math.nan
    total, reach = 0.0, -math.inf
    for start, end in zip(intervals["start"], intervals["end"], strict=True):
        if end > reach:
            total += end - max(start, reach)
            reach = end
    return float(total)


def peak_workers(runs: pd.DataFrame) -> int:
    """The most cells running at once (the workers busy at the sweep's peak; runs records
    name their worker), or the distinct ``worker`` values when the cells carry no start
    times; 0 when the records name no worker."""
    if "worker" not in runs:
        return 0
    intervals = cell_intervals(runs)
    if intervals is None:
        return int(runs["worker"].nunique())
    starts = intervals["start"].to_numpy() + _OVERLAP_SLACK
    ends = np.maximum(intervals["end"].to_numpy() - _OVERLAP_SLACK, starts)
    # an end before a start at the same instant: touching cells are not running at once
    events = sorted([(t, 1) for t in starts] + [(t, -1) for t in ends])
    running = peak = 0
    for _, step in events:
        running += step
        peak = max(peak, running)
    return peak


def session_count(runs: pd.DataFrame, sessions: Sequence[str]) -> int:
    """How many of the runs of this sweep into the folder (``sessions``: their start
    times, `manifests.SweepManifest.sessions`) ran at least one of the cells of ``runs``
    (a cell belongs to the last session started before it; a cell older than every
    session counts as one more); 1 when not known."""
    intervals = cell_intervals(runs)
    if intervals is None or not sessions:
        return 1
    try:
        begun = pd.to_datetime(pd.Series(list(sessions)), utc=True, format="ISO8601")
    except (ValueError, TypeError):
        return 1
    marks = np.sort((begun - pd.Timestamp(0, tz="UTC")).dt.total_seconds().to_numpy())
    # a session's start is taken before its first cell's: a little slack for the clocks
    which = np.searchsorted(marks, intervals["start"].to_numpy() + 1.0, side="right")
    return max(1, len(set(which.tolist())))


def _solver_row(plans: pd.DataFrame | None) -> dict[str, float] | None:
    """The planning solves of the plans not taken from the cache (plans' total_time,
    else solve_time), or None when the records have none."""
    if plans is None or "cached" not in plans:
        return None
    solved = plans[~plans["cached"].fillna(False).astype(bool)]
    time = "total_time" if "total_time" in solved else "solve_time"
    if time not in solved or not len(solved):
        return None
    return {"stage": SOLVER, "cells": len(solved), "total_s": float(solved[time].sum()),
            "cpu_s": math.nan, "max_s": float(solved[time].max())}


def _by_stage(runs: pd.DataFrame) -> list[dict[str, float]]:
    rows = []
    for stage in CELL_STAGES:
        wall = runs[f"{stage}_time"].fillna(0.0)
        cpu = runs.get(f"{stage}_cpu_time", pd.Series(math.nan, index=runs.index))
        rows.append({"stage": STAGE_NAMES[stage], "cells": int((wall > 0).sum()),
                     "total_s": float(wall.sum()), "cpu_s": float(cpu.sum()),
                     "max_s": float(wall.max())})
    staged = sum(runs[f"{stage}_time"].fillna(0.0) for stage in CELL_STAGES)
    rest = (runs["wall_time"] - staged).clip(lower=0.0)
    cpu_rest = (runs["cpu_time"] - sum(runs[f"{s}_cpu_time"].fillna(0.0) for s in CELL_STAGES)
                if "cpu_time" in runs else pd.Series(math.nan, index=runs.index))
    rows.append({"stage": REST, "cells": len(runs), "total_s": float(rest.sum()),
                 "cpu_s": float(cpu_rest.clip(lower=0.0).sum()), "max_s": float(rest.max())})
    return rows


def _by_part(runs: pd.DataFrame) -> list[dict[str, float]]:
    """Older records: the cells' wall time by the kind of cell."""
    def name(part: str) -> str:
        if part == "plan":
            return "plan + risk"
        if part.startswith("flight"):
            return "flights"
        return "all stages" if part == "all" else part

    parts = runs["part"] if "part" in runs else pd.Series("all", index=runs.index)
    table = runs.assign(stage=parts.fillna("all").map(name)).groupby(
        "stage", sort=False)["wall_time"].agg(cells="size", total_s="sum", max_s="max")
    return [{"stage": stage, "cells": int(row.cells), "total_s": float(row.total_s),
             "cpu_s": math.nan, "max_s": float(row.max_s)}
            for stage, row in table.iterrows()]


def stage_table(runs: pd.DataFrame, plans: pd.DataFrame | None = None
                ) -> tuple[pd.DataFrame, float]:
    """The cells' time by stage: per stage the cells that ran it, the wall time summed over
    them (``total_s``) and their CPU time (``cpu_s``) [s], the longest (``max_s``) [s] and
    the share of all the cells' wall time [%]; the planning solves (``plans``) as their own
    row under the plans. Returns the table and the sweep's wall time [s]
    (`sweep_wall_time`)."""
    staged = all(f"{stage}_time" in runs for stage in CELL_STAGES) and "wall_time" in runs
    rows = _by_stage(runs) if staged else _by_part(runs)
    solver = _solver_row(plans)
    if solver is not None:
        names = [row["stage"] for row in rows]
        anchor = "plans" if "plans" in names else "plan + risk"
        at = names.index(anchor) + 1 if anchor in names else len(rows)
        rows.insert(at, solver)
    table = pd.DataFrame(rows, columns=_COLUMNS[:-1])
    total = float(runs["wall_time"].sum()) if "wall_time" in runs else math.nan
    table["share"] = 100.0 * table["total_s"] / total if total > 0 else math.nan
    return table[_COLUMNS], sweep_wall_time(runs)


def stage_split(table: pd.DataFrame) -> str:
    """The stages of ``table`` (`stage_table`) that took time, with their summed wall time:
    "plans 40 s, risk 4.0 min, flights 6.2 min"."""
    shown = table[(table["stage"] != SOLVER) & (table["total_s"] > 0)]
    return ", ".join(f"{row.stage} {duration(row.total_s)}" for row in shown.itertuples())


def stage_sentence(runs: pd.DataFrame, table: pd.DataFrame, wall: float,
                   sessions: int = 1) -> str:
    """The sweep's cells, its wall time [s] and its workers' time by stage in one sentence
    (``table``, ``wall``: `stage_table`; ``sessions``: how many runs of the sweep into the
    folder ran them, `session_count`). The workers are the most cells running at once
    (`peak_workers`)."""
    failed = int((runs["status"] != "ok").sum()) if "status" in runs else 0
    workers = peak_workers(runs)
    on = f" on {workers} worker{'s' if workers != 1 else ''}" if workers else ""
    if sessions > 1:
        on = f" in {sessions} sessions (resumed)" + (
            f", at most {workers} at once," if workers else "")
        total = (f"{duration(wall)} wall time while cells ran (the pauses between the "
                 f"sessions not counted)" if math.isfinite(wall) else
                 "an unknown wall time (no start times)")
    else:
        total = f"{duration(wall)} wall time" if math.isfinite(wall) else \
            "an unknown wall time (no start times)"
    busy = float(runs["wall_time"].sum()) if "wall_time" in runs else math.nan
    cpu = (f", {duration(float(runs['cpu_time'].sum()))} of it on the CPU"
           if "cpu_time" in runs and runs["cpu_time"].notna().all() else "")
    return (f"The sweep ran {len(runs)} cells ({failed} failed){on} in {total}; the "
            f"workers' time by stage: {stage_split(table)} ({duration(busy)} summed over "
            f"the cells{cpu}).")
