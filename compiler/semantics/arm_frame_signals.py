"""Signals of a frame on an articulated vehicle's arm (``tool.position``, ``tool.velocity``
with ``tool`` an `ir.ArmPoint`): the forward kinematics of the chain of revolute joints
from the root link, written once over an expression algebra (NumPy rows (1, B, L), CasADi
rows 1 x L) as `frame_signals` is for a point of a rigid body.

With p the root link's origin [m], R = R(eta) its axes (ZYX, body to world), v its velocity
(world) [m/s] and omega its body angular velocity [rad/s]; joint i with placement (R_p, t)
in the previous joint's frame, unit axis a and angle q_i, rate qd_i::

    p_i = p_{i-1} + R_{i-1} t              R_i = R_{i-1} R_p Rot(a, q_i)
    v_i = v_{i-1} + w_{i-1} x (p_i - p_{i-1})      w_i = w_{i-1} + (R_i a) qd_i
    frame: p_n + R_n o,  v_n + w_n x (R_n o)       (w_0 = R omega, world axes)

Tested against Pinocchio's ``framesForwardKinematics`` and ``getFrameVelocity``
(LOCAL_WORLD_ALIGNED) on the URDF's model.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import lru_cache
from typing import Any

import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.semantics.frame_signals import RowAlgebra, rotate, rotation_rows

Matrix = list[list[Any]]  # entries: rows of samples, or floats


def arm_frame_signal(algebra: RowAlgebra, signals: Mapping[str, Any], name: str,
                     point: ir.ArmPoint) -> Any:
    """The 3-row value of ``point``'s signal ``name`` (position [m] or velocity [m/s])."""
    rotation = rotation_rows(algebra, signals["euler"])
    if name == "position":
        origin = [algebra.row(signals["position"], i) for i in range(3)]
        for link in point.chain:
            step = rotate(rotation, list(link.translation))
            origin = [origin[i] + step[i] for i in range(3)]
            rotation = _joint_rotation(algebra, rotation, link,
                                       _scalar(algebra, signals[f"joint.{link.joint}"]))
        tip = rotate(rotation, [float(c) for c in point.offset])
        return algebra.stack([origin[i] + tip[i] for i in range(3)])
    velocity = [algebra.row(signals["velocity"], i) for i in range(3)]
    spin = rotate(rotation, [algebra.row(signals["angular_velocity"], i) for i in range(3)])
    for link in point.chain:
        step = rotate(rotation, list(link.translation))
        velocity = _add(velocity, _cross(spin, step))
        rotation = _joint_rotation(algebra, rotation, link,
                                   _scalar(algebra, signals[f"joint.{link.joint}"]))
        rate = _scalar(algebra, signals[f"joint.{link.joint}.rate"])
        axis = rotate(rotation, list(link.axis))
        spin = _add(spin, [component * rate for component in axis])
    tip = rotate(rotation, [float(c) for c in point.offset])
    return algebra.stack(_add(velocity, _cross(spin, tip)))


def _scalar(algebra: RowAlgebra, value: Any) -> Any:
    """A scalar signal's one row."""
    return algebra.row(value, 0)


def _joint_rotation(algebra: RowAlgebra, rotation: Matrix, link: ir.ArmLink,
                    angle: Any) -> Matrix:
    """R_{i-1} R_p Rot(a, q): Rot = a a^T + (I - a a^T) cos q + [a]x sin q, its constant
    parts folded into R_{i-1} R_p first (zeros skipped)."""
    cos, sin = algebra.call("cos", angle), algebra.call("sin", angle)
    out = []
    for i in range(3):
        row = []
        for j in range(3):
            parts = []
            for coefficients, factor in zip(_rotation_parts(link), (None, cos, sin),
                                            strict=True):
                combined = _combine(rotation[i], coefficients[:, j])
                if combined is not None:
                    parts.append(combined if factor is None else combined * factor)
            row.append(sum(parts[1:], parts[0]) if parts else 0.0)
        out.append(row)
    return out


@lru_cache(maxsize=256)
def _rotation_parts(link: ir.ArmLink) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """R_p a a^T, R_p (I - a a^T) and R_p [a]x: the constant factors of `_joint_rotation`'s
    1, cos q and sin q parts."""
    placement = np.array(link.rotation, dtype=float).reshape(3, 3)
    a = np.array(link.axis, dtype=float)
    along = np.outer(a, a)
    skew = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return placement @ along, placement @ (np.eye(3) - along), placement @ skew


def _combine(entries: Sequence[Any], coefficients: np.ndarray) -> Any | None:
    """sum_k entries[k] coefficients[k], skipping zero coefficients (None if all are)."""
    terms = [entry * float(c) for entry, c in zip(entries, coefficients, strict=True)
             if c != 0.0 and not (isinstance(entry, float) and entry == 0.0)]
    return sum(terms[1:], terms[0]) if terms else None


def _cross(a: Sequence[Any], b: Sequence[Any]) -> list[Any]:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _add(a: Sequence[Any], b: Sequence[Any]) -> list[Any]:
    return [a[i] + b[i] for i in range(3)]
