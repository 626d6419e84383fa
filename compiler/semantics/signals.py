"""The signals a mission may talk about: their dimension and width.

Vehicle signals come from the planned or flown trajectory (see `trajectory_signals`);
plain monitored signals (``parse_formula(..., signals=[...])``) are dimensionless scalars.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from stlmission.compiler.language.units import (
    ACCELERATION,
    ANGLE,
    ANGULAR_VELOCITY,
    DIMENSIONLESS,
    FORCE,
    FREQUENCY,
    LENGTH,
    VELOCITY,
    Dimension,
)
from stlmission.compiler.semantics.expressions import NUMPY, course, rotor_speed, speed

ROTORS = -1  # width placeholder: one entry per rotor of the vehicle


@dataclass(frozen=True, slots=True)
class SignalKind:
    dimension: Dimension
    width: int  # 1 for a scalar, 3 for a vector in space, ROTORS per rotor


VEHICLE_SIGNALS: dict[str, SignalKind] = {
    "position": SignalKind(LENGTH, 3),
    "velocity": SignalKind(VELOCITY, 3),
    "speed": SignalKind(VELOCITY, 1),
    "horizontal_speed": SignalKind(VELOCITY, 1),
    "euler": SignalKind(ANGLE, 3),
    "roll": SignalKind(ANGLE, 1),
    "pitch": SignalKind(ANGLE, 1),
    "yaw": SignalKind(ANGLE, 1),
    "angular_velocity": SignalKind(ANGULAR_VELOCITY, 3),
    "course": SignalKind(ANGLE, 1),
    "rotor_force": SignalKind(FORCE, ROTORS),
    "rotor_speed": SignalKind(FREQUENCY, ROTORS),
}

PLAIN_SIGNAL = SignalKind(DIMENSIONLESS, 1)

# Vehicle kinds besides the multirotor: planar or spatial integrators and the unicycle.
PLANNED_KINDS = ("single_integrator", "double_integrator", "unicycle")

# The vehicle kinds whose `speed` signal is the trajectory's `speed` column (the unicycle's
# forward-speed input [m/s], which has no velocity columns); for every other kind speed is
# |v| of v_x v_y (v_z), and a `speed` column in the table is just another column.
SPEED_COLUMN_KINDS = frozenset({"unicycle"})


class VehicleKindError(ValueError):
    """A vehicle file of a non-multirotor kind lacks or misstates its dimension."""


def kind_signals(kind: str, document: dict, source: str) -> tuple[dict[str, SignalKind], int]:
    """The signals of a vehicle kind and the dimension of the space it moves in."""
    if kind == "unicycle":
        dimension = 2
        signals = {"position": SignalKind(LENGTH, 2), "heading": SignalKind(ANGLE, 1),
                   "speed": SignalKind(VELOCITY, 1),
                   "turn_rate": SignalKind(ANGULAR_VELOCITY, 1)}
        return signals, dimension
    dimension = document.get("dimension")
    if dimension not in (2, 3):
        raise VehicleKindError(f"{source}: dimension: a {kind} moves in 2 or 3 dimensions")
    signals = {"position": SignalKind(LENGTH, dimension)}
    if kind == "double_integrator":
        signals["velocity"] = SignalKind(VELOCITY, dimension)
        signals["speed"] = SignalKind(VELOCITY, 1)
        signals["acceleration"] = SignalKind(ACCELERATION, dimension)
    else:
        signals["velocity"] = SignalKind(VELOCITY, dimension)
    return signals, dimension

AXES = {"x": 0, "y": 1, "z": 2}

# Trajectory table columns (see README "Trajectory tables").
POSITION_COLUMNS = ("p_x", "p_y", "p_z")
EULER_COLUMNS = ("roll", "pitch", "yaw")
VELOCITY_COLUMNS = ("v_x", "v_y", "v_z")
ANGULAR_VELOCITY_COLUMNS = ("omega_x", "omega_y", "omega_z")


def rotor_columns(prefix: str, rotor_count: int) -> tuple[str, ...]:
    """Column names of a per-rotor quantity, numbered from 1 like the vehicle file."""
    return tuple(f"{prefix}_{i}" for i in range(1, rotor_count + 1))


class TrajectoryError(ValueError):
    """A trajectory lacks a column the formula needs, or columns disagree in shape."""


def trajectory_signals(
    columns: Mapping[str, np.ndarray],
    names: set[str],
    rotor_count: int,
    force_coefficient: float | None,
    dimension: int = 3,
    kind: str = "multirotor",
) -> dict[str, np.ndarray]:
    """Vehicle signals of shape (width, K, N+1) from trajectory columns, every one of
    ``names`` built (`signal_table.SignalTable` builds them as they are read).

    Columns are arrays of shape (N+1,) or (K, N+1). ``names`` are the signals the formula
    uses; ``dimension`` 2 reads only the x and y columns of position, velocity and
    acceleration (a_x, a_y). ``kind`` is the vehicle kind: a unicycle's speed and turn
    rate are its `speed` and `turn_rate` columns (`SPEED_COLUMN_KINDS`), its heading the
    `heading` column. Derived signals: speed = |v| [m/s] for every other kind (a `speed`
    column is ignored);
    course = atan2(v_y, v_x) [rad] (0 at rest, NumPy's convention); rotor_speed =
    sqrt(xi / c_f) [Hz] when no rotor_speed_i columns are given (c_f in N/Hz^2 from the
    vehicle file).
    """
    out: dict[str, np.ndarray] = {}
    for name in names:
        recipe = signal_recipe(name, columns, rotor_count, force_coefficient, dimension,
                               kind)
        out[name] = recipe.build([column_array(columns[c]) for c in recipe.columns])
    return out


@dataclass(frozen=True, slots=True)
class SignalRecipe:
    """How a vehicle signal is made from trajectory columns: ``derive`` applied to them
    (each (K, N+1)), or, with ``derive`` None, the columns themselves as its components."""

    columns: tuple[str, ...]
    derive: Callable[[list[np.ndarray]], np.ndarray] | None = None

    def build(self, arrays: list[np.ndarray]) -> np.ndarray:
        """The signal (width, K, N+1) from its columns' arrays, in ``columns`` order."""
        if self.derive is not None:
            return self.derive(arrays)
        if len(arrays) == 1:
            return arrays[0][None]  # a view, no copy
        return np.stack(arrays, axis=0)


def column_array(values) -> np.ndarray:
    """A trajectory column as (K, N+1) (or (1, N+1)) float64, a view where it already is."""
    return np.atleast_2d(np.asarray(values, dtype=float))


def signal_recipe(name: str, columns: Mapping[str, np.ndarray], rotor_count: int,
                  force_coefficient: float | None, dimension: int = 3,
                  kind: str = "multirotor") -> SignalRecipe:
    """The recipe of vehicle signal ``name`` from the trajectory ``columns`` of a ``kind``
    vehicle (see `trajectory_signals`); TrajectoryError when a column it needs is
    missing."""

    def given(*column_names: str, derive=None) -> SignalRecipe:
        missing = [c for c in column_names if c not in columns]
        if missing:
            raise TrajectoryError(
                f"the trajectory has no column {', '.join(repr(m) for m in missing)}"
            )
        return SignalRecipe(column_names, derive)

    if name == "position":
        return given(*POSITION_COLUMNS[:dimension])
    if name == "velocity":
        return given(*VELOCITY_COLUMNS[:dimension])
    if name == "acceleration":
        return given(*("a_x", "a_y", "a_z")[:dimension])
    if name in ("heading", "turn_rate") or (name == "speed" and kind in SPEED_COLUMN_KINDS):
        return given(name)
    if name in ("speed", "horizontal_speed"):
        return given(*VELOCITY_COLUMNS[: dimension if name == "speed" else 2],
                     derive=lambda v: speed(NUMPY, v)[None])
    if name == "euler":
        return given(*EULER_COLUMNS)
    if name in EULER_COLUMNS:
        return given(name)
    if name == "angular_velocity":
        return given(*ANGULAR_VELOCITY_COLUMNS)
    if name == "course":
        return given(*VELOCITY_COLUMNS[:2], derive=lambda v: course(NUMPY, v[0], v[1])[None])
    if name == "rotor_force":
        return given(*rotor_columns("xi", rotor_count))
    if name == "rotor_speed":
        speed_columns = rotor_columns("rotor_speed", rotor_count)
        if all(c in columns for c in speed_columns):
            return given(*speed_columns)
        if force_coefficient is None:
            raise TrajectoryError("rotor_speed needs rotor_speed_i columns or a vehicle with c_f")
        return given(*rotor_columns("xi", rotor_count), derive=lambda xi: rotor_speed(
            NUMPY, np.stack(xi, axis=0), force_coefficient))
    if name.startswith("joint."):
        return given(joint_column(name))
    raise TrajectoryError(f"unknown vehicle signal '{name}'")


# an articulated vehicle's joint signals and their trajectory-table column prefixes
JOINT_COLUMN_PREFIXES = {"": "q", "rate": "qd", "torque": "tau"}


def joint_column(signal: str) -> str:
    """The table column of joint signal ``signal``: ``joint.NAME`` -> ``q_NAME`` [rad],
    ``joint.NAME.rate`` -> ``qd_NAME`` [rad/s], ``joint.NAME.torque`` -> ``tau_NAME``
    [N m]."""
    _, name, *attribute = signal.split(".")
    return f"{JOINT_COLUMN_PREFIXES[attribute[0] if attribute else '']}_{name}"


def joint_columns(prefix: str, joints: tuple[str, ...]) -> tuple[str, ...]:
    """Column names of a per-joint quantity (``q``, ``qd``, ``qdd`` or ``tau``), in joint order."""
    return tuple(f"{prefix}_{name}" for name in joints)
