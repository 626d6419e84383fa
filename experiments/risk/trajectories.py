"""Trajectory tables for risk analysis: a piecewise-linear flight and a content hash."""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence

import numpy as np
import pandas as pd


def piecewise_linear_trajectory(
    waypoints: Sequence[Sequence[float]],
    times: Sequence[float],
    step: float,
    horizon: float,
    rotor_count: int = 6,
    rotor_speed: float = 60.0,
) -> pd.DataFrame:
    """A trajectory table through ``waypoints`` [m] reached at ``times`` [s].

    Positions are linearly interpolated on t = 0, step, ..., horizon (held after the last
    waypoint); velocity [m/s] is the forward difference (0 at the end), yaw [rad] follows
    the course while moving (held at rest), roll = pitch = 0, angular velocity 0, and
    every rotor spins at ``rotor_speed`` [Hz]. Meant for tests and benchmarks.
    """
    points = np.asarray(waypoints, dtype=float)
    stamps = np.asarray(times, dtype=float)
    t = np.round(np.arange(0.0, horizon + step / 2, step), 12)
    position = np.stack([np.interp(t, stamps, points[:, i]) for i in range(3)], axis=1)
    velocity = np.zeros_like(position)
    velocity[:-1] = np.diff(position, axis=0) / step
    speed = np.linalg.norm(velocity[:, :2], axis=1)
    yaw = np.zeros(t.size)
    current = 0.0
    for k in range(t.size):
        if speed[k] > 1e-9:
            current = math.atan2(velocity[k, 1], velocity[k, 0])
        yaw[k] = current
    table = {"t": t}
    for i, axis in enumerate("xyz"):
        table[f"p_{axis}"] = position[:, i]
    table.update(roll=np.zeros(t.size), pitch=np.zeros(t.size), yaw=yaw)
    for i, axis in enumerate("xyz"):
        table[f"v_{axis}"] = velocity[:, i]
    for axis in "xyz":
        table[f"omega_{axis}"] = np.zeros(t.size)
    for j in range(1, rotor_count + 1):
        table[f"rotor_speed_{j}"] = np.full(t.size, float(rotor_speed))
    return pd.DataFrame(table)


def trajectory_plan_id(trajectory: pd.DataFrame) -> str:
    """A plan id from the numeric content of a trajectory (sha256, 16 hex digits)."""
    digest = hashlib.sha256()
    for column in sorted(trajectory.columns):
        digest.update(str(column).encode())
        digest.update(np.ascontiguousarray(trajectory[column].to_numpy(dtype=float)).tobytes())
    return digest.hexdigest()[:16]
