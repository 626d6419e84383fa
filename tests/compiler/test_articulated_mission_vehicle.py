"""The articulated vehicle as a mission vehicle (issue #18 part 3): a URDF with moving
joints and no [lock] loads as an `ArticulatedVehicle` with its `StateLayout`; its hover
state is an equilibrium of the tree dynamics, held by the gravity torques at the joints; the
planner's bounds come from the URDF; the trajectory table has q_/qd_/qdd_/tau_ columns after
the base's and `table_states` reads them back."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from stlmission.compiler.language.frontend import compile_text
from stlmission.compiler.planning.multirotor_trajectory import (
    effort_limits,
    final_rest,
    hold_inputs,
    joint_energy,
    joint_torques,
    table_states,
    trajectory_table,
)
from stlmission.compiler.planning.options import PlannerOptions
from stlmission.compiler.planning.request import SolveRequest
from stlmission.compiler.planning.transcribe import variable_bounds
from stlmission.compiler.vehicles.articulated import ArticulatedVehicle, hover_torques
from stlmission.compiler.vehicles.dynamics import continuous_dynamics, initial_state
from stlmission.compiler.vehicles.files import load_vehicle_file
from stlmission.compiler.vehicles.multirotor import Vehicle
from stlmission.compiler.vehicles.state_layout import StateLayout
from tests.support.paths import VEHICLES

ARM_TOML = VEHICLES / "tilted_hexarotor_arm.toml"
MISSION = f'''mission arm
vehicle "{ARM_TOML}"
horizon 0.3 s
step 0.1 s
start position (1, 2, 1.5) m rpy (0, 0, 0) deg
spec := always[0 s, 0.3 s] joint.shoulder >= -0.1 rad
'''


@pytest.fixture(scope="module")
def arm() -> ArticulatedVehicle:
    vehicle = load_vehicle_file(ARM_TOML)
    assert isinstance(vehicle, ArticulatedVehicle)
    return vehicle


def test_the_layouts_of_the_rigid_and_the_articulated_vehicle(arm: ArticulatedVehicle) -> None:
    rigid = load_vehicle_file(VEHICLES / "tilted_hexarotor.toml")
    assert isinstance(rigid, Vehicle)
    assert rigid.layout == StateLayout(6)
    assert (rigid.layout.state_size, rigid.layout.input_size) == (18, 6)
    assert rigid.layout.rotor_forces == slice(12, 18)
    layout = arm.layout
    assert layout == StateLayout(6, ("shoulder", "elbow"))
    assert (layout.joint_angles, layout.joint_rates, layout.rotor_forces) == (
        slice(12, 14), slice(14, 16), slice(16, 22))
    assert (layout.rotor_force_rates, layout.joint_accelerations) == (slice(0, 6), slice(6, 8))
    assert (layout.state_size, layout.input_size) == (22, 8)
    assert layout.joint_index("elbow") == 1
    with pytest.raises(KeyError):
        layout.joint_index("wrist")


def test_a_lock_table_keeps_the_arm_vehicle_rigid(tmp_path: Path) -> None:
    (tmp_path / "tilted_hexarotor_arm.urdf").write_text(
        (VEHICLES / "tilted_hexarotor_arm.urdf").read_text())
    path = tmp_path / "locked.toml"
    path.write_text(ARM_TOML.read_text() + "\n[lock]\nshoulder = 0.5\nelbow = 0.0\n")
    assert isinstance(load_vehicle_file(path), Vehicle)


def test_the_arm_vehicle_weighs_its_links(arm: ArticulatedVehicle) -> None:
    assert arm.mass == pytest.approx(2.25 + 0.15 + 0.1)
    assert arm.rest_angles == (0.0, 0.0)


def test_the_gravity_torques_hold_the_arm_straight_out(arm: ArticulatedVehicle) -> None:
    # g (m_upper 0.175 + m_fore (0.35 + 0.15)) at the shoulder, g m_fore 0.15 at the elbow;
    # negative: positive angles pitch the arm down
    g = 9.81
    np.testing.assert_allclose(hover_torques(arm, (0.0, 0.0)),
                               [-g * (0.15 * 0.175 + 0.1 * 0.5), -g * 0.1 * 0.15], rtol=1e-12)
    # pointing straight down (pi/2 at the shoulder) gravity has no lever arm
    np.testing.assert_allclose(hover_torques(arm, (np.pi / 2, 0.0)), [0.0, 0.0], atol=1e-12)


def test_the_start_is_an_equilibrium_of_the_tree(arm: ArticulatedVehicle) -> None:
    mission = compile_text(MISSION)
    x0 = initial_state(mission, arm)
    layout = arm.layout
    np.testing.assert_array_equal(x0[layout.position], [1.0, 2.0, 1.5])
    np.testing.assert_array_equal(x0[layout.joint_angles], arm.rest_angles)
    u = hold_inputs(arm, 1)[:, 0]
    x_dot = np.array(continuous_dynamics(arm)(x0, u)).ravel()
    np.testing.assert_allclose(x_dot, 0.0, atol=1e-9)
    assert np.array(final_rest(arm, x0, u)).ravel() == pytest.approx(np.zeros(8), abs=1e-9)
    # what holds the arm still are Pinocchio's gravity torques (RNEA)
    np.testing.assert_allclose(joint_torques(arm, x0[:, None], u[:, None]).ravel(),
                               hover_torques(arm, arm.rest_angles), rtol=0, atol=1e-9)
    # a commanded acceleration is not a rest: the final rows see it
    moving = u.copy()
    moving[layout.joint_accelerations] = (1.0, 0.0)
    assert np.abs(np.array(final_rest(arm, x0, moving))).max() > 0.1


def test_the_planner_bounds_come_from_the_urdf(arm: ArticulatedVehicle) -> None:
    mission = compile_text(MISSION)
    request = SolveRequest(mission, "exact", 0.0, 0.0, 10.0,
                           np.zeros((22, mission.steps + 1)))
    lbx, ubx, lbu, ubu, _, _ = variable_bounds(request)
    layout = arm.layout
    np.testing.assert_array_equal(lbx[layout.joint_angles, 1], [-0.2, -1.5])
    np.testing.assert_array_equal(ubx[layout.joint_angles, 1], [1.4, 1.5])
    np.testing.assert_array_equal(ubx[layout.joint_rates, 1], [3.0, 4.0])
    np.testing.assert_array_equal(lbx[layout.joint_rates, 1], [-3.0, -4.0])
    np.testing.assert_array_equal(ubx[layout.joint_rates, -1], [0.0, 0.0])  # ends at rest
    np.testing.assert_array_equal(ubu[layout.joint_accelerations, 0], [200.0, 200.0])
    np.testing.assert_array_equal(lbu[layout.joint_accelerations, 0], [-200.0, -200.0])
    slow = replace(request, options=PlannerOptions(joint_acceleration_limit=5.0))
    np.testing.assert_array_equal(variable_bounds(slow)[3][layout.joint_accelerations], 5.0)
    # the torques are rows: vec of (n_j, N), the URDF's efforts
    lower, upper = effort_limits(arm, 2)
    np.testing.assert_array_equal(upper, [4.0, 2.0, 4.0, 2.0])
    np.testing.assert_array_equal(lower, -upper)
    np.testing.assert_array_equal(lbx[layout.rotor_forces, 1], arm.force_min)
    # the start is fixed, arm included
    np.testing.assert_array_equal(lbx[:, 0], initial_state(mission, arm))


def test_the_trajectory_table_has_the_joint_columns_after_the_base(
        arm: ArticulatedVehicle) -> None:
    mission = compile_text(MISSION)
    rng = np.random.default_rng(3)
    states = rng.uniform(0.5, 1.0, (22, 4))
    inputs = rng.normal(size=(8, 3))
    table = trajectory_table(mission, states, inputs)
    base = ["t", "p_x", "p_y", "p_z", "roll", "pitch", "yaw", "v_x", "v_y", "v_z",
            "omega_x", "omega_y", "omega_z", *(f"xi_{i}" for i in range(1, 7)),
            *(f"rotor_speed_{i}" for i in range(1, 7)), *(f"u_{i}" for i in range(1, 7))]
    assert list(table.columns) == [*base, "q_shoulder", "q_elbow", "qd_shoulder",
                                   "qd_elbow", "qdd_shoulder", "qdd_elbow", "tau_shoulder",
                                   "tau_elbow"]
    np.testing.assert_array_equal(table["q_elbow"], states[13])
    np.testing.assert_array_equal(table["xi_1"], states[16])
    np.testing.assert_array_equal(table["qdd_shoulder"], [*inputs[6], 0.0])
    back_states, back_inputs = table_states(mission, table)
    np.testing.assert_array_equal(back_states, states)
    np.testing.assert_array_equal(back_inputs, inputs)


def test_the_joint_energy_is_the_sum_of_squared_torques() -> None:
    assert joint_energy(np.array([[1.0, -2.0], [0.5, 0.0]])) == pytest.approx(1.0 + 4.0 + 0.25)


def test_the_urdf_effort_bounds_the_derived_torques(tmp_path: Path) -> None:
    # a shoulder of 0.5 N m cannot hold the arm straight out (0.75 N m against gravity): the
    # plan must let it pitch down, within 0.5 N m at every step, to an angle it can hold
    urdf = (VEHICLES / "tilted_hexarotor_arm.urdf").read_text().replace(
        'effort="4" velocity="3"', 'effort="0.5" velocity="3"')
    (tmp_path / "tilted_hexarotor_arm.urdf").write_text(urdf)
    (tmp_path / "weak.toml").write_text(ARM_TOML.read_text())
    mission_text = MISSION.replace(str(ARM_TOML), str(tmp_path / "weak.toml")).replace(
        "horizon 0.3 s", "horizon 1.5 s").replace("0.3 s]", "1.5 s]")
    mission_path = tmp_path / "weak.stl"
    mission_path.write_text(mission_text + "plan\n  minimize 0.5 * energy - robustness\n")
    from stlmission.mission import load_mission

    plan = load_mission(mission_path).plan()
    table = plan.trajectory
    weak = load_vehicle_file(tmp_path / "weak.toml")
    assert isinstance(weak, ArticulatedVehicle)
    assert weak.joints[0].effort == 0.5
    tau = table["tau_shoulder"].to_numpy()[:-1]
    assert np.abs(tau).max() <= 0.5 + 1e-6
    assert tau.min() == pytest.approx(-0.5, abs=1e-3)  # the bound is what holds it
    final = (table["q_shoulder"].iloc[-1], table["q_elbow"].iloc[-1])
    assert final[0] > 0.5  # pitched down from 0
    assert abs(hover_torques(weak, final)[0]) <= 0.5 + 1e-3  # and held there


def test_a_torque_predicate_plans_on_the_derived_torques(tmp_path: Path) -> None:
    # holding the arm straight out takes -0.75 N m at the shoulder; asking >= -0.6 N m
    # throughout, the plan must pitch the arm down, and the NLP sees the derived torques
    path = tmp_path / "torque.stl"
    path.write_text(MISSION.replace("horizon 0.3 s", "horizon 1.5 s").replace(
        "spec := always[0 s, 0.3 s] joint.shoulder >= -0.1 rad",
        "spec := always[0 s, 1.5 s] joint.shoulder.torque >= -0.6 N*m")
        + "plan\n  minimize 0.5 * energy - robustness\n")
    from stlmission.mission import load_mission

    mission = load_mission(path)
    plan = mission.plan()
    assert plan.success, plan.message
    assert plan.robustness > 0.1
    assert plan.robustness == pytest.approx(mission.robustness(plan.trajectory))
    assert plan.trajectory["tau_shoulder"].to_numpy()[:-1].min() >= -0.6 + 0.1
    assert plan.trajectory["q_shoulder"].iloc[-1] > 0.3  # pitched down from 0
