"""The mission's frames (the worker's among them) as transforms over time: their nominal
pose for a plan, where they really were for a flight."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from stlmission.compiler.semantics.geometry import rotation_matrices
from stlmission.experiments.viewer import entities
from stlmission.experiments.viewer.recording import require_rerun, time_column

if TYPE_CHECKING:
    import rerun as rr

    from stlmission.mission import Mission

# [m] drawn length of a frame's axes
AXIS_LENGTH = 0.5


@dataclass(frozen=True, slots=True)
class FrameTrack:
    """A frame's pose at each of T times: origins (T, 3) [m] and rotations (T, 3, 3)
    mapping frame coordinates to world coordinates."""

    name: str
    positions: np.ndarray
    rotations: np.ndarray


def nominal_tracks(mission: Mission, samples: int) -> list[FrameTrack]:
    """Every frame held at the pose the mission declares, for ``samples`` times."""
    tracks = []
    for name, pose in mission.frame_poses().items():
        position = np.asarray(pose.position, dtype=float).reshape(3)
        rotation = np.asarray(pose.rotation, dtype=float).reshape(3, 3)
        tracks.append(FrameTrack(name, np.repeat(position[None], samples, axis=0),
                                 np.repeat(rotation[None], samples, axis=0)))
    return tracks


def flown_tracks(mission: Mission, table: pd.DataFrame) -> list[FrameTrack]:
    """Every frame where it really was during a flight: the flight table's
    ``frame_<name>_{x,y,z,yaw}`` columns. A worker turns about the vertical, so the pose
    is the nominal rotation turned by the yaw it moved (exact for `runtime.disturbances`'
    worker moves); a frame without columns stays at its nominal pose."""
    tracks = []
    for nominal in nominal_tracks(mission, len(table)):
        columns = [f"frame_{nominal.name}_{axis}" for axis in ("x", "y", "z", "yaw")]
        if not set(columns) <= set(table.columns):
            tracks.append(nominal)
            continue
        rotation = nominal.rotations[0]
        turned = table[columns[3]].to_numpy(dtype=float) - math.atan2(rotation[1, 0],
                                                                      rotation[0, 0])
        turns = rotation_matrices(np.column_stack([np.zeros_like(turned),
                                                   np.zeros_like(turned), turned]))
        tracks.append(FrameTrack(nominal.name, table[columns[:3]].to_numpy(dtype=float),
                                 turns @ rotation))
    return tracks


def log_frames(recording: rr.RecordingStream, tracks: list[FrameTrack],
               times: np.ndarray) -> None:
    """Each frame's pose at ``times`` [s] as its entity's transform, with its axes and
    its name drawn at its origin."""
    rr = require_rerun()
    for track in tracks:
        entity = entities.frame(track.name)
        recording.send_columns(entity, indexes=[time_column(times)],
                               columns=rr.Transform3D.columns(
                                   translation=track.positions,
                                   quaternion=quaternions(track.rotations)))
        recording.log(entity, rr.TransformAxes3D(AXIS_LENGTH), static=True)
        recording.log(f"{entity}/origin", rr.Points3D([[0.0, 0.0, 0.0]], radii=0.04,
                                                      colors=[(128, 0, 128)],
                                                      labels=[f"frame {track.name}"]),
                      static=True)


def quaternions(rotations: np.ndarray) -> np.ndarray:
    """Unit quaternions (T, 4) as (x, y, z, w), Rerun's order, of rotations (T, 3, 3)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(np.asarray(rotations, dtype=float)).as_quat()
