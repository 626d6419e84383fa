"""Re-planning the whole mission (compiler.planning.replan): new frame poses, a fixed
flown prefix, the built-once problem and its cache, failures that keep the old plan."""

import dataclasses

import numpy as np
import pytest

from stlmission import Prefix
from stlmission.compiler.language.errors import PlanningError
from stlmission.compiler.planning.choices import Guess
from stlmission.compiler.planning.multirotor_trajectory import table_states
from stlmission.compiler.planning.planner import plan_mission
from stlmission.compiler.planning.replan import mission_problem
from stlmission.compiler.semantics.geometry import FramePose, rotation_matrix
from stlmission.mission import load_mission
from tests.support import replan_handover
from tests.support.replan_handover import HANDOVER, flown_prefix

mission = replan_handover.mission
plan = replan_handover.plan


def _moved(dx: float, dy: float, yaw_deg: float) -> FramePose:
    return FramePose(np.array([dx, dy, 0.0]), rotation_matrix(0.0, 0.0, np.radians(yaw_deg)))


def test_replan_at_the_nominal_pose_reproduces_the_plan(mission, plan):
    again = mission.replan(plan, frames={"operator": mission.compiled.poses["operator"]})
    assert again.success
    assert again.robustness == pytest.approx(plan.robustness, abs=0.01)
    assert again.prefix_steps == 0
    assert again.frames["operator"] == pytest.approx((0, 0, 0, 0, 0, 0), abs=1e-12)


def test_a_flown_trajectory_table_is_a_warm_start(mission, plan):
    # what the runtime has in flight: the active plan's table, not a Plan
    problem = mission_problem(mission.compiled)
    again = problem.solve(frames={"operator": mission.compiled.poses["operator"]},
                          prefix=flown_prefix(mission, plan, 20), warm=plan.trajectory)
    assert again.success
    assert again.robustness == pytest.approx(plan.robustness, abs=0.01)
    assert again.prefix_steps == 20


def test_plan_records_its_frames_and_prefix(plan):
    row = plan.summary.iloc[0]
    assert row["prefix_steps"] == 0
    assert [row[f"frame_operator_{k}"] for k in ("x", "y", "z", "roll", "pitch", "yaw")] \
        == pytest.approx([0, 0, 0, 0, 0, 0], abs=1e-12)


@pytest.mark.slow
def test_replan_for_a_moved_worker_keeps_the_prefix_and_moves_the_handover(mission, plan):
    moved = _moved(0.3, 0.0, 10.0)
    prefix = flown_prefix(mission, plan, 20)  # 2 s flown
    again = mission.replan(plan, frames={"operator": moved}, prefix=prefix)
    assert again.success
    assert mission.robustness(again.trajectory, frames={"operator": moved}) \
        >= again.kappa - 1e-6
    states, inputs = table_states(mission.compiled, again.trajectory)
    np.testing.assert_array_equal(states[:, :21], prefix.states)
    np.testing.assert_array_equal(inputs[:, :20], prefix.inputs)
    assert again.prefix_steps == 20
    assert again.frames["operator"][0] == pytest.approx(0.3)
    assert again.frames["operator"][5] == pytest.approx(np.radians(10.0))
    assert again.guess == "previous plan, carried with the moved frame, held after 5.1 s"
    # the handover is where the worker now stands: the old one moved with the worker
    assert again.margins["ho"] >= again.kappa
    old_end = table_states(mission.compiled, plan.trajectory)[0][0:3, -1]
    np.testing.assert_allclose(states[0:3, -1], moved.rotation @ old_end + moved.position,
                               atol=0.05)


@pytest.mark.slow
def test_an_unreachable_pose_fails_with_the_failing_predicates_and_keeps_the_plan(
        mission, plan):
    before = plan.trajectory.copy()
    # the operator stands where the vehicle starts: it starts inside `behind`
    start = np.array([-1.8, 0.0, 0.0])
    again = mission.replan(plan, frames={"operator": FramePose(start, np.eye(3))})
    assert not again.success
    assert "beh" in again.message
    assert plan.success
    assert plan.trajectory.equals(before)
    # the problem's next warm start is still the last verified plan, not the failure
    assert mission_problem(mission.compiled, plan.options).last is not again


