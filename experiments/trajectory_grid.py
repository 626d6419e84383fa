"""A trajectory table checked against a mission's time grid t_k = k * step, k = 0..N.

Every command that scores or flies a trajectory for a mission (`robustness --trajectory`,
`risk --plan`, `simulate --plan`) passes the table through `on_mission_grid` first: the
evaluator reads row k as sample k, so a table whose rows are not the mission's samples
would be scored as if they were (shuffled rows, a doubled t, 100 of 171 rows ...).

The rules (docs/cli.md, "Trajectories"): rows are counted from 1 (the first row after
a CSV's header is row 1).

- `t` [s] is required, finite, strictly increasing, starts at or before 0 and ends at or
  after the horizon N * step; no two consecutive samples are more than one step apart.
- On the mission's grid (every t within `GRID_TOLERANCE` steps of k * step): the rows are
  taken as they are; rows after the horizon are dropped.
- A finer or offset grid that covers [0, horizon]: resampled at k * step by linear
  interpolation (angle columns unwrapped first), with a note saying so.
- A coarser grid is refused (it is a gap larger than the step): interpolating it would
  invent the samples between, where a predicate may fail.
- The columns the mission's formula reads (an arm's joint columns among them) must be
  present, numeric and finite.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.semantics.signals import (
    ANGULAR_VELOCITY_COLUMNS,
    EULER_COLUMNS,
    POSITION_COLUMNS,
    SPEED_COLUMN_KINDS,
    VELOCITY_COLUMNS,
    TrajectoryError,
    joint_column,
    rotor_columns,
)
from stlmission.compiler.semantics.trajectory import GRID_TOLERANCE
from stlmission.compiler.walk import signal_names

if TYPE_CHECKING:
    from stlmission.mission import Mission


# Angle columns [rad]: unwrapped before interpolating, so a yaw crossing pi is not swept
# back through 0.
ANGLE_COLUMNS = (*EULER_COLUMNS, "heading")


def on_mission_grid(table: pd.DataFrame, mission: CompiledMission | Mission, source: str,
                    columns: Iterable[str] = ()) -> tuple[pd.DataFrame, str | None]:
    """``table`` (read from ``source``, named in errors) on the mission's grid
    t_k = k * step [s], k = 0..N: N + 1 rows, `t` exactly k * step. Also a note to print
    when the table was resampled or cut at the horizon (None when taken as it is).

    ``columns``: columns to check besides those the mission's formula reads (e.g. the
    state columns a flight starts from). Raises `TrajectoryError` naming ``source``, the
    first bad row (1-based) and its t. ``mission``: a `CompiledMission` or the public
    `stlmission.Mission` wrapping one.
    """
    mission = getattr(mission, "compiled", mission)
    needed = [*mission_columns(mission, table.columns), *columns]
    _require_columns(table, ["t", *needed], source)
    t = _numeric(table, "t", source)
    _check_finite(t, "t", t, source)
    values = {name: _numeric(table, name, source) for name in dict.fromkeys(needed)
              if name != "t"}
    for name, column in values.items():
        _check_finite(column, name, t, source)
    for name in _forces_under_a_root(mission, table.columns):
        _check_not_negative(values[name], name, t, source)
    # the checked numbers replace their text ("0.5" in an object column): the evaluator
    # reads numeric columns only
    table = table.assign(t=t, **values)
    step, steps = mission.step, mission.steps
    _check_times(t, step, steps, source)
    grid = np.arange(steps + 1) * step
    tolerance = GRID_TOLERANCE * step
    first = int(np.searchsorted(t, -tolerance, side="left"))
    rows = first + np.arange(steps + 1)
    if rows[-1] < len(t) and np.all(np.abs(t[rows] - grid) <= tolerance):
        out = table.iloc[rows].reset_index(drop=True)
        out["t"] = grid
        dropped = len(t) - len(rows)
        note = None if dropped == 0 else (
            f"{source}: ignored {dropped} row(s) outside the mission's {steps + 1} samples "
            f"(t from 0 to {mission.horizon:g} s)")
        return out, note
    out = _resample(table, t, grid)
    note = (f"{source}: resampled {len(t)} rows (t from {t[0]:g} to {t[-1]:g} s) at the "
            f"mission's step {step:g} s by linear interpolation ({steps + 1} samples)")
    return out, note


def mission_columns(mission: CompiledMission, available: Iterable[str] = ()) -> list[str]:
    """The trajectory columns the mission's spec and critical formula read; rotor speeds
    come from `rotor_speed_i` when ``available`` has them all, else from the forces; speed
    from the `speed` column for a unicycle (`signals.SPEED_COLUMN_KINDS`), else from the
    velocity; an arm's joint signals from their `q_`, `qd_`, `tau_` columns."""
    names = signal_names(mission.source.spec)
    if mission.source.critical is not None:
        names |= signal_names(mission.source.critical)
    available = set(available)
    dimension = mission.dimension
    rotors = mission.rotor_count
    out: list[str] = []
    for name in sorted(names):
        if name == "position":
            out += POSITION_COLUMNS[:dimension]
        elif name == "velocity":
            out += VELOCITY_COLUMNS[:dimension]
        elif name == "acceleration":
            out += ("a_x", "a_y", "a_z")[:dimension]
        elif name in ("heading", "turn_rate") or (
                name == "speed" and mission.vehicle_kind in SPEED_COLUMN_KINDS):
            out.append(name)
        elif name == "speed":
            out += VELOCITY_COLUMNS[:dimension]
        elif name in ("horizontal_speed", "course"):
            out += VELOCITY_COLUMNS[:2]
        elif name == "euler":
            out += EULER_COLUMNS
        elif name in EULER_COLUMNS:
            out.append(name)
        elif name == "angular_velocity":
            out += ANGULAR_VELOCITY_COLUMNS
        elif name == "rotor_force":
            out += rotor_columns("xi", rotors)
        elif name == "rotor_speed":
            speeds = rotor_columns("rotor_speed", rotors)
            out += speeds if available.issuperset(speeds) else rotor_columns("xi", rotors)
        elif name.startswith("joint."):
            out.append(joint_column(name))
    return list(dict.fromkeys(out))


