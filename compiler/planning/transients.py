"""The smoothness figures of a trajectory table (README "Trajectory tables"): peak
rotor-force rate, peak body rate, peak tilt, and the integrals of squared jerk and of
squared rotor-force rates. They test a claim such as "smoother, lower propeller speed"
with numbers rather than plots."""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
import pandas as pd

from stlmission.compiler.semantics.signals import TrajectoryError, rotor_columns

VELOCITY = ("v_x", "v_y", "v_z")
ANGULAR_VELOCITY = ("omega_x", "omega_y", "omega_z")
ROTOR_FORCE = re.compile(r"xi_(\d+)")


@dataclass(frozen=True, slots=True)
class Transients:
    """Smoothness figures of one trajectory.

    max_rotor_force_rate: max over rotors and steps of |xi_dot| [N/s].
    max_angular_speed: max over samples of |omega| (body rates) [rad/s].
    max_tilt: max over samples of the angle between body z and world z [deg].
    jerk_integral: integral over the horizon of |d^3 p / dt^3|^2 [m^2/s^5].
    rotor_force_rate_integral: integral over the horizon of |xi_dot|^2, summed over
        rotors [N^2/s].
    """

    max_rotor_force_rate: float
    max_angular_speed: float
    max_tilt: float
    jerk_integral: float
    rotor_force_rate_integral: float

    def as_dict(self) -> dict[str, float]:
        """The figures by name, with their units in the names."""
        return {
            "max_rotor_force_rate_n_s": self.max_rotor_force_rate,
            "max_angular_speed_rad_s": self.max_angular_speed,
            "max_tilt_deg": self.max_tilt,
            "jerk_integral_m2_s5": self.jerk_integral,
            "rotor_force_rate_integral_n2_s": self.rotor_force_rate_integral,
        }


def transients(table: pd.DataFrame) -> Transients:
    """The smoothness figures of a trajectory table on a uniform clock.

    Jerk: second differences of the sampled velocity over the step, so a velocity linear
    in time (constant acceleration) has jerk 0; its integral is the sum of |jerk|^2 times
    the step over the N - 1 interior points. Rotor-force rates: the input columns u_i
    (rows 0..N-1: the last row's input is not used) when the table has them, else forward
    differences of xi_i (the same values for piecewise-constant inputs); the integral is
    the sum of their squares times the step. Tilt: arccos(cos(roll) cos(pitch)), the
    angle between body z and world z for ZYX Euler angles.
    """
    step = _step(table)
    rotors = _rotor_count(table)
    velocity = _columns(table, VELOCITY)
    jerk = np.diff(velocity, n=2, axis=0) / step**2
    rates = _rotor_force_rates(table, rotors, step)
    omega = _columns(table, ANGULAR_VELOCITY)
    attitude = _columns(table, ("roll", "pitch"))
    tilt = np.arccos(np.clip(np.cos(attitude[:, 0]) * np.cos(attitude[:, 1]), -1.0, 1.0))
    return Transients(
        max_rotor_force_rate=float(np.abs(rates).max(initial=0.0)),
        max_angular_speed=float(np.linalg.norm(omega, axis=1).max()),
        max_tilt=float(np.degrees(tilt.max())),
        jerk_integral=float(np.sum(jerk**2) * step),
        rotor_force_rate_integral=float(np.sum(rates**2) * step),
    )


def _step(table: pd.DataFrame) -> float:
    """The table's sample period [s]; a table needs at least three samples on a uniform
    clock for a jerk."""
    if "t" not in table.columns:
        raise TrajectoryError("the trajectory has no column 't' (time in s)")
    t = table["t"].to_numpy(dtype=float)
    if len(t) < 3:
        raise TrajectoryError(
            f"the trajectory has {len(t)} samples; its jerk needs at least 3")
    steps = np.diff(t)
    step = float(steps.mean())
    if step <= 0 or not np.allclose(steps, step, rtol=1e-6, atol=1e-9):
        raise TrajectoryError("the trajectory's times are not a uniform increasing clock")
    return step


def _rotor_count(table: pd.DataFrame) -> int:
    """How many rotors the table's xi_1.. columns describe (numbered from 1, no gaps)."""
    numbers = sorted(int(m.group(1)) for name in table.columns
                     if (m := ROTOR_FORCE.fullmatch(str(name))))
    if not numbers:
        raise TrajectoryError("the trajectory has no rotor-force columns xi_1, xi_2, ...")
    if numbers != list(range(1, len(numbers) + 1)):
        raise TrajectoryError(
            f"the trajectory's rotor-force columns are not xi_1..xi_{len(numbers)}")
    return len(numbers)


def _rotor_force_rates(table: pd.DataFrame, rotors: int, step: float) -> np.ndarray:
    """xi_dot at steps 0..N-1 [N/s], shape (N, rotors)."""
    inputs = rotor_columns("u", rotors)
    if all(name in table.columns for name in inputs):
        return _columns(table, inputs)[:-1]
    return np.diff(_columns(table, rotor_columns("xi", rotors)), axis=0) / step


def _columns(table: pd.DataFrame, names: tuple[str, ...]) -> np.ndarray:
    """The named columns as a (samples, len(names)) float array."""
    missing = [name for name in names if name not in table.columns]
    if missing:
        raise TrajectoryError(f"the trajectory has no column {missing[0]!r}")
    values = table[list(names)].to_numpy(dtype=float)
    if not np.all(np.isfinite(values)):
        raise TrajectoryError(f"the trajectory's columns {', '.join(names)} are not finite")
    return values
