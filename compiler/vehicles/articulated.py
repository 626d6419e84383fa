"""Articulated multirotors (issue #18, part 3): a URDF whose root link carries the rotors
and a tree of revolute joints (an arm).

A vehicle file naming such a URDF without a ``[lock]`` table loads
(`files.load_vehicle_file`) as an `ArticulatedVehicle`, a mission vehicle that the planner
plans with its joint states. Its dynamics over the tree come from Pinocchio's own RNEA and
CRBA (`dynamics_generator/generate_tree_dynamics.cpp`: with the joints' accelerations given,
the root's acceleration and the joint torques), tested against ``pinocchio.aba``.

Unlike a rigid vehicle, whose body frame sits at the fixed CoM, an articulated vehicle's
CoM moves with the arm, so its state is about the ROOT LINK's origin (`state_layout`)::

    x = (p, eta, v, omega, q, q_dot, xi)
    p      root-link origin [m], world         eta    roll, pitch, yaw [rad] of the root link
    v      its velocity [m/s], WORLD frame     omega  angular velocity [rad/s], BODY frame
    q      joint angles [rad]                  q_dot  joint rates [rad/s]
    xi     rotor forces [N]
    u = (xi_dot [N/s], q_ddot: joint accelerations [rad/s^2])

The joints are commanded by acceleration, as a servo's inner loop would, not by torque: an
arm's links are light (the elbow's 3e-3 kg m^2 against its 2 N m), so a torque held over a
0.1 s sample moves a joint by radians and the step map is stiff; a held acceleration moves
it along a parabola. The torques that give the commanded accelerations, with the rotors'
wrench, are derived over the tree (`joint_torque_function`): the plan bounds them by the
URDF's efforts, counts their squares in its energy and reports them (``tau_<joint>``).
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import casadi
import numpy as np
import pinocchio

from stlmission.compiler import ir
from stlmission.compiler.vehicles.arm_frames import joint_axis, vehicle_frames
from stlmission.compiler.vehicles.codegen import cache_directory
from stlmission.compiler.vehicles.dynamics import (
    euler_rates_matrix,
    quaternion_from_euler,
    rotation_from_euler,
)
from stlmission.compiler.vehicles.frames import BodyFrames
from stlmission.compiler.vehicles.multirotor import (
    Rotor,
    Vehicle,
    VehicleError,
    allocation_matrix,
)
from stlmission.compiler.vehicles.state_layout import StateLayout

__all__ = [
    "ArmJoint",
    "ArticulatedVehicle",
    "articulated_dynamics",
    "articulated_from_table",
    "hover_torques",
    "joint_torque_function",
    "load_articulated_vehicle",
    "locked_vehicle",
    "tree_dynamics_function",
    "tree_model",
]

ARTIFACTS = Path(__file__).parent / "artifacts"
GENERATOR = Path(__file__).parent / "dynamics_generator"
GENERATOR_BUILD = GENERATOR / "build_tree.sh"
GENERATOR_SOURCE = GENERATOR / "generate_tree_dynamics.cpp"
# Pinocchio's one-angle revolute joints (about x, y, z or any axis); the continuous joint
# (nq = 2: cos, sin) and prismatic joints are not supported yet.
REVOLUTE_JOINTS = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")


@dataclass(frozen=True, slots=True)
class ArmJoint:
    """One revolute joint of the arm, in Pinocchio's joint order (parents first).

    Attributes:
        name: The URDF joint's name.
        parent: The parent joint's index: 1 is the root body, 2 the first arm joint, ...
        axis: Unit rotation axis in the joint frame.
        placement: The joint frame in the parent joint's frame: R (9, row-major), t [m] (3).
        inertia: The links the joint carries, in its frame: mass [kg], CoM [m] (3), inertia
            about the CoM [kg m^2] (6, Pinocchio's Symmetric3 order xx, xy, yy, xz, yz, zz).
        lower: Lowest angle [rad].
        upper: Highest angle [rad].
        velocity: Largest |rate| [rad/s].
        effort: Largest |torque| [N m].
    """

    name: str
    parent: int
    axis: tuple[float, float, float]
    placement: tuple[float, ...]
    inertia: tuple[float, ...]
    lower: float
    upper: float
    velocity: float
    effort: float


@dataclass(frozen=True, slots=True)
class ArticulatedVehicle:
    """A multirotor with an arm (see the module docstring for the state).

    Attributes:
        name, gravity, force_min, force_max, c_f, c_tau: As `multirotor.Vehicle`.
        rotors: The rotors, relative to the ROOT LINK's origin in its axes.
        root_inertia: The root body (every link fixed to it), in its frame, as
            `ArmJoint.inertia`.
        joints: The arm's joints.
        frames: The frames fixed to the root link, relative to its origin (root axes).
        arm_frames: The frames on the arm (they move with the joint angles).
        rest: The rigid vehicle of the arm locked at its rest angles (`rest_angles`): its
            total mass, inertia about the CoM and hover rotor forces.
        source: The vehicle file; urdf: the URDF (neither is part of equality).
    """

    name: str
    gravity: float
    force_min: float
    force_max: float
    c_f: float
    c_tau: float
    rotors: tuple[Rotor, ...]
    root_inertia: tuple[float, ...]
    joints: tuple[ArmJoint, ...]
    frames: BodyFrames = BodyFrames()
    arm_frames: tuple[ir.ArmPoint, ...] = ()
    rest: Vehicle | None = None
    source: str = field(default="", compare=False)
    urdf: str = field(default="", compare=False)

    @property
    def kind(self) -> str:
        return "multirotor"

    @property
    def n_rotors(self) -> int:
        return len(self.rotors)

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @property
    def layout(self) -> StateLayout:
        """Where each quantity sits in the state and input vectors."""
        return StateLayout(self.n_rotors, tuple(joint.name for joint in self.joints))

    @property
    def rest_angles(self) -> tuple[float, ...]:
        """The arm's start pose [rad]: 0 clipped into each joint's limits."""
        return tuple(min(max(0.0, joint.lower), joint.upper) for joint in self.joints)

    @property
    def mass(self) -> float:
        """The total mass [kg] (root body and every arm link)."""
        return self.root_inertia[0] + sum(joint.inertia[0] for joint in self.joints)

    @property
    def inertia_matrix(self) -> np.ndarray:
        """The inertia [kg m^2] about the CoM of the arm at rest, body axes (the energy
        term's rotational part)."""
        return self.rest_vehicle().inertia_matrix

    @property
    def gravity_vector(self) -> np.ndarray:
        return np.array([0.0, 0.0, -self.gravity])

    @property
    def drag_ratio(self) -> float:
        """c_tau / c_f [m]."""
        return self.c_tau / self.c_f

    @property
    def state_size(self) -> int:
        """12 + 2 n_joints + N_p."""
        return self.layout.state_size

    @property
    def input_size(self) -> int:
        """N_p + n_joints."""
        return self.layout.input_size

    def rest_vehicle(self) -> Vehicle:
        """The rigid vehicle of the arm locked at its rest angles (`rest`)."""
        if self.rest is None:
            raise VehicleError(f"{self.source or self.name}: the vehicle was built without its "
                               "rest pose (load it with load_articulated_vehicle)")
        return self.rest

    def description(self) -> str:
        """The input of `generate_tree_dynamics.cpp` (its header says the format)."""
        lines = [str(self.n_joints), _numbers(self.root_inertia)]
        lines += [f"{joint.parent} {_numbers(joint.axis)} {_numbers(joint.placement)} "
                  f"{_numbers(joint.inertia)}" for joint in self.joints]
        return "\n".join(lines) + "\n"


def _numbers(values: tuple[float, ...]) -> str:
    return " ".join(repr(float(value)) for value in values)  # repr: every digit, exactly


def load_articulated_vehicle(path: str | Path) -> ArticulatedVehicle:
    """An articulated vehicle file: the keys of a URDF vehicle file (docs/vehicles.md), its
    URDF with revolute joints. The rotors' frames must be fixed to the root link.

    Raises:
        VehicleError: As for a URDF vehicle, and for a joint that is not revolute, a rotor
            on an arm link, or a joint without limits.
    """
    from stlmission.compiler.toml_schema import read_toml

    return articulated_from_table(read_toml(path, VehicleError, "vehicle file"), str(path))


def articulated_from_table(table: Mapping[str, Any], source: str) -> ArticulatedVehicle:
    """`load_articulated_vehicle` of a vehicle file's table (``source`` names it)."""
    from stlmission.compiler.toml_schema import reject_unknown_keys
    from stlmission.compiler.vehicles.files import (  # files builds on multirotor, as this
        URDF_TOP_LEVEL_KEYS,
        read_urdf,
        reject_rotor_keys,
        reject_urdf_given_keys,
        rotor_constants,
        rotor_spin,
        rotor_table_list,
        unit_axis,
        vehicle_from_table,
    )
    from stlmission.compiler.vehicles.urdf import URDF_ROTOR_KEYS, load_model

    reject_urdf_given_keys(table, source)
    reject_unknown_keys(table, URDF_TOP_LEVEL_KEYS, f"{source}:", VehicleError, separator=" ")
    gravity, force_min, force_max, c_f, c_tau = rotor_constants(table, source)
    urdf, content = read_urdf(table, source)
    model = load_model(content, gravity, f"{source}: urdf: {urdf}", rigid=False)
    joints = tuple(_joint(model, index, source, urdf) for index in range(2, model.njoints))

    data = model.createData()
    pinocchio.framesForwardKinematics(model, data, pinocchio.neutral(model))
    rotors = []
    rotor_tables = rotor_table_list(table, source)
    for index, entry in enumerate(rotor_tables):
        key = f"rotor[{index}]"
        if not isinstance(entry, Mapping):
            raise VehicleError(f"{source}: {key}: expected a table")
        reject_rotor_keys(entry, URDF_ROTOR_KEYS, key, source)
        name = entry.get("frame")
        if not isinstance(name, str) or not model.existFrame(name):
            raise VehicleError(f"{source}: {key}.frame: the URDF {urdf} has no frame {name!r}")
        frame = model.frames[model.getFrameId(name)]
        if frame.parentJoint != 1:
            raise VehicleError(f"{source}: {key}.frame: {name!r} is on the arm (joint "
                               f"{model.names[frame.parentJoint]!r}); rotors must be fixed "
                               "to the root link")
        placement = data.oMf[model.getFrameId(name)]
        axis = placement.rotation @ (unit_axis(entry["axis"], f"{key}.axis", source)
                                     if "axis" in entry else np.array([0.0, 0.0, 1.0]))
        rotors.append(Rotor(tuple(float(c) for c in placement.translation),  # type: ignore[arg-type]
                            tuple(float(c) for c in axis / np.linalg.norm(axis)),  # type: ignore[arg-type]
                            rotor_spin(entry, key, source)))
    frames, arm_frames = vehicle_frames(model, {str(entry["frame"]) for entry in rotor_tables},
                                        f"{source}: urdf: {urdf}")
    # the hover checks of every multirotor, with the arm at rest at angle 0 (or its limit)
    rest_angles = {joint.name: min(max(0.0, joint.lower), joint.upper) for joint in joints}
    rest = vehicle_from_table({**table, "lock": rest_angles}, source)
    return ArticulatedVehicle(
        name=str(table.get("name", Path(source).stem)), gravity=gravity, force_min=force_min,
        force_max=force_max, c_f=c_f, c_tau=c_tau, rotors=tuple(rotors),
        root_inertia=_inertia(model.inertias[1]), joints=joints, frames=frames,
        arm_frames=arm_frames, rest=replace(rest, source="", urdf=""), source=source,
        urdf=str(urdf))


def locked_vehicle(path: str | Path, angles: Mapping[str, float]) -> Vehicle:
    """The rigid multirotor of an articulated vehicle file with every joint locked at its
    angle in ``angles`` [rad], as a vehicle file's ``[lock]`` table gives it (`urdf`): body
    frame at the CoM, every link a body frame, checked as any vehicle (rank, lift, hover).
    Today's planner and plant take it."""
    from stlmission.compiler.toml_schema import read_toml
    from stlmission.compiler.vehicles.files import vehicle_from_table

    table = read_toml(path, VehicleError, "vehicle file")
    return vehicle_from_table({**table, "lock": dict(angles)}, str(path))


def tree_model(vehicle: ArticulatedVehicle) -> pinocchio.Model:
    """The vehicle's URDF on a free flyer, gravity (0, 0, -g): q = (root origin, quaternion
    xyzw, joint angles), v = (the root's body twist, joint rates); what
    `articulated_dynamics` equals."""
    from stlmission.compiler.vehicles.files import read_vehicle_bytes
    from stlmission.compiler.vehicles.urdf import load_model

    content = read_vehicle_bytes(Path(vehicle.urdf), vehicle.urdf, "a URDF file")
    return load_model(content, vehicle.gravity, vehicle.urdf, rigid=False)


def hover_torques(vehicle: ArticulatedVehicle, angles: Sequence[float]) -> np.ndarray:
    """The joint torques [N m] (n_j,) that hold the arm at rest at ``angles`` [rad], the
    root level: Pinocchio's RNEA at zero velocity and acceleration."""
    model = tree_model(vehicle)
    q = pinocchio.neutral(model)
    q[7:] = angles
    tau = pinocchio.rnea(model, model.createData(), q, np.zeros(model.nv), np.zeros(model.nv))
    return np.array(tau[6:], dtype=float)


def _joint(model: pinocchio.Model, index: int, source: str, urdf: Path) -> ArmJoint:
    joint = model.joints[index]
    kind = joint.shortname()
    name = model.names[index]
    if kind not in REVOLUTE_JOINTS:
        raise VehicleError(f"{source}: urdf: {urdf}: joint {name!r} is {kind}: only revolute "
                           "joints with limits are supported")
    axis = joint_axis(joint)
    placement = model.jointPlacements[index]
    q, v = joint.idx_q, joint.idx_v
    lower, upper = float(model.lowerPositionLimit[q]), float(model.upperPositionLimit[q])
    if not (np.isfinite(lower) and np.isfinite(upper) and lower < upper):
        raise VehicleError(f"{source}: urdf: {urdf}: joint {name!r}: needs a <limit> with "
                           f"lower < upper, got [{lower}, {upper}] rad")
    velocity, effort = float(model.velocityLimit[v]), float(model.effortLimit[v])
    # a zero limit freezes the joint (it could not even hold the arm against gravity)
    for key, value, unit in (("velocity", velocity, "rad/s"), ("effort", effort, "N m")):
        if not (np.isfinite(value) and value > 0.0):
            raise VehicleError(f"{source}: urdf: {urdf}: joint {name!r}: its <limit> "
                               f"{key} must be a finite number > 0 {unit}, got {value:g}")
    return ArmJoint(
        name=name, parent=int(model.parents[index]), axis=axis,  # type: ignore[arg-type]
        placement=tuple(float(c) for c in (*placement.rotation.ravel(), *placement.translation)),
        inertia=_inertia(model.inertias[index]), lower=lower, upper=upper,
        velocity=velocity, effort=effort)


def _inertia(inertia: pinocchio.Inertia) -> tuple[float, ...]:
    J = np.array(inertia.inertia)
    return (float(inertia.mass), *(float(c) for c in inertia.lever),
            float(J[0, 0]), float(J[0, 1]), float(J[1, 1]), float(J[0, 2]), float(J[1, 2]),
            float(J[2, 2]))


def tree_dynamics_function(vehicle: ArticulatedVehicle) -> casadi.Function:
    """``tree_dynamics(q, v, wrench, qdd) -> (a_base, tau)`` for the vehicle
    (`generate_tree_dynamics.cpp`), zero gravity.

    Looked up by a hash of the generator's source and `ArticulatedVehicle.description` in
    ``artifacts/`` (committed for the shipped vehicles), then in the cache
    (`codegen.cache_directory` "tree_dynamics"); built there by
    ``dynamics_generator/build_tree.sh`` (a C++ compiler and some minutes) otherwise. An
    edited generator thus never reuses a function generated by its older source.

    Raises:
        VehicleError: No artifact and the generator cannot be built or run.
    """
    description = vehicle.description()
    name = f"tree_dynamics_{tree_dynamics_digest(description)}.casadi"
    for candidate in (ARTIFACTS / name, cache_directory("tree_dynamics") / name):
        if candidate.exists():
            return casadi.Function.load(str(candidate))
    target = cache_directory("tree_dynamics") / name
    target.parent.mkdir(parents=True, exist_ok=True)
    described = target.with_suffix(".txt")
    described.write_text(description)
    try:
        # this interpreter's casadi and pin headers, whichever python is first on PATH
        subprocess.run(["bash", str(GENERATOR_BUILD), str(described), str(target)],
                       check=True, capture_output=True,
                       env={**os.environ, "PYTHON": os.environ.get("PYTHON", sys.executable)})
    except (OSError, subprocess.CalledProcessError) as error:
        raise VehicleError(f"{vehicle.source}: the arm's dynamics could not be generated "
                           f"({error}); see compiler/vehicles/dynamics_generator/build_tree.sh"
                           ) from None
    return casadi.Function.load(str(target))


def tree_dynamics_digest(description: str) -> str:
    """The 16 hex digits naming a vehicle's generated tree dynamics: the SHA-256 of the
    generator's source and the vehicle's description."""
    digest = hashlib.sha256(GENERATOR_SOURCE.read_bytes())
    digest.update(description.encode())
    return digest.hexdigest()[:16]


def articulated_dynamics(vehicle: ArticulatedVehicle,
                         tree_dynamics: casadi.Function | None = None) -> casadi.Function:
    """x_dot = f(x, u) over the tree (state and input in the module docstring), the joints
    at their commanded accelerations (`tree_accelerations`).

    Pinocchio's free-flyer twist is the root link's body twist ``(R^T v, omega)``; its
    ``a[0:3]`` maps back as ``v_dot = R (a[0:3] + omega x R^T v) + g``. Gravity is added
    here: a uniform field accelerates every body of a free-floating tree alike, so it adds
    exactly ``g`` to ``v_dot`` and nothing to the angular or joint accelerations.

    Returns:
        ``casadi.Function("f", [x, u], [x_dot], ["x", "u"], ["x_dot"])`` (SX).
    """
    dynamics = tree_dynamics or tree_dynamics_function(vehicle)
    layout = vehicle.layout
    x = casadi.SX.sym("x", layout.state_size)
    u = casadi.SX.sym("u", layout.input_size)
    eta, v, omega = x[layout.euler], x[layout.velocity], x[layout.omega]
    R = rotation_from_euler(eta)
    v_body = R.T @ v
    a, _ = tree_accelerations(vehicle, dynamics, x, u)
    gravity = casadi.DM([0.0, 0.0, -vehicle.gravity])
    v_dot = R @ (a[0:3] + casadi.cross(omega, v_body)) + gravity
    x_dot = casadi.vertcat(v, euler_rates_matrix(eta) @ omega, v_dot, a[3:6],
                           x[layout.joint_rates], u[layout.joint_accelerations],
                           u[layout.rotor_force_rates])
    return casadi.Function("f", [x, u], [x_dot], ["x", "u"], ["x_dot"])


def joint_torque_function(vehicle: ArticulatedVehicle,
                          tree_dynamics: casadi.Function | None = None) -> casadi.Function:
    """``tau(x, u) -> tau`` [N m] (n_j,): the joint torques that give u's joint
    accelerations in state x (`tree_accelerations`), an SX function."""
    dynamics = tree_dynamics or tree_dynamics_function(vehicle)
    layout = vehicle.layout
    x = casadi.SX.sym("x", layout.state_size)
    u = casadi.SX.sym("u", layout.input_size)
    _, tau = tree_accelerations(vehicle, dynamics, x, u)
    return casadi.Function("joint_torques", [x, u], [tau], ["x", "u"], ["tau"])


def tree_accelerations(vehicle: ArticulatedVehicle, dynamics: casadi.Function,
                       x: casadi.SX, u: casadi.SX) -> tuple[casadi.SX, casadi.SX]:
    """(a, tau): the tree's accelerations a = (the root's body-frame a[0:6], the joints'
    a[6:] = u's q_ddot) and the joint torques tau [N m] that give them, zero gravity, from
    the generated ``tree_dynamics`` (RNEA and the CRBA's root block) under the rotors'
    wrench about the root origin."""
    layout = vehicle.layout
    p, eta, v, omega = x[layout.position], x[layout.euler], x[layout.velocity], x[layout.omega]
    q = casadi.vertcat(p, quaternion_from_euler(eta), x[layout.joint_angles])
    twist = casadi.vertcat(rotation_from_euler(eta).T @ v, omega, x[layout.joint_rates])
    # allocation_matrix reads only the rotors and c_tau / c_f: here about the root origin
    wrench = casadi.DM(allocation_matrix(vehicle)) @ x[layout.rotor_forces]  # type: ignore[arg-type]
    q_ddot = u[layout.joint_accelerations]
    a_base, tau = dynamics(q, twist, wrench, q_ddot)
    return casadi.vertcat(a_base, q_ddot), tau
