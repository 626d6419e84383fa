"""A re-plan's warm start: the old plan carried along with the frame that moved (a
worker who stepped aside), so the regions in that frame see the trajectory they saw
before (docs/planner.md, "Re-planning")."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from stlmission.compiler.semantics.geometry import FramePose

BLEND_S = 1.0  # [s] from the prefix's last state to the carried plan
MOVE_TOLERANCE = 1e-9  # [m], [-]: a pose this close to the old one has not moved
TILT_TOLERANCE = 1e-6  # [rad]: a change of roll or pitch below this is none


def final_poses(poses: Mapping[str, FramePose]) -> dict[str, FramePose]:
    """Each frame's last pose (a timed pose's at sample N; an untimed pose as it is)."""
    return {name: FramePose(np.asarray(pose.position)[-1], np.asarray(pose.rotation)[-1])
            if pose.timed else pose for name, pose in poses.items()}


def moved_frame(old: Mapping[str, FramePose], new: Mapping[str, FramePose]
                ) -> tuple[FramePose, FramePose] | None:
    """(old pose, new pose) of the one frame whose pose changed; None when none or more
    than one moved (then no single rigid motion carries the plan)."""
    moved = [name for name, pose in new.items() if name in old and not (
        np.allclose(pose.position, old[name].position, atol=MOVE_TOLERANCE)
        and np.allclose(pose.rotation, old[name].rotation, atol=MOVE_TOLERANCE))]
    if len(moved) != 1:
        return None
    return old[moved[0]], new[moved[0]]


def turns_about_z(before: FramePose, after: FramePose) -> bool:
    """Whether ``before`` -> ``after`` is a yaw rotation (about the world's z) and a
    translation: a free flyer's dynamics are invariant under it (gravity is along z), so
    the old plan carried with it is dynamically feasible with the old inputs."""
    R = np.asarray(after.rotation, float) @ np.asarray(before.rotation, float).T
    return bool(np.hypot(R[2, 0], R[2, 1]) <= TILT_TOLERANCE)


def carried_states(states: np.ndarray, before: FramePose, after: FramePose, start: int,
                   blend_steps: int, junction: np.ndarray | None = None) -> np.ndarray:
    """The multirotor states (nx, N+1) of a plan made for a frame at ``before``, moved
    rigidly with the frame to ``after`` from sample ``start`` on: positions and world
    velocities by the frame's motion, the heading by its change of yaw (roll and pitch
    stay: gravity does not turn with the frame), body rates, rotor forces and an arm's
    joint states as they were (they are body-relative). Over ``blend_steps`` samples
    after ``start`` the carried plan is blended in from the uncarried one shifted to
    ``junction`` (the state at ``start``, e.g. the prefix's last; default the plan's
    own), so sample ``start`` is ``junction`` itself. Samples before ``start`` are
    returned as they were."""
    R = np.asarray(after.rotation, float) @ np.asarray(before.rotation, float).T
    yaw = float(np.arctan2(R[1, 0], R[0, 0]))
    carried = states.copy()
    tail = states[:, start:]
    moved = carried[:, start:]
    moved[0:3] = R @ (tail[0:3] - np.asarray(before.position, float)[:, None]) \
        + np.asarray(after.position, float)[:, None]
    moved[5] = tail[5] + yaw
    moved[6:9] = R @ tail[6:9]
    shift = np.zeros(states.shape[0]) if junction is None else junction - states[:, start]
    weight = blend_weights(tail.shape[1], blend_steps)
    moved[:] = weight * moved + (1.0 - weight) * (tail + shift[:, None])
    return carried


def blend_weights(length: int, blend_steps: int) -> np.ndarray:
    """(length,) weights rising smoothly (C1) from 0 at the first sample to 1 after
    ``blend_steps`` samples."""
    if blend_steps <= 0:
        return np.ones(length)
    s = np.clip(np.arange(length) / blend_steps, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)
