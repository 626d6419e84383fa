"""Regions as half-space faces, and frame poses that move them."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.semantics.expressions import MonitorError


@dataclass(frozen=True, slots=True)
class FramePose:
    """Pose of a frame in the world: origin [m] and rotation mapping frame coordinates to
    world coordinates.

    Untimed (``timed=False``, the common case): one pose, position (3,) and rotation
    (3, 3), or a batch of K poses, (K, 3) and (K, 3, 3). Timed (``timed=True``): a pose per
    sample k = 0..N of the trajectory, position (N+1, 3) and rotation (N+1, 3, 3), or a
    batch of K such tracks, (K, N+1, 3) and (K, N+1, 3, 3); a timed pose has as many
    samples as the trajectory it is evaluated on, and a padded horizon holds its last pose.
    Build timed poses with `FramePose.over_time` (from a table) or `FramePose.moved_at`.
    """

    position: np.ndarray
    rotation: np.ndarray
    timed: bool = False

    def __post_init__(self) -> None:
        single = 2 if self.timed else 1
        if np.ndim(self.position) not in (single, single + 1):
            raise MonitorError(
                f"a{' timed' if self.timed else 'n untimed'} frame pose has a position of "
                f"shape {np.shape(self.position)}; expected "
                + ("(N+1, 3) or (K, N+1, 3)" if self.timed else "(3,) or (K, 3)"))
        if np.shape(self.rotation) != np.shape(self.position)[:-1] + (3, 3):
            raise MonitorError(
                f"a frame pose's rotation has shape {np.shape(self.rotation)}; its position "
                f"{np.shape(self.position)} needs {np.shape(self.position)[:-1] + (3, 3)}")

    @property
    def batch(self) -> int | None:
        """K for a batch of poses (or of timed tracks), None for one."""
        return np.shape(self.position)[0] if np.ndim(self.position) == (3 if self.timed else 2) \
            else None

    @property
    def length(self) -> int | None:
        """N+1, the number of samples of a timed pose; None for an untimed one."""
        return np.shape(self.position)[-2] if self.timed else None

    @classmethod
    def moved_at(cls, k: int, before: FramePose, after: FramePose, length: int) -> FramePose:
        """A timed pose of ``length`` samples held at ``before`` on samples 0..k-1 and at
        ``after`` from sample k on (e.g. a worker who steps aside at t = k * step). Both
        untimed, each one pose or a batch of K poses."""
        if before.timed or after.timed:
            raise MonitorError("FramePose.moved_at takes two untimed poses")
        if not 0 <= k <= length:
            raise MonitorError(f"a pose moved at sample {k} of a trajectory of {length}")
        moved = (np.arange(length) >= k)[:, None]
        position = np.where(moved, np.expand_dims(after.position, -2),
                            np.expand_dims(before.position, -2))
        rotation = np.where(moved[..., None], np.expand_dims(after.rotation, -3),
                            np.expand_dims(before.rotation, -3))
        return cls(position, rotation, timed=True)

    @classmethod
    def over_time(cls, table, times: np.ndarray) -> FramePose:
        """A timed pose on the grid ``times`` (N+1,) [s] from a table (DataFrame or dict of
        arrays) with columns t [s], x, y, z [m], roll, pitch, yaw [rad]: at each grid time
        the pose of the last row at or before it (held from one row to the next)."""
        columns = {c: np.asarray(table[c], dtype=float)
                   for c in ("t", "x", "y", "z", "roll", "pitch", "yaw")
                   if _has_column(table, c)}
        missing = [c for c in ("t", "x", "y", "z", "roll", "pitch", "yaw") if c not in columns]
        if missing:
            raise MonitorError(f"the pose table has no column {', '.join(map(repr, missing))}")
        t = columns["t"]
        if t.size == 0 or np.any(np.diff(t) <= 0):
            raise MonitorError("the pose table's times t must increase strictly")
        times = np.asarray(times, dtype=float)
        if times[0] < t[0]:
            raise MonitorError(
                f"the pose table starts at t = {t[0]:g} s, after the mission's first sample "
                f"at {times[0]:g} s")
        # a tolerance of a thousandth of a step: a table written on the grid hits its rows
        tolerance = 1e-3 * (float(np.min(np.diff(times))) if times.size > 1 else 1.0)
        row = np.searchsorted(t, times + tolerance, side="right") - 1
        position = np.stack([columns[c][row] for c in ("x", "y", "z")], axis=1)
        rpy = np.stack([columns[c][row] for c in ("roll", "pitch", "yaw")], axis=1)
        return cls(position, rotation_matrices(rpy), timed=True)


def _has_column(table, name: str) -> bool:
    return name in (table.columns if hasattr(table, "columns") else table)


def held_pose(pose: FramePose, length: int) -> FramePose:
    """A timed pose extended to ``length`` samples by holding its last pose (the padded
    horizon); an untimed pose as it is."""
    if not pose.timed or pose.length == length:
        return pose
    pad = length - pose.length
    position = np.concatenate(
        [pose.position, np.repeat(pose.position[..., -1:, :], pad, axis=-2)], axis=-2)
    rotation = np.concatenate(
        [pose.rotation, np.repeat(pose.rotation[..., -1:, :, :], pad, axis=-3)], axis=-3)
    return FramePose(position, rotation, timed=True)


def check_pose_lengths(frames: Mapping[str, FramePose], length: int) -> None:
    """MonitorError unless every timed pose has ``length`` samples (the trajectory's)."""
    for name, pose in frames.items():
        if pose.timed and pose.length != length:
            raise MonitorError(
                f"frame '{name}' has a timed pose of {pose.length} samples; the trajectory "
                f"has {length}")


def rotation_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) (ZYX Euler angles, radians)."""
    return rotation_matrices(np.array([[roll, pitch, yaw]]))[0]


def rotation_matrices(rpy: np.ndarray) -> np.ndarray:
    """(K, 3, 3) rotations from (K, 3) roll, pitch, yaw [rad] (ZYX)."""
    r, p, y = rpy[:, 0], rpy[:, 1], rpy[:, 2]
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    out = np.empty((rpy.shape[0], 3, 3))
    out[:, 0, 0] = cy * cp
    out[:, 0, 1] = cy * sp * sr - sy * cr
    out[:, 0, 2] = cy * sp * cr + sy * sr
    out[:, 1, 0] = sy * cp
    out[:, 1, 1] = sy * sp * sr + cy * cr
    out[:, 1, 2] = sy * sp * cr - cy * sr
    out[:, 2, 0] = -sp
    out[:, 2, 1] = cp * sr
    out[:, 2, 2] = cp * cr
    return out


def frame_pose(frame: ir.Frame) -> FramePose:
    """The nominal pose the mission declares for a frame."""
    return FramePose(np.array(frame.position), rotation_matrix(*frame.rpy))


def shape_faces(shape: ir.Box | ir.Polytope) -> tuple[np.ndarray, np.ndarray]:
    """Unit outward normals (F, 3) and offsets (F,) with inside = normals @ p <= offsets."""
    if isinstance(shape, ir.Box):
        eye = np.eye(len(shape.lo))
        normals = np.vstack([eye, -eye])
        offsets = np.concatenate([np.array(shape.hi), -np.array(shape.lo)])
        return normals, offsets
    return np.array(shape.normals, dtype=float), np.array(shape.offsets, dtype=float)


def region_faces(
    region: ir.Region, frames: Mapping[str, FramePose]
) -> tuple[np.ndarray, np.ndarray]:
    """World-frame faces of a region: (F, 3), (F,) or, for a batch of poses or a timed
    pose, the leading axes of its position before the faces: (K, F, 3), (K, F) for a batch,
    (N+1, F, 3), (N+1, F) for a timed pose, (K, N+1, F, 3), (K, N+1, F) for timed tracks.
    A face n . q <= b in frame coordinates q = R^T (p - o) becomes
    (R n) . p <= b + (R n) . o in the world."""
    normals, offsets = shape_faces(region.shape)
    if region.frame is None:
        return normals, offsets
    if region.frame not in frames:
        raise KeyError(f"no pose for frame '{region.frame}'")
    pose = frames[region.frame]
    world_normals = np.einsum("...ij,fj->...fi", pose.rotation, normals)
    world_offsets = offsets + np.einsum("...fi,...i->...f", world_normals, pose.position)
    return world_normals, world_offsets


def deepest_margin(normals: np.ndarray, offsets: np.ndarray,
                   bounds: tuple[np.ndarray, np.ndarray] | None = None) -> float:
    """max over p (within ``bounds`` = (lo, hi) if given) of min_i (b_i - n_i . p) [m]: for
    unit normals the Chebyshev radius of {p : n_i . p <= b_i}; +inf when unbounded (a
    half-space) or when HiGHS proves nothing, so a caller never relies on a bound it
    cannot prove. A linear program in (p, s), solved by HiGHS."""
    import highspy  # only polytopes and the MILP need it: a mission of boxes loads without

    model = highspy.Highs()
    model.silent()
    lo, hi = bounds if bounds is not None else (None, None)
    dimension = normals.shape[1]
    p = model.addVariables(
        dimension,
        lb=[-highspy.kHighsInf] * dimension if lo is None else np.ravel(lo).tolist(),
        ub=[highspy.kHighsInf] * dimension if hi is None else np.ravel(hi).tolist())
    s = model.addVariable(lb=-highspy.kHighsInf, ub=highspy.kHighsInf)
    model.addConstrs(*(normals @ p + s <= offsets))
    model.maximize(s)
    if model.getModelStatus() != highspy.HighsModelStatus.kOptimal:
        return float("inf")
    return float(model.val(s))