@pytest.mark.slow
def test_a_replan_for_a_moved_worker_reproduces_a_plan_from_scratch_for_that_pose(
        mission, plan):
    moved = _moved(0.25, -0.15, -12.0)
    scratch = plan_mission(mission.compiled.with_poses({"operator": moved}))
    again = mission.replan(plan, frames={"operator": moved})
    assert scratch.success and again.success
    assert again.guess == "previous plan, carried with the moved frame, held after 3.1 s"
    assert again.robustness == pytest.approx(scratch.robustness, abs=0.01)


def test_unknown_frame_is_a_planning_error(mission):
    problem = mission_problem(mission.compiled)
    with pytest.raises(PlanningError, match="unknown frame 'worker': the mission's frames "
                                            "are operator"):
        problem.solve(frames={"worker": _moved(0, 0, 0)})


@pytest.mark.parametrize(("states", "inputs", "sentence"), [
    (np.zeros((18, 3, 1)), None, r"a prefix's states must be an \(nx, j\+1\) array"),
    (np.full((18, 2), np.nan), None, "a prefix's states must be finite numbers"),
    (np.zeros((18, 3)), np.zeros((6, 3)), r"a prefix's inputs must be an \(nu, 2\) array"),
    (np.zeros((18, 3)), np.full((6, 2), np.inf), "a prefix's inputs must be finite"),
])
def test_a_malformed_prefix_is_a_planning_error(states, inputs, sentence):
    with pytest.raises(PlanningError, match=sentence):
        Prefix(states, inputs)


@pytest.mark.parametrize(("states", "inputs", "sentence"), [
    (np.zeros((17, 3)), None, "a prefix's states must have 18 rows"),
    (np.zeros((18, 3)), np.zeros((5, 2)), "a prefix's inputs must have 6 rows"),
    (np.zeros((18, 172)), None, "a prefix of 171 steps leaves nothing to plan of the "
                                "mission's 170 steps"),
])
def test_a_prefix_that_does_not_fit_the_mission_is_a_planning_error(
        mission, states, inputs, sentence):
    with pytest.raises(PlanningError, match=sentence):
        mission_problem(mission.compiled).solve(prefix=Prefix(states, inputs))


def test_equal_missions_share_one_problem_and_other_options_or_vehicles_do_not():
    first = load_mission(HANDOVER).compiled
    second = load_mission(HANDOVER).compiled
    assert mission_problem(first) is mission_problem(second)
    assert mission_problem(first, {"nlp_substeps": 3}) is not mission_problem(first)
    heavier = dataclasses.replace(first, vehicle=dataclasses.replace(
        first.vehicle, mass=first.vehicle.mass + 0.1))
    assert mission_problem(heavier) is not mission_problem(first)


def test_a_replan_cut_short_by_its_cap_is_a_success_when_it_verifies_a_plan_is_not(
        mission, plan):
    # from the plan itself one IPOPT iteration stays well above kappa
    again = mission_problem(mission.compiled, {"max_iter": 1}).solve(warm=plan)
    assert again.status == "Maximum_Iterations_Exceeded"
    assert again.robustness >= again.kappa
    assert again.success
    assert again.message == ("verified; solver status Maximum_Iterations_Exceeded: stopped "
                             "before converging")
    states, inputs = table_states(mission.compiled, plan.trajectory)
    fresh = plan_mission(mission.compiled, warm_start=Guess(states, "the plan", inputs=inputs),
                         options={"max_iter": 1})
    assert fresh.robustness >= fresh.kappa
    assert not fresh.success
    assert fresh.message.startswith("solver status Maximum_Iterations_Exceeded: not "
                                    "converged, although what it found verifies")


def test_a_replan_solves_to_replan_tol_and_a_plan_to_tol(mission):
    from stlmission.compiler.planning.options import PlannerOptions
    from stlmission.compiler.planning.transcribe import ipopt_options

    problem = mission_problem(mission.compiled, {"replan_tol": 1e-6})
    assert ipopt_options("exact", problem.options)["tol"] == 1e-6
    assert ipopt_options("exact", PlannerOptions())["tol"] == 1e-8
    with pytest.raises(PlanningError, match="planner option 'replan_tol' takes a number > 0"):
        mission_problem(mission.compiled, {"replan_tol": 0.0})
