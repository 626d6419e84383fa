"""The named frames of an articulated vehicle's URDF: those fixed to the root link (a
`BodyFrame` each, relative to the root link's origin) and those on the arm (an
`ir.ArmPoint` each: the chain of joints from the root link and the frame's offset in its
link), which the language names as ``tool.position`` alike."""

from __future__ import annotations

import numpy as np
import pinocchio

from stlmission.compiler import ir
from stlmission.compiler.vehicles.frames import BodyFrame, BodyFrames

__all__ = ["joint_axis", "vehicle_frames"]

# Pinocchio's frames that are not parts of the vehicle: the world and the root joint.
NOT_BODY_FRAMES = ("universe", "root_joint")
AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0),
        "JointModelRZ": (0.0, 0.0, 1.0)}


def joint_axis(joint: pinocchio.JointModel) -> tuple[float, float, float]:
    """The rotation axis of a one-angle revolute joint, in its own frame."""
    axis = AXES.get(joint.shortname())
    if axis is None:
        axis = tuple(float(c) for c in joint.extract().axis)  # type: ignore[assignment]
    return axis  # type: ignore[return-value]


def vehicle_frames(model: pinocchio.Model, rotor_frames: set[str], where: str
                   ) -> tuple[BodyFrames, tuple[ir.ArmPoint, ...]]:
    """Every link of ``model`` (on a free flyer, at the neutral configuration) but the root
    link and the rotors' frames: the root's frames and the arm's (module docstring).
    ``where`` starts a `VehicleError` for a frame name the language cannot take."""
    from stlmission.compiler.vehicles.files import check_frame_name

    data = model.createData()
    pinocchio.framesForwardKinematics(model, data, pinocchio.neutral(model))
    root_joint = model.getFrameId("root_joint")
    root_link = next(frame.name for frame in model.frames
                     if frame.type == pinocchio.FrameType.BODY and frame.parentFrame == root_joint)
    body: list[BodyFrame] = []
    arm: list[ir.ArmPoint] = []
    for index, frame in enumerate(model.frames):
        if (frame.type != pinocchio.FrameType.BODY or frame.name in NOT_BODY_FRAMES
                or frame.name == root_link or frame.name in rotor_frames):
            continue
        check_frame_name(frame.name, where, [each.name for each in (*body, *arm)])
        if frame.parentJoint == 1:
            placement = data.oMf[index]
            rotation = None if np.array_equal(placement.rotation, np.eye(3)) else tuple(
                _triple(row) for row in placement.rotation)
            body.append(BodyFrame(frame.name, _triple(placement.translation),
                                  rotation))  # type: ignore[arg-type]
        else:
            arm.append(ir.ArmPoint(frame.name, _chain(model, frame.parentJoint),
                                   _triple(frame.placement.translation)))
    return BodyFrames(body), tuple(arm)


def _chain(model: pinocchio.Model, joint: int) -> tuple[ir.ArmLink, ...]:
    """The joints from the root link to ``joint`` (root side first)."""
    links = []
    while joint > 1:
        placement = model.jointPlacements[joint]
        links.append(ir.ArmLink(model.names[joint],
                                tuple(float(c) for c in placement.rotation.ravel()),
                                _triple(placement.translation), joint_axis(model.joints[joint])))
        joint = model.parents[joint]
    return tuple(reversed(links))


def _triple(vector: np.ndarray) -> tuple[float, float, float]:
    return (float(vector[0]), float(vector[1]), float(vector[2]))
