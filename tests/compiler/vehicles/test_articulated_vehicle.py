"""Articulated vehicles (vehicle side): the shipped arm hexarotor loads with its joints and
limits, its dynamics over the tree (the joints at commanded accelerations, the torques
derived) equal Pinocchio's ABA on the URDF model, and the description's errors."""

from __future__ import annotations

from pathlib import Path

import casadi
import numpy as np
import pinocchio
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlmission.compiler.vehicles.articulated import (
    ArticulatedVehicle,
    articulated_dynamics,
    joint_torque_function,
    load_articulated_vehicle,
    locked_vehicle,
)
from stlmission.compiler.vehicles.dynamics import quaternion_from_euler
from stlmission.compiler.vehicles.kinematics import rotation_matrices
from stlmission.compiler.vehicles.multirotor import VehicleError, allocation_matrix, load_vehicle
from stlmission.compiler.vehicles.urdf import urdf_model
from tests.support.paths import VEHICLES

ARM_TOML = VEHICLES / "tilted_hexarotor_arm.toml"
ARM_URDF = VEHICLES / "tilted_hexarotor_arm.urdf"


@pytest.fixture(scope="module")
def arm() -> ArticulatedVehicle:
    return load_articulated_vehicle(ARM_TOML)


def _copy(tmp_path: Path, urdf: str) -> Path:
    (tmp_path / ARM_URDF.name).write_text(urdf)
    path = tmp_path / ARM_TOML.name
    path.write_text(ARM_TOML.read_text())
    return path


def test_the_arm_vehicle_has_its_joints_limits_and_rotors(arm: ArticulatedVehicle) -> None:
    assert [joint.name for joint in arm.joints] == ["shoulder", "elbow"]
    assert [joint.parent for joint in arm.joints] == [1, 2]
    shoulder, elbow = arm.joints
    assert (shoulder.lower, shoulder.upper, shoulder.velocity, shoulder.effort) == (
        -0.2, 1.4, 3.0, 4.0)
    assert (elbow.lower, elbow.upper, elbow.velocity, elbow.effort) == (-1.5, 1.5, 4.0, 2.0)
    assert shoulder.axis == (0.0, 1.0, 0.0)
    assert shoulder.placement[9:] == (0.15, 0.0, -0.12)
    assert shoulder.inertia[:2] == (0.15, 0.175)
    assert arm.root_inertia[0] == 2.25  # the tool on the forearm is massless
    assert (arm.state_size, arm.input_size) == (12 + 4 + 6, 6 + 2)
    # rotors about the root link's origin: the TOML hexarotor's
    np.testing.assert_allclose(allocation_matrix(arm),  # type: ignore[arg-type]
                               allocation_matrix(load_vehicle(VEHICLES / "tilted_hexarotor.toml")),
                               rtol=0, atol=1e-9)


def test_the_rigid_loader_refuses_the_arm_with_the_joint_named() -> None:
    with pytest.raises(VehicleError, match=r"joint 'shoulder' is JointModelRY: only fixed "
                                           r"joints are supported \(a rigid vehicle; lock "
                                           r"moving joints with a \[lock\] table of angles\)$"):
        load_vehicle(ARM_TOML)


def test_the_shipped_arm_has_its_committed_dynamics(arm: ArticulatedVehicle) -> None:
    from stlmission.compiler.vehicles.articulated import ARTIFACTS, tree_dynamics_digest

    # else the dynamics test below would build the generator (minutes): after editing the
    # arm or the generator, run dynamics_generator/build_tree.sh on arm.description() into
    # artifacts/tree_dynamics_<digest>.casadi
    digest = tree_dynamics_digest(arm.description())
    assert (ARTIFACTS / f"tree_dynamics_{digest}.casadi").exists()


small = st.floats(-1.0, 1.0, allow_nan=False)
triples = st.tuples(small, small, small)
attitudes = st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-3.1, 3.1))


