"""Multirotors whose rigid body comes from a URDF.

A vehicle file may name a URDF (``urdf = "x.urdf"``, relative to the vehicle file) for the
rigid body and give in the TOML what a URDF does not say: gravity, c_f, c_tau, the force
limits, and per rotor the URDF frame (link or joint) it sits at, its spin and optionally its
axis. The URDF is loaded by Pinocchio on a free-flyer root joint; a rigid vehicle has only
fixed joints, which Pinocchio's parser merges into the one body of that joint.

The choice that keeps everything downstream unchanged: the vehicle's body frame has the
axes of the URDF's root link and its origin at the total centre of mass (CoM) ``c`` (in
root-link coordinates). So the `Vehicle` built here has the total mass, the inertia about
the CoM in root-link axes, and rotor positions and body frames relative to the CoM::

    rotor position  = origin of the rotor's URDF frame - c
    rotor axis      = the frame's rotation @ axis   (axis in the rotor frame's own axes,
                                                    default its z axis (0, 0, 1))
    body frame      = origin of the link - c, with the link's axes

`rigid_body.build_model` and the planner's ABA then see a body exactly like a TOML
vehicle's. `urdf_model` returns the URDF's own Pinocchio model (origin at the root link),
with which tests check that both describe the same dynamics and kinematics.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import xml.etree.ElementTree as ElementTree
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio

from stlmission.compiler.vehicles.frames import BodyFrame, BodyFrames
from stlmission.compiler.vehicles.multirotor import Rotor, VehicleError

__all__ = ["URDF_ROTOR_KEYS", "RigidBody", "load_model", "lock_joints", "read_rigid_body",
           "rigid_body_of", "urdf_model"]

URDF_ROTOR_KEYS = ("frame", "axis", "spin")

# Pinocchio's frames that are not parts of the vehicle: the world and the root joint.
NOT_BODY_FRAMES = ("universe", "root_joint")


@dataclass(frozen=True, slots=True)
class RigidBody:
    """What a URDF says about a rigid multirotor, in the vehicle's body frame (origin at
    the CoM, axes of the root link).

    Attributes:
        mass: Total mass [kg].
        inertia: Inertia about the CoM [kg m^2] in body axes, 3x3.
        center_of_mass: The CoM ``c`` [m] in root-link coordinates (the shift applied).
        rotors: The rotors, in the vehicle file's order.
        frames: Every link of the model that is neither the root link nor a rotor's frame.
    """

    mass: float
    inertia: np.ndarray
    center_of_mass: np.ndarray
    rotors: tuple[Rotor, ...]
    frames: BodyFrames


def urdf_model(path: str | Path, gravity: float) -> pinocchio.Model:
    """The URDF's Pinocchio model on a free-flyer root joint, gravity (0, 0, -g) [m/s^2].

    Its configuration is the ROOT LINK's pose (not the CoM's) and its velocity the root
    link's body twist. Raises `VehicleError` (naming the URDF and the parser's reason)
    when the file does not load, and for joints other than fixed ones.
    """
    from stlmission.compiler.vehicles.files import read_vehicle_bytes  # (imports this)

    return load_model(read_vehicle_bytes(Path(path), str(path), "a URDF file"), gravity,
                      str(path))


def read_rigid_body(table: Mapping[str, Any], rotor_tables: list[Any], source: str,
                    urdf_path: Path, content: bytes) -> RigidBody:
    """The rigid body of a URDF vehicle (see the module docstring).

    Args:
        table: The vehicle file's table (for ``gravity``).
        rotor_tables: Its ``[[rotor]]`` tables (``frame``, ``spin``, optional ``axis``).
        source: The vehicle file, for errors.
        urdf_path: The URDF file (resolved).
        content: The URDF's bytes.

    Raises:
        VehicleError: The URDF does not load, has a moving joint, lacks a rotor's frame, or
            a rotor table is malformed; each names the file and the key or frame.
    """
    gravity = float(table["gravity"])
    where = f"{source}: urdf: {urdf_path}"
    lock = table.get("lock")
    if lock is None:
        return rigid_body_of(load_model(content, gravity, where), rotor_tables, source,
                             urdf_path)
    if not isinstance(lock, Mapping):
        raise VehicleError(f"{source}: lock: expected a table of joint angles [rad]")
    model = lock_joints(load_model(content, gravity, where, rigid=False), lock, source)
    return rigid_body_of(model, rotor_tables, source, urdf_path)


def lock_joints(model: pinocchio.Model, angles: Mapping[str, Any], source: str
                ) -> pinocchio.Model:
    """``model`` with every moving joint locked at its angle in ``angles`` [rad] (Pinocchio's
    ``buildReducedModel``: the links merge into the root body). Each moving joint must be
    named, with a number within its limits; a `VehicleError` (key ``lock.NAME``) if not."""
    q = pinocchio.neutral(model)
    moving = list(model.names)[2:]
    for name in angles:
        if name not in moving:
            raise VehicleError(f"{source}: lock.{name}: the URDF has no moving joint {name!r} "
                               f"(its moving joints: {', '.join(moving) or 'none'})")
    for name in moving:
        joint = model.joints[model.getJointId(name)]
        if joint.nq != 1:
            raise VehicleError(f"{source}: lock.{name}: joint {name!r} is "
                               f"{joint.shortname()}; only one-angle joints can be locked")
        angle = angles.get(name)
        if angle is None:
            raise VehicleError(f"{source}: lock.{name}: joint {name!r} moves; give its angle "
                               "[rad] (a rigid vehicle has every joint locked)")
        if isinstance(angle, bool) or not isinstance(angle, int | float):
            raise VehicleError(f"{source}: lock.{name}: expected an angle [rad], got {angle!r}")
        lower = float(model.lowerPositionLimit[joint.idx_q])
        upper = float(model.upperPositionLimit[joint.idx_q])
        if not lower <= angle <= upper:
            raise VehicleError(f"{source}: lock.{name}: {angle} rad is outside the joint's "
                               f"limits [{lower}, {upper}] rad")
        q[joint.idx_q] = float(angle)
    locked = pinocchio.buildReducedModel(model, list(range(2, model.njoints)), q)
    locked.gravity = model.gravity
    return locked


def rigid_body_of(model: pinocchio.Model, rotor_tables: list[Any], source: str,
                  urdf_path: Path) -> RigidBody:
    """`read_rigid_body` of a loaded model with fixed joints only (e.g. an arm's model
    with its joints locked by ``pinocchio.buildReducedModel``)."""
    data = model.createData()
    q0 = pinocchio.neutral(model)
    pinocchio.framesForwardKinematics(model, data, q0)

    body = model.inertias[1]  # the fixed links merged into the free-flyer's body
    mass = float(body.mass)
    if not mass > 0.0:
        raise VehicleError(f"{source}: urdf: {urdf_path}: the links have no mass "
                           f"(total {mass} kg)")
    com = np.array(body.lever, dtype=float)
    rotors = tuple(_rotor(entry, index, model, data, com, source, urdf_path)
                   for index, entry in enumerate(rotor_tables))
    rotor_frames = {entry["frame"] for entry in rotor_tables}
    return RigidBody(mass=mass, inertia=np.array(body.inertia, dtype=float),
                     center_of_mass=com, rotors=rotors,
                     frames=_body_frames(model, data, com, rotor_frames, source, urdf_path))


def load_model(content: bytes, gravity: float, where: str, *, rigid: bool = True
               ) -> pinocchio.Model:
    """The Pinocchio model of URDF text ``content`` on a free flyer, gravity (0, 0, -g);
    ``where`` starts every `VehicleError`. ``rigid``: refuse moving joints."""
    try:
        ElementTree.fromstring(content)
    except ElementTree.ParseError as error:
        raise VehicleError(f"{where}: not well-formed XML ({error})") from None
    try:
        with _parser_messages() as reasons:
            model = pinocchio.buildModelFromXML(content.decode(), pinocchio.JointModelFreeFlyer())
    except (ValueError, RuntimeError) as error:
        reason = "; ".join(reasons) or str(error)
        raise VehicleError(f"{where}: does not load as a URDF ({reason})") from None
    if rigid and model.njoints > 2:  # the universe, the free flyer, then the URDF's moving joints
        name = model.names[2]
        raise VehicleError(f"{where}: joint {name!r} is {model.joints[2].shortname()}: only "
                           "fixed joints are supported (a rigid vehicle; lock moving joints "
                           "with a [lock] table of angles)")
    model.gravity = pinocchio.Motion(np.array([0.0, 0.0, -gravity]), np.zeros(3))
    return model


@contextlib.contextmanager
def _parser_messages() -> Iterator[list[str]]:
    """Collects what the C++ URDF parser prints to file descriptor 2 (its only account of
    why a file does not load) as a list of its ``Error:`` lines, and keeps it off the
    user's terminal."""
    lines: list[str] = []
    saved = os.dup(2)
    with tempfile.TemporaryFile() as scratch:
        os.dup2(scratch.fileno(), 2)
        try:
            yield lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            scratch.seek(0)
            text = scratch.read().decode(errors="replace")
            lines.extend(line.split("Error:", 1)[1].strip() for line in text.splitlines()
                         if "Error:" in line)


