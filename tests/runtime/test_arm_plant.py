"""The articulated plant: Pinocchio's ABA over the URDF's tree against the planner's CasADi
model, the locked arm against the rigid plant, saturation, joint stops and impulses."""

from __future__ import annotations

import numpy as np
import pinocchio
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlmission.compiler.vehicles.articulated import (
    articulated_dynamics,
    joint_torque_function,
    load_articulated_vehicle,
    locked_vehicle,
)
from stlmission.compiler.vehicles.multirotor import hover_forces
from stlmission.runtime.articulated_plant import (
    ArticulatedPlant,
    articulated_state,
    from_articulated_state,
)
from stlmission.runtime.config import load_runtime_config
from stlmission.runtime.plant import Plant, from_paper_state, rotation_from_euler

ARM = "specs/vehicles/tilted_hexarotor_arm.toml"


@pytest.fixture(scope="module")
def vehicle():
    return load_articulated_vehicle(ARM)


@pytest.fixture(scope="module")
def dynamics(vehicle):
    return articulated_dynamics(vehicle)


@pytest.fixture(scope="module")
def plant(vehicle):
    return ArticulatedPlant(vehicle, load_runtime_config().plant)


def _state(draw_values, vehicle) -> np.ndarray:
    """A planner state from 12 + 2 n_j + N_p numbers in [-1, 1]."""
    r = np.asarray(draw_values)
    nj = vehicle.n_joints
    lower = np.array([j.lower for j in vehicle.joints])
    upper = np.array([j.upper for j in vehicle.joints])
    return np.concatenate([
        2.0 * r[0:3], 1.2 * r[3:6], 2.0 * r[6:9], 3.0 * r[9:12],
        lower + (upper - lower) * (r[12:12 + nj] + 1.0) / 2.0, 3.0 * r[12 + nj:12 + 2 * nj],
        6.0 + 5.0 * r[12 + 2 * nj:]])


@settings(max_examples=60, deadline=None)
@given(values=st.lists(st.floats(-1.0, 1.0), min_size=22, max_size=22),
       accelerations=st.lists(st.floats(-20.0, 20.0), min_size=2, max_size=2))
def test_accelerations_equal_the_planners_model(vehicle, dynamics, plant, values,
                                                accelerations):
    """The plant under the torques the planner derives for its commanded joint
    accelerations moves as the planner's model does."""
    x = _state(values, vehicle)
    nj = vehicle.n_joints
    u = np.concatenate([np.zeros(vehicle.n_rotors), accelerations])
    expected = np.array(dynamics(x, u)).ravel()
    torques = np.array(joint_torque_function(vehicle)(x, u)).ravel()
    state = from_articulated_state(x, nj)
    a = plant.accelerations(state, torques)
    np.testing.assert_allclose(a[6:], accelerations, atol=1e-9, rtol=0)
    R = rotation_from_euler(x[3:6])
    v_dot = R @ (a[0:3] + np.cross(state.v[3:6], state.v[0:3]))  # body spatial -> world
    np.testing.assert_allclose(v_dot, expected[6:9], atol=1e-9, rtol=0)
    np.testing.assert_allclose(a[3:6], expected[9:12], atol=1e-9, rtol=0)
    np.testing.assert_allclose(a[6:], expected[12 + nj:12 + 2 * nj], atol=1e-9, rtol=0)
    np.testing.assert_allclose(articulated_state(state, nj), x, atol=1e-12)


def _holding_torque(plant: ArticulatedPlant, xi: np.ndarray) -> np.ndarray:
    """The joint torques [N m] that keep the arm's angles fixed (q_dd = 0) under the rotor
    forces ``xi``: the root's acceleration with the arm rigid, then the joint rows."""
    model, data, state = plant.model, plant.data, plant.state
    M = pinocchio.crba(model, data, state.q)
    M = np.triu(M) + np.triu(M, 1).T
    h = pinocchio.nonLinearEffects(model, data, state.q, state.v)
    wrench = plant.G @ xi
    a_root = np.linalg.solve(M[:6, :6], wrench - h[:6])
    return M[6:, :6] @ a_root + h[6:]