@settings(max_examples=25, deadline=None)
@given(p=triples, eta=attitudes, v=triples, omega=triples,
       angles=st.tuples(st.floats(-0.2, 1.4), st.floats(-1.5, 1.5)),
       rates=st.tuples(small, small),
       accelerations=st.tuples(st.floats(-50, 50), st.floats(-50, 50)),
       xi=st.lists(st.floats(0.3, 11.5), min_size=6, max_size=6))
def test_the_tree_dynamics_at_the_derived_torques_equal_pinocchios_aba_with_gravity(
        arm: ArticulatedVehicle, p, eta, v, omega, angles, rates, accelerations, xi) -> None:
    x = np.concatenate([p, eta, v, omega, angles, rates, xi])
    u = np.concatenate([np.zeros(6), accelerations])
    torques = np.array(joint_torque_function(arm)(x, u)).ravel()

    # Pinocchio's forward dynamics of the URDF under the rotors' wrench and those torques
    model = urdf_model_with_joints(arm)
    R = rotation_matrices(np.array(eta))
    v_body = R.T @ np.array(v)
    q = np.concatenate([p, np.array(quaternion_from_euler(casadi.DM(eta))).ravel(), angles])
    nu = np.concatenate([v_body, omega, rates])
    tau = np.concatenate([allocation_matrix(arm) @ np.array(xi), torques])  # type: ignore[arg-type]
    a = pinocchio.aba(model, model.createData(), q, nu, tau)

    np.testing.assert_allclose(a[6:8], accelerations, rtol=0, atol=1e-9)  # as commanded
    x_dot = np.array(articulated_dynamics(arm)(x, u)).ravel()
    np.testing.assert_allclose(x_dot[6:9], R @ (a[:3] + np.cross(omega, v_body)),
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(x_dot[9:12], a[3:6], rtol=0, atol=1e-9)
    np.testing.assert_allclose(x_dot[12:14], rates, rtol=0, atol=0)
    np.testing.assert_allclose(x_dot[14:16], accelerations, rtol=0, atol=0)


def urdf_model_with_joints(arm: ArticulatedVehicle) -> pinocchio.Model:
    model = pinocchio.buildModelFromUrdf(str(ARM_URDF), pinocchio.JointModelFreeFlyer())
    model.gravity = pinocchio.Motion(np.array([0.0, 0.0, -arm.gravity]), np.zeros(3))
    return model


def test_an_unaligned_axis_is_read_from_the_joint(tmp_path: Path) -> None:
    urdf = ARM_URDF.read_text().replace('<axis xyz="0 1 0"/>\n    <limit lower="-1.5"',
                                        '<axis xyz="0 0.6 0.8"/>\n    <limit lower="-1.5"')
    arm = load_articulated_vehicle(_copy(tmp_path, urdf))
    np.testing.assert_allclose(arm.joints[1].axis, (0.0, 0.6, 0.8), atol=1e-15)


@pytest.mark.slow  # a new arm's dynamics are generated (the generator's build: 85 s once)
def test_a_new_arms_dynamics_are_generated_and_equal_pinocchios_aba(tmp_path: Path) -> None:
    from stlmission.compiler.vehicles.articulated import tree_model

    urdf = ARM_URDF.read_text().replace('<axis xyz="0 1 0"/>\n    <limit lower="-1.5"',
                                        '<axis xyz="0 0.6 0.8"/>\n    <limit lower="-1.5"')
    arm = load_articulated_vehicle(_copy(tmp_path, urdf))
    model = tree_model(arm)
    rng = np.random.default_rng(5)
    for _ in range(5):
        eta, v, omega = rng.uniform(-0.5, 0.5, 3), rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
        angles, rates = rng.uniform(0.0, 1.0, 2), rng.uniform(-1, 1, 2)
        xi, accelerations = rng.uniform(1.0, 8.0, 6), rng.uniform(-20, 20, 2)
        x = np.concatenate([rng.uniform(-1, 1, 3), eta, v, omega, angles, rates, xi])
        u = np.concatenate([np.zeros(6), accelerations])
        torques = np.array(joint_torque_function(arm)(x, u)).ravel()
        R = rotation_matrices(eta)
        q = np.concatenate([x[:3], np.array(quaternion_from_euler(casadi.DM(eta))).ravel(),
                            angles])
        nu = np.concatenate([R.T @ v, omega, rates])
        tau = np.concatenate([allocation_matrix(arm) @ xi, torques])  # type: ignore[arg-type]
        a = pinocchio.aba(model, model.createData(), q, nu, tau)
        np.testing.assert_allclose(a[6:8], accelerations, rtol=0, atol=1e-9)
        x_dot = np.array(articulated_dynamics(arm)(x, u)).ravel()
        np.testing.assert_allclose(x_dot[9:12], a[3:6], rtol=0, atol=1e-9)


@pytest.mark.parametrize(("old", "new", "message"), [
    ('name="elbow" type="revolute"', 'name="elbow" type="prismatic"',
     "joint 'elbow' is JointModelPY: only revolute joints with limits are supported"),
    ('name="elbow" type="revolute"', 'name="elbow" type="continuous"',
     "joint 'elbow' is JointModelRUBY: only revolute joints with limits are supported"),
])
def test_joints_other_than_revolute_are_refused(tmp_path: Path, old: str, new: str,
                                                message: str) -> None:
    path = _copy(tmp_path, ARM_URDF.read_text().replace(old, new))
    with pytest.raises(VehicleError) as caught:
        load_articulated_vehicle(path)
    assert str(caught.value) == f"{path}: urdf: {(tmp_path / ARM_URDF.name).resolve()}: {message}"


@pytest.mark.parametrize(("limit", "message"), [
    ('effort="0" velocity="4"', "its <limit> effort must be a finite number > 0 N m, got 0"),
    ('effort="2" velocity="0"', "its <limit> velocity must be a finite number > 0 rad/s, got 0"),
])
def test_a_zero_rate_or_torque_limit_is_refused(tmp_path: Path, limit: str,
                                                message: str) -> None:
    """A zero limit freezes the joint (the elbow needs 0.15 N m to hold the arm at rest);
    Pinocchio reads it as given, and the planner then failed, blaming rounding noise."""
    path = _copy(tmp_path, ARM_URDF.read_text().replace('effort="2" velocity="4"', limit))
    with pytest.raises(VehicleError) as caught:
        load_articulated_vehicle(path)
    assert str(caught.value) == (f"{path}: urdf: {(tmp_path / ARM_URDF.name).resolve()}: "
                                 f"joint 'elbow': {message}")


def test_a_key_the_urdf_gives_is_named_as_for_a_rigid_urdf_vehicle(tmp_path: Path) -> None:
    path = _copy(tmp_path, ARM_URDF.read_text())
    path.write_text("mass = 2.0\n" + path.read_text())
    with pytest.raises(VehicleError) as caught:
        load_articulated_vehicle(path)
    assert str(caught.value) == (f"{path}: mass: the URDF gives the mass, inertia and frames; "
                                 "remove mass from the vehicle file")


@pytest.mark.parametrize(("link", "what"), [
    ("base", "a reserved word of the mission language (body, base, joint and rotor name the "
             "vehicle's own parts)"),
    ("speed", "a vehicle signal's"),
])
def test_a_link_with_a_reserved_name_says_why(tmp_path: Path, link: str, what: str) -> None:
    path = _copy(tmp_path, ARM_URDF.read_text().replace('"tool"', f'"{link}"'))
    with pytest.raises(VehicleError) as caught:
        load_articulated_vehicle(path)
    assert str(caught.value).endswith(f"frame '{link}': the name is {what}; rename the frame")


def test_a_rotor_on_the_arm_is_refused(tmp_path: Path) -> None:
    path = _copy(tmp_path, ARM_URDF.read_text())
    path.write_text(path.read_text().replace('frame = "rotor_5"', 'frame = "forearm"'))
    with pytest.raises(VehicleError) as caught:
        load_articulated_vehicle(path)
    assert str(caught.value) == (f"{path}: rotor[5].frame: 'forearm' is on the arm (joint "
                                 "'elbow'); rotors must be fixed to the root link")


def test_the_rigid_urdf_model_loader_refuses_moving_joints_too() -> None:
    with pytest.raises(VehicleError, match="joint 'shoulder'"):
        urdf_model(ARM_URDF, 9.81)


def _tip(shoulder: float, elbow: float) -> np.ndarray:
    """The tool's position in the root link's frame, by hand: pitch about y (angles add)."""
    def along(angle: float) -> np.ndarray:
        return np.array([np.cos(angle), 0.0, -np.sin(angle)])
    return np.array([0.15, 0.0, -0.12]) + 0.35 * along(shoulder) + 0.3 * along(shoulder + elbow)


def _com(shoulder: float, elbow: float) -> np.ndarray:
    elbow_at = np.array([0.15, 0.0, -0.12]) + 0.35 * np.array(
        [np.cos(shoulder), 0.0, -np.sin(shoulder)])
    upper = np.array([0.15, 0.0, -0.12]) + 0.175 * (elbow_at - [0.15, 0.0, -0.12]) / 0.35
    fore = elbow_at + 0.5 * (_tip(shoulder, elbow) - elbow_at)
    return (0.15 * upper + 0.1 * fore) / 2.5  # the body's CoM is the root origin


@pytest.mark.parametrize(("shoulder", "elbow"), [(0.0, 0.0), (0.5, 0.0), (1.0, -0.7)])
def test_a_locked_arm_is_a_rigid_vehicle_with_the_tool_where_the_arm_puts_it(
        shoulder: float, elbow: float) -> None:
    vehicle = locked_vehicle(ARM_TOML, {"shoulder": shoulder, "elbow": elbow})
    assert list(vehicle.frames) == ["upper_arm", "forearm", "tool"]
    assert vehicle.mass == pytest.approx(2.5, abs=1e-12)
    com = _com(shoulder, elbow)
    np.testing.assert_allclose(vehicle.frames["tool"].offset, _tip(shoulder, elbow) - com,
                               atol=1e-12)
    np.testing.assert_allclose(vehicle.rotors[0].position, np.array([0.39, 0, 0]) - com,
                               atol=1e-12)


@pytest.mark.parametrize(("angles", "message"), [
    ({"shoulder": 3.0, "elbow": 0.0},
     "lock.shoulder: 3.0 rad is outside the joint's limits [-0.2, 1.4] rad"),
    ({"shoulder": 0.0}, "lock.elbow: joint 'elbow' moves; give its angle [rad] (a rigid "
                        "vehicle has every joint locked)"),
    ({"shoulder": 0.0, "elbow": 0.0, "wrist": 0.0},
     "lock.wrist: the URDF has no moving joint 'wrist' (its moving joints: shoulder, elbow)"),
    ({"shoulder": "up", "elbow": 0.0}, "lock.shoulder: expected an angle [rad], got 'up'"),
])
def test_a_lock_must_name_every_joint_within_its_limits(angles, message: str) -> None:
    with pytest.raises(VehicleError) as caught:
        locked_vehicle(ARM_TOML, angles)
    assert str(caught.value) == f"{ARM_TOML}: {message}"


def test_a_vehicle_file_may_lock_the_arm_and_is_then_a_mission_vehicle(tmp_path: Path) -> None:
    path = _copy(tmp_path, ARM_URDF.read_text())
    path.write_text(path.read_text() + "\n[lock]\nshoulder = 0.5  # [rad]\nelbow = 0.0\n")
    assert load_vehicle(path) == locked_vehicle(ARM_TOML, {"shoulder": 0.5, "elbow": 0.0})


def test_an_arm_too_heavy_to_hover_with_is_the_hover_check(tmp_path: Path) -> None:
    path = _copy(tmp_path, ARM_URDF.read_text().replace('<mass value="0.1"/>',
                                                        '<mass value="3.0"/>'))
    with pytest.raises(VehicleError) as caught:
        load_articulated_vehicle(path)
    assert str(caught.value).startswith(f"{path}: force_min, force_max: no rotor forces in")