def _rotor(entry: Any, index: int, model: pinocchio.Model, data: pinocchio.Data,
           com: np.ndarray, source: str, urdf_path: Path) -> Rotor:
    from stlmission.compiler.vehicles.files import reject_rotor_keys, rotor_spin, unit_axis

    key = f"rotor[{index}]"
    if not isinstance(entry, Mapping):
        raise VehicleError(f"{source}: {key}: expected a table")
    reject_rotor_keys(entry, URDF_ROTOR_KEYS, key, source)
    if "frame" not in entry:
        raise VehicleError(f"{source}: {key}.frame: missing key (the URDF link or joint "
                           "the rotor sits at)")
    name = entry["frame"]
    if not isinstance(name, str) or not model.existFrame(name):
        raise VehicleError(f"{source}: {key}.frame: the URDF {urdf_path} has no frame "
                           f"{name!r}")
    placement = data.oMf[model.getFrameId(name)]
    local_axis = unit_axis(entry["axis"], f"{key}.axis", source) if "axis" in entry \
        else np.array([0.0, 0.0, 1.0])
    axis = placement.rotation @ local_axis
    axis = axis / np.linalg.norm(axis)
    position = placement.translation - com
    return Rotor(position=_triple(position), axis=_triple(axis),
                 spin=rotor_spin(entry, key, source))