def test_locked_arm_flies_as_the_rigid_plant_of_the_locked_vehicle(vehicle):
    config = load_runtime_config().plant
    angles = {"shoulder": 0.5, "elbow": -0.3}
    rigid = locked_vehicle(ARM, angles)
    arm = ArticulatedPlant(vehicle, config)
    nj = vehicle.n_joints
    eta = np.array([0.1, -0.05, 0.3])
    x = np.concatenate([[0.5, -0.2, 1.0], eta, np.zeros(6), list(angles.values()),
                        np.zeros(nj), hover_forces(rigid)])
    arm.set_state(from_articulated_state(x, nj))
    # the locked vehicle's body sits at the tree's CoM: same axes, origin shifted by c
    com, _ = arm.center_of_mass()
    R = rotation_from_euler(eta)
    c = R.T @ (com - x[0:3])
    rigid_plant = Plant(rigid, config, from_paper_state(
        np.concatenate([com, eta, np.zeros(6), hover_forces(rigid)]), rigid.n_rotors))
    rng = np.random.default_rng(3)
    commands = hover_forces(rigid) + rng.uniform(-0.4, 0.4, (300, rigid.n_rotors))
    for xi_cmd in commands:  # 0.3 s, a new command every plant step
        xi_next = arm.state.xi + (xi_cmd - arm.state.xi) * arm._lag
        torque = _holding_torque(arm, xi_next)
        assert np.all(np.abs(torque) <= arm.effort)  # the servos can hold it
        arm.step(np.concatenate([xi_cmd, torque]))
        rigid_plant.step(xi_cmd)
    flown = arm.articulated_state()
    expected = rigid_plant.paper_state()
    R = rotation_from_euler(flown[3:6])
    # the arm stays locked ...
    np.testing.assert_allclose(flown[12:12 + nj], list(angles.values()), atol=1e-6)
    np.testing.assert_allclose(flown[12 + nj:12 + 2 * nj], 0.0, atol=1e-4)
    # ... and the vehicle moves as the rigid one (which moved by centimetres)
    assert np.linalg.norm(expected[0:3] - com) > 0.01
    np.testing.assert_allclose(flown[0:3] + R @ c, expected[0:3], atol=1e-5)
    np.testing.assert_allclose(flown[3:6], expected[3:6], atol=1e-5)
    np.testing.assert_allclose(flown[9:12], expected[9:12], atol=1e-4)


def test_commands_are_saturated(vehicle):
    plant = ArticulatedPlant(vehicle, load_runtime_config().plant)
    n = vehicle.n_rotors
    xi, torque = plant.saturate(np.concatenate([np.full(n, 50.0), [100.0, -100.0]]))
    np.testing.assert_array_equal(xi, vehicle.force_max)
    np.testing.assert_array_equal(torque, [4.0, -2.0])  # the URDF's efforts
    plant.step(np.concatenate([np.full(n, 50.0), [100.0, -100.0]]))
    np.testing.assert_array_equal(plant.applied_torque, [4.0, -2.0])


def test_a_joint_stops_at_its_limit_and_the_stop_pushes_the_base(vehicle):
    plant = ArticulatedPlant(vehicle, load_runtime_config().plant)
    nj = vehicle.n_joints
    x = np.concatenate([[0.0, 0.0, 1.0], np.zeros(9), [1.38, 0.0], [2.5, 0.0], np.zeros(6)])
    plant.set_state(from_articulated_state(x, nj))
    momentum_before = plant.mass * plant.center_of_mass()[1]
    angles, rates = [], []
    for _ in range(20):  # rotors off (clipped to force_min), the arm swinging down
        plant.step(np.zeros(vehicle.n_rotors + nj))
        q, qd = plant.joint_state()
        angles.append(q[0])
        rates.append(qd[0])
    hit = int(np.argmax(np.array(angles) >= 1.4))
    assert angles[hit] == 1.4 and hit < 19  # reached the stop and held there, never past
    assert max(angles) == 1.4
    assert rates[hit] == pytest.approx(0.0, abs=1e-12)  # the rate into the stop is gone
    # the stop's impulse is internal: the tree's momentum changed by gravity only (the
    # rotors are at force 0 here, below force_min only in the command: clipped to 0.29 N)
    weight_impulse = np.array([0.0, 0.0, -plant.mass * vehicle.gravity]) * 20 * plant.step_size
    momentum_after = plant.mass * plant.center_of_mass()[1]
    rotor_impulse = momentum_after - momentum_before - weight_impulse
    assert np.linalg.norm(rotor_impulse) < 6 * 0.29 * 20 * plant.step_size + 1e-9


def test_an_impulse_through_the_com_changes_its_velocity_by_impulse_over_mass(vehicle):
    plant = ArticulatedPlant(vehicle, load_runtime_config().plant)
    nj = vehicle.n_joints
    x = np.concatenate([[0.0, 0.0, 1.0], [0.2, 0.1, 0.5], np.zeros(6), [0.7, -0.4],
                        [0.5, -1.0], np.zeros(6)])
    plant.set_state(from_articulated_state(x, nj))
    _, before = plant.center_of_mass()
    plant.apply_impulse(np.array([1.0, -2.0, 0.5]))
    _, after = plant.center_of_mass()
    np.testing.assert_allclose(after - before, np.array([1.0, -2.0, 0.5]) / plant.mass,
                               atol=1e-12)
