"""The plan a risk analysis scores or a flight flies: a plan folder written by
`stlmission plan` (trajectory.parquet and the one-row summary plan.parquet) or a bare
trajectory table, and its summary (mission hash, params) checked against the mission as
loaded. The trajectory's grid is checked by `experiments.trajectory_grid.on_mission_grid`."""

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
    """A plan folder or trajectory that cannot be read, or whose two files disagree."""


class PlanMismatchError(TrajectoryError):
    """A plan made for other params or another mission text than the mission as loaded."""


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
    ``trajectory`` (.parquet or .csv); `PlanFolderError` when unreadable, or when the
    trajectory's ``plan_id`` column names another plan than plan.parquet (a `plan` stopped
    between writing its two files)."""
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
        _check_same_plan(table, plan_id, path, plan / "plan.parquet")
    return PlanSource(table, plan_id, summary, path)


def _check_same_plan(table: pd.DataFrame, plan_id: str, path: Path, summary: Path) -> None:
    """The trajectory's ``plan_id`` column (when it has one) names plan.parquet's plan in
    every row; else `PlanFolderError` naming both files and both ids."""
    if "plan_id" not in table.columns:
        return  # a hand-made or older folder: nothing to compare
    ids = table["plan_id"].astype(str).unique()
    others = [i for i in ids if i != plan_id]
    if others:
        shown = ", ".join(repr(i) for i in others[:3]) + (" ..." if len(others) > 3 else "")
        raise PlanFolderError(
            f"{path} holds plan_id {shown}, but {summary} is the summary of plan_id "
            f"'{plan_id}': the two files are of different plans (a `stlmission plan` "
            "stopped between its two writes?); plan again into this folder")


def check_plan_mission(source: PlanSource, mission: CompiledMission, allow_mismatch: bool,
                       verb: str) -> str | None:
    """Whether ``source`` was made for ``mission``: None when it was (or records no mission
    hash); the note to print when it was not and ``allow_mismatch``; else
    `PlanMismatchError` naming the differing params. ``verb``: what the command does with
    the plan (``score``, ``fly``), for the advice."""
    mismatch = plan_mismatch(source.summary, mission)
    if mismatch is None:
        return None
    if not allow_mismatch:
        advice = ("give the plan's --set values" if mismatch.startswith(OTHER_PARAMS)
                  else "plan this mission")
        raise PlanMismatchError(f"{mismatch} ({advice}, or --allow-mismatch to {verb} it "
                                "anyway)")
    done = {"score": "scored", "fly": "flown"}.get(verb, f"{verb}ed")
    return f"{mismatch}; {done} anyway (--allow-mismatch)"


OTHER_PARAMS = "the plan was made for other params"


def plan_mismatch(summary: pd.Series | None, mission: CompiledMission) -> str | None:
    """Why the plan of ``summary`` was made for another mission than ``mission`` (one
    clause naming the differing params, each shown as ``--set`` takes it: SI units,
    angles in degrees), or None when its mission hash matches or it records none."""
    if summary is None or "mission_hash" not in summary.index:
        return None
    if str(summary["mission_hash"]) == mission.content_hash:
        return None
    recorded = {str(k)[len("param_"):]: str(v) for k, v in summary.items()
                if str(k).startswith("param_")}
    current = {name: str(value) for name, value in mission.params.items()}
    params = {p.name: p for p in mission.source.params}
    differing = [_difference(name, recorded.get(name), current.get(name), params.get(name))
                 for name in sorted(set(recorded) | set(current))
                 if not _same(recorded.get(name), current.get(name))]
    if differing:
        return f"{OTHER_PARAMS}: " + "; ".join(differing)
    made_for = f" ({summary['mission']})" if "mission" in summary.index else ""
    return (f"the plan was made for mission hash {summary['mission_hash']}{made_for}, the "
            f"mission as loaded ({mission.path}) has {mission.content_hash} (its text or "
            "vehicle differs, not its params)")


def _difference(name: str, recorded: str | None, current: str | None, param) -> str:
    """``gamma = 30 deg in the plan, 40 deg here``; the raw values when six digits do not
    tell them apart."""
    before, now = _shown(recorded, param), _shown(current, param)
    if before == now:
        before, now = str(recorded), str(current)
    return f"{name} = {before} in the plan, {now} here"


def _shown(value: str | None, param) -> str:
    """A recorded or current param value as `--set` takes it: a number with the param's
    SI unit (angles in degrees, six significant digits), a choice as it is."""
    if value is None:
        return "(absent)"
    if param is None or param.choices or isinstance(param.value, str):
        return value
    from stlmission.compiler.language.units import display_quantity

    try:
        number = float(value)
    except ValueError:
        return value
    return display_quantity(number, param.dimension)


def _same(a: str | None, b: str | None) -> bool:
    if a is None or b is None:
        return a == b
    try:
        return math.isclose(float(a), float(b), rel_tol=1e-12, abs_tol=0.0)
    except ValueError:
        return a == b