def _body_frames(model: pinocchio.Model, data: pinocchio.Data, com: np.ndarray,
                 rotor_frames: set[str], source: str, urdf_path: Path) -> BodyFrames:
    from stlmission.compiler.vehicles.files import check_frame_name

    root_joint = model.getFrameId("root_joint")
    root_link = next(frame.name for frame in model.frames
                     if frame.type == pinocchio.FrameType.BODY and frame.parentFrame == root_joint)
    frames: list[BodyFrame] = []
    for index, frame in enumerate(model.frames):
        if (frame.type != pinocchio.FrameType.BODY or frame.name in NOT_BODY_FRAMES
                or frame.name == root_link or frame.name in rotor_frames):
            continue
        check_frame_name(frame.name, f"{source}: urdf: {urdf_path}",
                         [each.name for each in frames])
        placement = data.oMf[index]
        # None, as a TOML frame has, when the link has the body's axes
        rotation = None if np.array_equal(placement.rotation, np.eye(3)) else tuple(
            _triple(row) for row in placement.rotation)
        frames.append(BodyFrame(frame.name, _triple(placement.translation - com),
                                rotation))  # type: ignore[arg-type]
    return BodyFrames(frames)


def _triple(vector: np.ndarray) -> tuple[float, float, float]:
    return (float(vector[0]), float(vector[1]), float(vector[2]))
