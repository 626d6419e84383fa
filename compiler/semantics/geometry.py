"""Regions as half-space faces, and frame poses that move them."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from stlmission.compiler import ir


@dataclass(frozen=True, slots=True)
class FramePose:
    """Pose of a frame in the world: origin (3,) or (K, 3) [m]; rotation (3, 3) or
    (K, 3, 3) mapping frame coordinates to world coordinates."""

    position: np.ndarray
    rotation: np.ndarray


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
    """World-frame faces of a region: (F, 3), (F,) or, for a batch of poses, (K, F, 3),
    (K, F). A face n . q <= b in frame coordinates q = R^T (p - o) becomes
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
