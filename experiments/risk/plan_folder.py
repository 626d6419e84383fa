"""The plan a risk analysis scores: a plan folder written by `stlmission plan`
(trajectory.parquet and the one-row summary plan.parquet) or a bare trajectory table,
and its summary (mission hash, params) checked against the mission as loaded. The
trajectory's grid is checked by `experiments.trajectory_grid.on_mission_grid`."""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.semantics.signals import TrajectoryError
from stlmission.experiments.trajectory_io import read_trajectory


class PlanFolderError(TrajectoryError):
    """A plan folder or trajectory that cannot be read."""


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
