"""Pinocchio rigid-body model of a multirotor: one free-flying body, rotors as frames."""

from __future__ import annotations

import numpy as np
import pinocchio

from stlmission.compiler.vehicles.multirotor import Vehicle

__all__ = ["BASE_JOINT_NAME", "BODY_FRAME_NAME", "build_model", "rotor_frame_name"]

BASE_JOINT_NAME = "base"
BODY_FRAME_NAME = "body"


def rotor_frame_name(index: int) -> str:
    """Name of rotor ``index``'s frame in the model (``rotor_0``, ``rotor_1``, ...)."""
    return f"rotor_{index}"


def build_model(vehicle: Vehicle) -> pinocchio.Model:
    """Builds the Pinocchio model of ``vehicle``.

    The model has one free-flyer joint (``nq = 7``: position [m] + quaternion xyzw;
    ``nv = 6``: body-frame linear [m/s] and angular [rad/s] velocity) carrying one body
    with the vehicle's mass, its CoM at the joint origin and the vehicle's inertia. Each
    rotor is an ``OP_FRAME`` named ``rotor_<i>`` at the rotor position whose z-axis is the
    rotor axis (its x-axis follows from the smallest rotation taking body z to the axis).
    Each body frame (`Vehicle.frames`) is an ``OP_FRAME`` of its own name at its offset,
    with its axes (the body's when it gives none).
    ``model.gravity`` is (0, 0, -g) with g from the vehicle file.

    Args:
        vehicle: The vehicle.

    Returns:
        The model; ``pinocchio.aba(model, model.createData(), q, v, G @ xi)`` is the
        plant's forward dynamics.
    """
    model = pinocchio.Model()
    model.name = vehicle.name
    base = model.addJoint(
        0, pinocchio.JointModelFreeFlyer(), pinocchio.SE3.Identity(), BASE_JOINT_NAME
    )
    inertia = pinocchio.Inertia(vehicle.mass, np.zeros(3), vehicle.inertia_matrix)
    model.appendBodyToJoint(base, inertia, pinocchio.SE3.Identity())
    # Python's addJoint adds no frame; the joint frame parents the body frame, which parents
    # the rotor frames, so frame lookups by name work as with a URDF-built model.
    joint_frame = model.addJointFrame(base)
    body_frame = model.addBodyFrame(BODY_FRAME_NAME, base, pinocchio.SE3.Identity(), joint_frame)

    for index, rotor in enumerate(vehicle.rotors):
        placement = pinocchio.SE3(_rotation_to_axis(np.array(rotor.axis)), np.array(rotor.position))
        model.addFrame(
            pinocchio.Frame(
                rotor_frame_name(index), base, body_frame, placement, pinocchio.FrameType.OP_FRAME
            )
        )

    for frame in vehicle.frames.values():
        placement = pinocchio.SE3(frame.rotation_matrix, frame.offset_vector)
        model.addFrame(
            pinocchio.Frame(frame.name, base, body_frame, placement, pinocchio.FrameType.OP_FRAME)
        )

    model.gravity = pinocchio.Motion(vehicle.gravity_vector, np.zeros(3))
    return model


def _rotation_to_axis(axis: np.ndarray) -> np.ndarray:
    """Smallest rotation R with R e_z = axis (Rodrigues); axis is a unit vector."""
    e_z = np.array([0.0, 0.0, 1.0])
    cosine = float(axis @ e_z)
    if cosine < -1.0 + 1e-12:
        # Opposite to e_z: any half-turn about a horizontal axis; take body x.
        return np.diag([1.0, -1.0, -1.0])
    v = np.cross(e_z, axis)
    v_hat = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + v_hat + v_hat @ v_hat / (1.0 + cosine)
