"""Re-planning an articulated vehicle's mission (specs/handover_arm.stl,
`replan.MissionProblem`): the arm's joints are body-relative, so the old plan carried with
a worker who moved keeps its joint states, and the re-plan verifies on the new pose."""

from __future__ import annotations

import casadi
import numpy as np
import pytest

from stlmission.compiler.planning.multirotor_trajectory import joint_torques, table_states
from stlmission.compiler.planning.planner import Plan
from stlmission.compiler.planning.replan import mission_problem
from stlmission.compiler.semantics.geometry import FramePose, rotation_matrix
from stlmission.mission import Mission
from tests.support.replan_handover import flown_prefix, mission_and_plan

mission, plan = mission_and_plan("specs/handover_arm.stl")


def _pose(dx: float, dy: float, yaw_deg: float) -> FramePose:
    return FramePose(np.array([dx, dy, 0.0]), rotation_matrix(0.0, 0.0, np.radians(yaw_deg)))


def test_the_torques_of_no_steps_are_an_empty_matrix(mission: Mission) -> None:
    vehicle = mission.compiled.vehicle
    layout = vehicle.layout
    state = np.zeros((layout.state_size, 1))

    assert joint_torques(vehicle, state, np.zeros((layout.input_size, 0))).shape == (2, 0)
    symbolic = joint_torques(vehicle, casadi.MX.sym("x", layout.state_size, 1),
                             casadi.MX.sym("u", layout.input_size, 0))
    assert symbolic.shape == (2, 0)


def test_a_worker_pose_the_start_cannot_satisfy_is_a_failed_plan_not_an_error(
        mission: Mission) -> None:
    # the start (-1.8, 0, 1.9) m is then 0.6 m inside `behind` (x in [-1.1, 0.3] m of
    # the worker's frame): no continuation of it reaches kappa
    inside = _pose(-1.2, 0.0, 0.0)

    again = mission_problem(mission.compiled).solve(frames={"operator": inside})

    assert not again.success
    assert "bound the robustness by" in again.message
    assert again.robustness < 0.0


@pytest.mark.slow
def test_an_arm_mission_replans_for_a_worker_who_stepped_aside(mission: Mission,
                                                               plan: Plan) -> None:
    moved = _pose(0.3, 0.2, 0.0)
    assert mission.robustness(plan.trajectory, frames={"operator": moved}) < plan.kappa

    again = mission_problem(mission.compiled).solve(frames={"operator": moved}, warm=plan)

    assert again.success, again.message
    assert again.robustness >= again.kappa - 1e-6
    assert again.robustness == pytest.approx(
        mission.robustness(again.trajectory, frames={"operator": moved}))
    table = again.trajectory
    assert np.all(np.abs(table["tau_shoulder"]) <= 4.0 + 1e-6)
    assert np.all(np.abs(table["tau_elbow"]) <= 2.0 + 1e-6)
    # the tool, not the body, is held in the moved handover box: the arm still reaches down
    assert table["q_shoulder"].max() > 0.5


@pytest.mark.slow
def test_an_arm_replan_keeps_the_flown_prefix_with_its_joints(mission: Mission,
                                                              plan: Plan) -> None:
    prefix = flown_prefix(mission, plan, 40)

    again = mission_problem(mission.compiled).solve(frames={"operator": _pose(0.1, 0.0, 5.0)},
                                                    prefix=prefix, warm=plan)

    assert again.success, again.message
    states, _ = table_states(mission.compiled, again.trajectory)
    np.testing.assert_array_equal(states[:, :41], prefix.states)
    joints = mission.compiled.vehicle.layout.joint_angles
    assert np.abs(states[joints, 41:] - states[joints, 40:41]).max() > 0.01  # moving on
