"""Where a sweep's time went, from its runs records: the cells' wall time by stage and the
sweep's own wall time (first cell start to last cell end) [s]."""

from __future__ import annotations

import math

import pandas as pd

__all__ = ["duration", "stage_table"]


def duration(seconds: float) -> str:
    """``seconds`` in words: "42 s", "3.5 min", "1.2 h"."""
    if seconds < 120:
        return f"{seconds:.0f} s"
    return f"{seconds / 60:.1f} min" if seconds < 7200 else f"{seconds / 3600:.1f} h"


def _stage_name(part: str) -> str:
    if part == "plan":
        return "plan + risk"
    if part.startswith("flight"):
        return "flights"
    return "all stages" if part == "all" else part


def stage_table(runs: pd.DataFrame, plans: pd.DataFrame | None) -> tuple[pd.DataFrame, float]:
    """Cell wall time by stage (runs' ``part``): cells, total and max [s]; the planning
    solves (plans' total_time of the plans not taken from the cache) as their own row.
    Returns the table and the sweep's wall time [s] (first start to last end)."""
    parts = runs["part"] if "part" in runs else pd.Series("all", index=runs.index)
    table = runs.assign(stage=parts.fillna("all").map(_stage_name)).groupby(
        "stage", sort=False)["wall_time"].agg(cells="size", total_s="sum", max_s="max")
    if plans is not None and "cached" in plans:
        solved = plans[~plans["cached"].fillna(False).astype(bool)]
        time = "total_time" if "total_time" in solved else "solve_time"
        if time in solved and len(solved):
            planning = pd.DataFrame({"cells": [len(solved)], "total_s": [solved[time].sum()],
                                     "max_s": [solved[time].max()]},
                                    index=["of which planning (solver)"])
            at = list(table.index).index("plan + risk") + 1 if "plan + risk" in table.index \
                else len(table)
            table = pd.concat([table.iloc[:at], planning, table.iloc[at:]])
            table.index.name = "stage"
    wall = math.nan
    if "started_at" in runs and runs["started_at"].notna().all():
        try:
            start = pd.to_datetime(runs["started_at"], utc=True)
            end = start + pd.to_timedelta(runs["wall_time"], unit="s")
            wall = float((end.max() - start.min()).total_seconds())
        except (ValueError, TypeError):
            wall = math.nan
    return table.reset_index(), wall