def _forces_under_a_root(mission: CompiledMission, available: Iterable[str]) -> list[str]:
    """The rotor-force columns rotor speeds come from (sqrt(xi / c_f)): none when the
    formula reads no rotor speed or the table has them."""
    names = signal_names(mission.source.spec)
    if mission.source.critical is not None:
        names |= signal_names(mission.source.critical)
    speeds = rotor_columns("rotor_speed", mission.rotor_count)
    if "rotor_speed" not in names or set(available).issuperset(speeds):
        return []
    return list(rotor_columns("xi", mission.rotor_count))


def _check_not_negative(column: np.ndarray, name: str, t: np.ndarray, source: str) -> None:
    bad = np.flatnonzero(column < 0)
    if len(bad):
        row = int(bad[0])
        raise TrajectoryError(
            f"{source}: row {row + 1} (t = {t[row]:g} s): column '{name}' is "
            f"{column[row]:g}; a rotor force is >= 0 N (its rotor speed is sqrt(xi / c_f))")


def _require_columns(table: pd.DataFrame, names: list[str], source: str) -> None:
    present = [str(c) for c in table.columns]
    missing = [n for n in dict.fromkeys(names) if n not in present]
    if missing:
        named = ", ".join(repr(m) for m in missing[:4])
        more = f" and {len(missing) - 4} more the mission reads" if len(missing) > 4 else ""
        shown = ", ".join(repr(c) for c in present[:6]) + (" ..." if len(present) > 6 else "")
        raise TrajectoryError(f"{source}: the trajectory has no column {named}{more} (its "
                              f"{len(present)} column(s): {shown})")


def _numeric(table: pd.DataFrame, name: str, source: str) -> np.ndarray:
    """Column ``name`` as floats; a cell that is not a number is an error at its row."""
    column = table[name]
    if isinstance(column, pd.DataFrame):
        raise TrajectoryError(f"{source}: the trajectory has two columns named '{name}'")
    if pd.api.types.is_bool_dtype(column.dtype):
        raise TrajectoryError(f"{source}: column '{name}' holds true/false, not numbers")
    if pd.api.types.is_datetime64_any_dtype(column.dtype):
        raise TrajectoryError(f"{source}: column '{name}' holds dates; give seconds from "
                              "the start as numbers")
    if pd.api.types.is_timedelta64_dtype(column.dtype):  # durations: seconds are meant
        return column.dt.total_seconds().to_numpy(dtype=float)
    if pd.api.types.is_numeric_dtype(column.dtype):
        return column.to_numpy(dtype=float)
    numbers = pd.to_numeric(column, errors="coerce")
    bad = np.flatnonzero(numbers.isna().to_numpy() & column.notna().to_numpy())
    if len(bad):
        row = int(bad[0])
        raise TrajectoryError(
            f"{source}: row {row + 1}: column '{name}' is {_shown(column.iloc[row])}, "
            f"not a number")
    return numbers.to_numpy(dtype=float)


