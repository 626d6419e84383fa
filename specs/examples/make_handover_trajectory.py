"""Writes handover_trajectory.csv: a hand-made flight for the handover mission (left
approach), for trying `stlmission robustness` without planning first.

Waypoints (world frame, m) flown with smooth-step timing; yaw follows the direction of
motion while moving; rotor forces at the tilted hexarotor's hover value. It is not
dynamically exact (that is the planner's job), only a plausible recorded trajectory.
Run: python specs/examples/make_handover_trajectory.py
"""

from pathlib import Path

import numpy as np
import pandas as pd

STEP = 0.1  # s
SAMPLES = 171  # k = 0..170, horizon 17 s
HOVER_FORCE = 3.915  # N per rotor (tilted hexarotor, compiler.vehicles.multirotor.hover_forces)
C_F = 11.5e-4  # N / Hz^2
# (time [s], position [m]); the vehicle rests between equal consecutive waypoints.
WAYPOINTS = [
    (0.0, (-1.8, 0.0, 1.0)),
    (2.0, (-1.2, 1.4, 1.2)),
    (4.4, (1.8, 1.4, 1.3)),
    (9.5, (1.8, 1.4, 1.3)),
    (13.4, (1.0, 1.0, 1.0)),
    (17.0, (1.0, 1.0, 1.0)),
]


def positions(t: np.ndarray) -> np.ndarray:
    out = np.empty((t.size, 3))
    for (t0, p0), (t1, p1) in zip(WAYPOINTS, WAYPOINTS[1:], strict=False):
        inside = (t >= t0) & (t <= t1)
        s = (t[inside] - t0) / (t1 - t0)
        blend = 3 * s**2 - 2 * s**3  # smooth step: zero velocity at each waypoint
        out[inside] = np.array(p0) + blend[:, None] * (np.array(p1) - np.array(p0))
    return out


def main() -> None:
    t = np.arange(SAMPLES) * STEP
    p = positions(t)
    v = np.gradient(p, STEP, axis=0)
    speed = np.linalg.norm(v[:, :2], axis=1)
    yaw = np.unwrap(np.where(speed > 1e-3, np.arctan2(v[:, 1], v[:, 0]), 0.0))
    for k in range(1, SAMPLES):  # keep the last heading while at rest
        if speed[k] <= 1e-3:
            yaw[k] = yaw[k - 1]
    table = {"t": t, "p_x": p[:, 0], "p_y": p[:, 1], "p_z": p[:, 2],
             "roll": 0.0, "pitch": 0.0, "yaw": yaw,
             "v_x": v[:, 0], "v_y": v[:, 1], "v_z": v[:, 2],
             "omega_x": 0.0, "omega_y": 0.0, "omega_z": np.gradient(yaw, STEP)}
    for i in range(1, 7):
        table[f"xi_{i}"] = HOVER_FORCE
        table[f"rotor_speed_{i}"] = np.sqrt(HOVER_FORCE / C_F)
    pd.DataFrame(table).to_csv(Path(__file__).with_name("handover_trajectory.csv"),
                               index=False, float_format="%.6f")


if __name__ == "__main__":
    main()
