"""Forward kinematics of a body frame (`frames.BodyFrame`), numeric and CasADi.

State conventions as in `dynamics`: ``p`` is the CoM position [m] in the world, ``eta`` =
(roll, pitch, yaw) [rad] with ``R = Rz(yaw) Ry(pitch) Rx(roll)`` mapping body to world,
``v`` the CoM velocity [m/s] in the WORLD frame and ``omega`` the angular velocity [rad/s]
in the BODY frame. A frame at ``offset`` (body axes, from the CoM) then has::

    world position  p + R offset
    world velocity  v + R (omega x offset)
    world axes      R rotation

The NumPy functions take arrays whose last axis has size 3 (one sample or a batch of K
samples, shape (K, 3)); the CasADi functions take the state vector of `dynamics`.
"""

from __future__ import annotations

import casadi
import numpy as np

from stlmission.compiler.vehicles.dynamics import (
    ANGULAR_VELOCITY,
    ATTITUDE,
    POSITION,
    VELOCITY,
    rotation_from_euler,
)
from stlmission.compiler.vehicles.frames import BodyFrame

__all__ = [
    "frame_position",
    "frame_position_expression",
    "frame_rotation",
    "frame_velocity",
    "frame_velocity_expression",
    "rotation_matrices",
]

Expression = casadi.SX | casadi.MX


def rotation_matrices(euler: np.ndarray) -> np.ndarray:
    """R(eta) = Rz(yaw) Ry(pitch) Rx(roll) for eta [rad] of shape (..., 3); shape (..., 3, 3)."""
    eta = np.asarray(euler, dtype=float)
    cr, sr = np.cos(eta[..., 0]), np.sin(eta[..., 0])
    cp, sp = np.cos(eta[..., 1]), np.sin(eta[..., 1])
    cy, sy = np.cos(eta[..., 2]), np.sin(eta[..., 2])
    rows = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


def frame_position(position: np.ndarray, euler: np.ndarray, frame: BodyFrame) -> np.ndarray:
    """World position [m] of ``frame``: ``p + R(eta) offset``.

    Args:
        position: CoM position p [m], shape (..., 3).
        euler: (roll, pitch, yaw) [rad], shape (..., 3).
        frame: The body frame.

    Returns:
        Shape (..., 3).
    """
    R = rotation_matrices(euler)
    return np.asarray(position, dtype=float) + R @ frame.offset_vector


def frame_velocity(velocity: np.ndarray, euler: np.ndarray, angular_velocity: np.ndarray,
                   frame: BodyFrame) -> np.ndarray:
    """World velocity [m/s] of ``frame``'s origin: ``v + R(eta) (omega x offset)``.

    Args:
        velocity: CoM velocity v [m/s] in the world frame, shape (..., 3).
        euler: (roll, pitch, yaw) [rad], shape (..., 3).
        angular_velocity: omega [rad/s] in the body frame, shape (..., 3).
        frame: The body frame.

    Returns:
        Shape (..., 3).
    """
    R = rotation_matrices(euler)
    relative = np.cross(np.asarray(angular_velocity, dtype=float), frame.offset_vector)
    return np.asarray(velocity, dtype=float) + (R @ relative[..., None])[..., 0]


def frame_rotation(euler: np.ndarray, frame: BodyFrame) -> np.ndarray:
    """The frame's axes in the world, ``R(eta) rotation``, shape (..., 3, 3)."""
    return rotation_matrices(euler) @ frame.rotation_matrix


def frame_position_expression(x: Expression, frame: BodyFrame) -> Expression:
    """World position [m] of ``frame`` from the state ``x`` of `dynamics` (SX or MX), 3x1."""
    R = rotation_from_euler(x[ATTITUDE])
    return x[POSITION] + R @ casadi.DM(frame.offset_vector)


def frame_velocity_expression(x: Expression, frame: BodyFrame) -> Expression:
    """World velocity [m/s] of ``frame``'s origin from the state ``x`` of `dynamics`, 3x1."""
    R = rotation_from_euler(x[ATTITUDE])
    relative = casadi.cross(x[ANGULAR_VELOCITY], casadi.DM(frame.offset_vector))
    return x[VELOCITY] + R @ relative
