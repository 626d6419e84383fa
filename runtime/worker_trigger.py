"""The third trigger, "the worker moved": the observed pose of each mission frame against
the pose the active plan was made for, debounced (``docs/runtime.md``, "The worker
moved")."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from stlmission.compiler.semantics.geometry import FramePose, rotation_matrix
from stlmission.runtime.config import WorkerConfig

__all__ = ["PoseChange", "WorkerTrigger", "pose_difference"]


def pose_difference(a: FramePose, b: FramePose) -> tuple[float, float]:
    """(distance [m] between the origins, angle [rad] of the rotation from b to a)."""
    distance = float(np.linalg.norm(np.asarray(a.position) - np.asarray(b.position)))
    relative = np.asarray(a.rotation) @ np.asarray(b.rotation).T
    cosine = (float(np.trace(relative)) - 1.0) / 2.0
    return distance, math.acos(max(-1.0, min(1.0, cosine)))


@dataclass(frozen=True)
class PoseChange:
    """A frame observed away from its planned pose: by ``distance`` [m] and ``angle``
    [rad]; ``observed`` holds every frame's observed pose (what the re-plan is for)."""

    frame: str
    distance: float
    angle: float
    observed: Mapping[str, FramePose]

    def describe(self) -> str:
        """One sentence for the event's reason."""
        return (f"worker moved: frame '{self.frame}' {self.distance:.3f} m, "
                f"{math.degrees(self.angle):.1f} deg from the plan's pose")


class WorkerTrigger:
    """Compares observed frame poses with the active plan's and the last request's.

    A frame triggers when its observed pose differs from the pose the active plan was made
    for by more than a threshold (position or angle) *and* from the pose of the last
    mission re-plan requested (adopted or not) by more than a threshold: one request per
    pose change, never one per check while a worker stands still at a place no plan could
    serve.

    Args:
        planned: The poses the flight's first plan was made for (the nominal ones).
        config: Thresholds and observation noise (``[worker]``).
        seed: Seed of the observation noise.
    """

    def __init__(self, planned: Mapping[str, FramePose], config: WorkerConfig, seed: int):
        self.planned = dict(planned)
        self.nominal = dict(planned)
        self.requested: dict[str, FramePose] = {}
        # where the runtime believes each frame is: its last observed pose beyond the
        # thresholds of the one before (a request's, or a return the runtime saw)
        self.believed: dict[str, FramePose] = dict(planned)
        # (time [s], poses) from which each belief held: what a re-plan judges the flown
        # samples against
        self.history: list[tuple[float, dict[str, FramePose]]] = []
        self.config = config
        self.rng = np.random.default_rng([seed, 14])

    def observe(self, true: Mapping[str, FramePose]) -> dict[str, FramePose]:
        """The observed poses: the true ones with Gaussian noise on the position (per axis)
        and on the yaw (``[worker] position_noise``, ``angle_noise``)."""
        c = self.config
        if c.position_noise <= 0.0 and c.angle_noise <= 0.0:
            return dict(true)
        observed = {}
        for name, pose in true.items():
            offset = self.rng.normal(0.0, c.position_noise, 3) if c.position_noise else 0.0
            yaw = float(self.rng.normal(0.0, c.angle_noise)) if c.angle_noise else 0.0
            observed[name] = FramePose(np.asarray(pose.position) + offset,
                                       rotation_matrix(0.0, 0.0, yaw) @ np.asarray(pose.rotation))
        return observed

    def _beyond(self, a: FramePose, b: FramePose) -> bool:
        distance, angle = pose_difference(a, b)
        return distance > self.config.position_threshold or angle > self.config.angle_threshold

    def change(self, observed: Mapping[str, FramePose]) -> PoseChange | None:
        """The first frame that moved beyond the thresholds (see the class docstring)."""
        for name, pose in observed.items():
            planned = self.planned.get(name)
            if planned is None or not self._beyond(pose, planned):
                continue
            last = self.requested.get(name)
            if last is not None and not self._beyond(pose, last):
                continue
            distance, angle = pose_difference(pose, planned)
            return PoseChange(name, distance, angle, dict(observed))
        return None

    def requested_for(self, change: PoseChange, t: float) -> None:
        """Records that a mission re-plan was requested at t [s] for ``change.observed``."""
        self.requested.update(change.observed)
        self._believe(t, dict(change.observed))

    def seen(self, observed: Mapping[str, FramePose], t: float) -> None:
        """Records the poses observed at a check at t [s] that asked for no re-plan: a frame
        seen beyond the thresholds of where it was believed to be (back within those of
        the planned pose after a refused request, or again at a place a request was
        refused for) is believed there from t on, so a later re-plan judges the samples
        flown meanwhile where the runtime saw it."""
        moved = {name: pose for name, pose in observed.items()
                 if name in self.believed and self._beyond(pose, self.believed[name])}
        if moved:
            self._believe(t, moved)

    def _believe(self, t: float, poses: dict[str, FramePose]) -> None:
        self.believed.update(poses)
        self.history.append((t, poses))

    def timed_poses(self, times: np.ndarray, now: float,
                    observed: Mapping[str, FramePose]) -> dict[str, FramePose]:
        """Each frame's timed pose on the mission grid ``times`` (N+1,) [s] for a re-plan
        at ``now`` [s]: ``observed`` from ``now`` on; before it, the pose believed at each
        sample (the last request's or seen return's at or before it, the nominal pose
        before the first)."""
        out = {}
        for name in self.nominal:
            before = [self.nominal[name], *(poses[name] for _, poses in self.history
                                           if name in poses)]
            starts = [-np.inf, *(t for t, poses in self.history if name in poses)]
            index = np.searchsorted(np.asarray(starts), times + 1e-9, side="right") - 1
            index[times >= now - 1e-9] = len(before)
            tracks = [*before, observed.get(name, before[-1])]
            out[name] = FramePose(
                np.stack([np.asarray(tracks[i].position, dtype=float) for i in index]),
                np.stack([np.asarray(tracks[i].rotation, dtype=float) for i in index]),
                timed=True)
        return out

    def adopted(self, change: PoseChange) -> None:
        """Records that the active plan is now made for ``change.observed``."""
        self.planned.update(change.observed)
