"""The plan a risk analysis scores: a plan folder written by `stlmission plan`
(trajectory.parquet and the one-row summary plan.parquet) or a bare trajectory table;
its trajectory checked against the mission's grid, and its summary (mission hash,
params) against the mission as loaded."""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.semantics.signals import TrajectoryError
from stlmission.experiments.trajectory_io import read_trajectory

# t may differ from k * step by this fraction of a step (rounding of a written table).
GRID_TOLERANCE = 1e-6


class PlanFolderError(TrajectoryError):
    """A plan folder or trajectory that cannot be read, is off the mission's grid, or was
    made for another mission."""


@dataclass(frozen=True)
class PlanSource:
    """What a risk analysis scores.

    Attributes:
        trajectory: the table, one row per sample of the mission's grid.
        plan_id: plan.parquet's plan_id, else a hash of the trajectory file.
        summary: plan.parquet's one row (None for a bare trajectory or an old folder).
        path: the trajectory file it came from.
    """

    trajectory: pd.DataFrame
    plan_id: str
    summary: pd.Series | None
    path: Path


def read_plan_source(plan: Path | None, trajectory: Path | None) -> PlanSource:
    """The plan folder ``plan`` (trajectory.parquet, optional plan.parquet) or the table
    ``trajectory`` (.parquet or .csv); `PlanFolderError` when unreadable."""
    path = trajectory if trajectory is not None else plan / "trajectory.parquet"
    try:
        table = read_trajectory(path)
        file_hash = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    except (OSError, ValueError) as error:
        raise PlanFolderError(f"cannot read trajectory '{path}': {error}") from None
    summary = None
    if plan is not None and (plan / "plan.parquet").exists():
        try:
            rows = pd.read_parquet(plan / "plan.parquet")
        except (OSError, ValueError) as error:
            raise PlanFolderError(f"cannot read '{plan / 'plan.parquet'}': {error}") from None
        if len(rows) != 1:
            raise PlanFolderError(f"'{plan / 'plan.parquet'}' must hold one row (the plan's "
                                  f"summary), it holds {len(rows)}")
        summary = rows.iloc[0]
    plan_id = file_hash
    if summary is not None and "plan_id" in summary.index:
        plan_id = str(summary["plan_id"])
    return PlanSource(table, plan_id, summary, path)


def check_on_grid(table: pd.DataFrame, mission: CompiledMission, source: str) -> pd.DataFrame:
    """``table`` if it is sampled on the mission's grid t_k = k * step, k = 0..N [s] with
    finite values in every numeric column; else `PlanFolderError` naming ``source`` and
    the first bad row (1-based)."""
    if "t" not in table.columns:
        raise PlanFolderError(f"'{source}' has no column 't' (time [s])")
    for column in table.columns:
        values = pd.to_numeric(table[column], errors="coerce").to_numpy(dtype=float) \
            if column == "t" or pd.api.types.is_numeric_dtype(table[column]) else None
        if values is None:
            continue
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            row = int(bad[0])
            raise PlanFolderError(f"'{source}' row {row + 1}: column '{column}' is "
                                  f"{table[column].iloc[row]}, not a finite number")
    t = table["t"].to_numpy(dtype=float)
    N, step = mission.steps, mission.step
    grid = np.arange(N + 1) * step
    if t.size != N + 1:
        last = f", its last t is {t[-1]:g} s" if t.size else ""
        raise PlanFolderError(
            f"'{source}' has {t.size} rows{last}; the mission's grid t = k * {step:g} s, "
            f"k = 0..{N} (horizon {mission.horizon:g} s) has {N + 1}")
    off = np.flatnonzero(np.abs(t - grid) > GRID_TOLERANCE * step)
    if off.size:
        row = int(off[0])
        raise PlanFolderError(
            f"'{source}' row {row + 1}: t = {t[row]:g} s, but the mission's grid has "
            f"t = {grid[row]:g} s there (step {step:g} s, horizon {mission.horizon:g} s)")
    return table


def plan_mismatch(summary: pd.Series | None, mission: CompiledMission) -> str | None:
    """Why the plan of ``summary`` was made for another mission than ``mission`` (one
    clause naming the differing params), or None when its mission hash matches or it
    records none."""
    if summary is None or "mission_hash" not in summary.index:
        return None
    if str(summary["mission_hash"]) == mission.content_hash:
        return None
    recorded = {str(k)[len("param_"):]: str(v) for k, v in summary.items()
                if str(k).startswith("param_")}
    current = {name: str(value) for name, value in mission.params.items()}
    differing = [f"{name} = {recorded.get(name, '(absent)')} in the plan, "
                 f"{current.get(name, '(absent)')} here"
                 for name in sorted(set(recorded) | set(current))
                 if not _same(recorded.get(name), current.get(name))]
    if differing:
        return "the plan was made for other params: " + "; ".join(differing)
    return (f"the plan was made for mission hash {summary['mission_hash']}, the mission "
            f"as loaded has {mission.content_hash} (its text differs, not its params)")


def _same(a: str | None, b: str | None) -> bool:
    if a is None or b is None:
        return a == b
    try:
        return math.isclose(float(a), float(b), rel_tol=1e-12, abs_tol=0.0)
    except ValueError:
        return a == b
