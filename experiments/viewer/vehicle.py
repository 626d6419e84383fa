"""The vehicle as a moving body: its pose over time as a transform, and a body drawn
once in its own frame (arms to the rotors, the rotors' discs and thrust axes)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from stlmission.compiler.semantics.geometry import rotation_matrices
from stlmission.experiments.viewer import entities
from stlmission.experiments.viewer.frames import quaternions
from stlmission.experiments.viewer.recording import require_rerun, time_column

if TYPE_CHECKING:
    import rerun as rr

    from stlmission.compiler.vehicles.multirotor import Vehicle

# [m] drawn sizes: body axes, a rotor's disc radius, its thrust axis
AXIS_LENGTH = 0.3
ROTOR_RADIUS = 0.08
THRUST_LENGTH = 0.15


def log_vehicle_pose(recording: rr.RecordingStream, times: np.ndarray, positions: np.ndarray,
                     rpy: np.ndarray) -> None:
    """The vehicle's pose at ``times`` [s]: positions (T, 3) [m] and ZYX Euler angles
    (T, 3) [rad] (the mission's roll, pitch, yaw)."""
    rr = require_rerun()
    recording.send_columns(entities.VEHICLE, indexes=[time_column(times)],
                           columns=rr.Transform3D.columns(
                               translation=np.asarray(positions, dtype=float),
                               quaternion=quaternions(rotation_matrices(np.asarray(rpy)))))
    recording.log(entities.VEHICLE, rr.TransformAxes3D(AXIS_LENGTH), static=True)


def log_vehicle_body(recording: rr.RecordingStream, vehicle: Vehicle | None) -> None:
    """The body in its own frame: arms from the centre of mass to each rotor, each rotor
    a labelled point of its disc's radius with an arrow along its thrust axis; a point
    alone for a vehicle without rotors."""
    rr = require_rerun()
    rotors = getattr(vehicle, "rotors", ())
    if not rotors:
        recording.log(entities.VEHICLE_BODY, rr.Points3D([[0.0, 0.0, 0.0]], radii=0.1),
                      static=True)
        return
    positions = np.array([rotor.position for rotor in rotors], dtype=float)
    axes = np.array([rotor.axis for rotor in rotors], dtype=float)
    recording.log(f"{entities.VEHICLE_BODY}/arms",
                  rr.LineStrips3D([[[0.0, 0.0, 0.0], p] for p in positions], radii=0.01,
                                  colors=[(60, 60, 60)]), static=True)
    recording.log(f"{entities.VEHICLE_BODY}/rotors",
                  rr.Points3D(positions, radii=ROTOR_RADIUS, colors=[(90, 90, 200, 160)],
                              labels=[str(i) for i in range(1, len(rotors) + 1)],
                              show_labels=False), static=True)
    recording.log(f"{entities.VEHICLE_BODY}/thrust",
                  rr.Arrows3D(origins=positions, vectors=THRUST_LENGTH * axes,
                              colors=[(200, 60, 60)]), static=True)