def _shown(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _check_finite(column: np.ndarray, name: str, t: np.ndarray, source: str) -> None:
    bad = np.flatnonzero(~np.isfinite(column))
    if len(bad):
        row = int(bad[0])
        where = f"row {row + 1}" if name == "t" or not np.isfinite(t[row]) else (
            f"row {row + 1} (t = {t[row]:g} s)")
        value = "empty or NaN" if np.isnan(column[row]) else f"{column[row]:g}"
        raise TrajectoryError(
            f"{source}: {where}: column '{name}' is {value}; a trajectory's values must be "
            f"finite numbers")


def _check_times(t: np.ndarray, step: float, steps: int, source: str) -> None:
    """t is strictly increasing, covers [0, N * step] and has no gap above a step."""
    horizon = steps * step
    tolerance = GRID_TOLERANCE * step
    if len(t) == 0:
        raise TrajectoryError(f"{source}: the trajectory has no rows")
    if len(t) == 1 and steps > 0:
        raise TrajectoryError(
            f"{source}: the trajectory has a single row (t = {t[0]:g} s); the mission needs "
            f"{steps + 1} samples from t = 0 to {horizon:g} s every {step:g} s")
    order = np.diff(t)
    if len(order) and np.all(order == 0):
        raise TrajectoryError(
            f"{source}: t is {t[0]:g} s in every row; it must count the samples from 0 to "
            f"{horizon:g} s every {step:g} s")
    backwards = np.flatnonzero(order <= 0)
    if len(backwards):
        row = int(backwards[0]) + 1
        kind = "repeats" if order[row - 1] == 0 else "comes before"
        raise TrajectoryError(
            f"{source}: row {row + 1}: t = {t[row]:g} s {kind} the previous row's "
            f"t = {t[row - 1]:g} s; the rows must be sorted by t, without repeats")
    if t[0] > tolerance:
        raise TrajectoryError(
            f"{source}: row 1: the trajectory starts at t = {t[0]:g} s; the mission's "
            f"starts at t = 0")
    if t[-1] < horizon - tolerance:
        raise TrajectoryError(
            f"{source}: too short: the last row ({len(t)}) is at t = {t[-1]:g} s, before the "
            f"mission's horizon {horizon:g} s ({steps + 1} samples every {step:g} s)")
    # only the gaps inside [0, horizon] matter: rows outside it are never read
    inside = (t[1:] > -tolerance) & (t[:-1] < horizon + tolerance)
    gaps = np.flatnonzero(inside & (order > step + tolerance))
    if len(gaps):
        row = int(gaps[0]) + 1
        raise TrajectoryError(
            f"{source}: row {row + 1}: t jumps from {t[row - 1]:g} s to {t[row]:g} s, more "
            f"than the mission's step {step:g} s (a coarser grid cannot be resampled "
            f"without inventing the samples between)")


def _resample(table: pd.DataFrame, t: np.ndarray, grid: np.ndarray) -> pd.DataFrame:
    """Every numeric column linearly interpolated at ``grid`` (angles unwrapped first,
    then put back on the branch of the sample before); other columns from the sample at
    or before each grid time."""
    left = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, len(t) - 1)
    out: dict[str, np.ndarray] = {}
    for name in table.columns:
        column = table[name]
        if name == "t":
            out[name] = grid
        elif (pd.api.types.is_numeric_dtype(column.dtype)
              and not pd.api.types.is_bool_dtype(column.dtype)):
            values = column.to_numpy(dtype=float)
            if name in ANGLE_COLUMNS and np.all(np.isfinite(values)):
                unwrapped = np.unwrap(values)
                branch = (values - unwrapped)[left]
                out[name] = np.interp(grid, t, unwrapped) + branch
            else:
                out[name] = np.interp(grid, t, values)
        else:
            out[name] = column.to_numpy()[left]
    return pd.DataFrame(out)


def read_mission_trajectory(path: Path, mission: CompiledMission | Mission,
                            columns: Iterable[str] = ()) -> tuple[pd.DataFrame, str | None]:
    """The trajectory file ``path`` (`.parquet` or `.csv`) on the mission's grid and the
    note of `on_mission_grid`; any problem is a `TrajectoryError` naming the file."""
    from stlmission.experiments.trajectory_io import read_trajectory

    return on_mission_grid(read_trajectory(path), mission, str(path), columns)
