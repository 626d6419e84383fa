"""The windowed re-plan (option replan_window, compiler.planning.window_nlp): only a
window after the prefix solved, the old plan carried with the moved frame held after it;
the full re-plan when the move tilts the frame or the held tail falls short of kappa."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlmission.compiler import ir
from stlmission.compiler.language.errors import PlanningError
from stlmission.compiler.planning.candidates import selectors
from stlmission.compiler.planning.carried import carried_states, turns_about_z
from stlmission.compiler.planning.choices import AtomChoice
from stlmission.compiler.planning.exact_nlp import exact_nlp, pose_values, structure_key
from stlmission.compiler.planning.multirotor_trajectory import table_states
from stlmission.compiler.planning.planner import plan_mission
from stlmission.compiler.planning.replan import mission_problem, window_end
from stlmission.compiler.planning.window_nlp import window_choices, window_nlp
from stlmission.compiler.semantics.geometry import FramePose, rotation_matrix
from tests.support import replan_handover
from tests.support.replan_handover import flown_prefix

FULL = {"replan_window": 0.0}


mission = replan_handover.mission
plan = replan_handover.plan


def _pose(dx: float, dy: float, yaw_deg: float, roll_deg: float = 0.0) -> FramePose:
    return FramePose(np.array([dx, dy, 0.0]),
                     rotation_matrix(np.radians(roll_deg), 0.0, np.radians(yaw_deg)))


@settings(max_examples=30, deadline=None)
@given(yaw0=st.floats(-180, 180), yaw1=st.floats(-180, 180),
       tilt=st.floats(0.01, 30), axis=st.sampled_from(["roll", "pitch"]))
def test_only_a_turn_about_z_keeps_the_dynamics(yaw0, yaw1, tilt, axis):
    before = _pose(0.3, -0.2, yaw0)
    assert turns_about_z(before, _pose(-1.0, 2.0, yaw1))
    angles = {"roll": (np.radians(tilt), 0.0), "pitch": (0.0, np.radians(tilt))}[axis]
    tilted = FramePose(np.zeros(3), rotation_matrix(*angles, np.radians(yaw1)))
    assert not turns_about_z(before, tilted)


def test_window_choices_keep_the_free_samples_counted_from_the_first():
    choice = AtomChoice(ir.FalseF(), np.array([3, 20, 21, 25, 50, 51]), np.arange(6))
    (kept,) = window_choices((choice,), 20, 51)  # free samples 21..50
    np.testing.assert_array_equal(kept.times, [0, 4, 29])
    np.testing.assert_array_equal(kept.component, [2, 3, 4])
    assert window_choices((choice,), 30, 40) == ()


@pytest.mark.parametrize(("times", "margins", "held"), [
    ([10, 30, 60], [0.5, 0.5, 0.5], 51),  # nothing short: the window itself
    ([10, 40, 60], [0.5, 0.1, 0.5], 51),  # short inside the window
    ([10, 51, 60], [0.5, 0.1, 0.5], 81),  # short at the first held sample: twice as long
    ([10, 80, 60], [0.5, 0.1, 0.1], 81),
    ([10, 81, 60], [0.5, 0.1, 0.5], 111),
    ([10, 141, 60], [0.5, 0.1, 0.5], None),  # a window ending past the horizon
    ([20, 40, 60], [0.1, 0.5, 0.5], None),  # short on the flown prefix
])
def test_the_window_grows_by_its_length_until_the_held_margins_reach_kappa(
        times, margins, held):
    assert window_end(np.array(times), np.array(margins), 0.2, 20, 30, 170) == held


def test_a_negative_window_is_a_planning_error(mission):
    with pytest.raises(PlanningError, match="planner option 'replan_window' takes a number "
                                            ">= 0"):
        mission_problem(mission.compiled, {"replan_window": -1.0})


def test_the_window_nlp_margins_are_the_full_nlp_margins_at_the_same_samples(mission, plan):
    compiled = mission.compiled.with_poses({"operator": _pose(0.2, 0.1, 8.0)})
    problem = mission_problem(compiled)
    states, _ = table_states(compiled, plan.trajectory)
    choices = plan.choices
    full, _ = exact_nlp(compiled, problem.options)
    window, _ = window_nlp(compiled, problem.options, 30,
                           structure_key(compiled, problem.options))
    poses = pose_values(compiled)
    active, pick = selectors(full.candidates, choices)
    full_rows = np.array(full.margin_values(states, *poses.values(), pick)).ravel()
    inside = (active > 0) & (full.row_times > 20) & (full.row_times < 51)
    local_active, local_pick = selectors(window.candidates, window_choices(choices, 20, 51))
    window_rows = np.array(window.margin_values(
        states[:, 21:51], *(np.array(p)[:, 21:51] for p in poses.values()),
        local_pick)).ravel()
    assert inside.sum() == (local_active > 0).sum() > 0
    np.testing.assert_allclose(np.sort(window_rows[local_active > 0]),
                               np.sort(full_rows[inside]), atol=1e-12)


def test_a_windowed_replan_verifies_on_the_moved_pose_and_holds_the_carried_tail(
        mission, plan):
    moved = _pose(0.3, 0.0, 10.0)
    prefix = flown_prefix(mission, plan, 20)  # 2 s flown, samples 21..50 free, 51.. held
    again = mission_problem(mission.compiled).solve(frames={"operator": moved},
                                                    prefix=prefix, warm=plan)
    assert again.success
    assert again.guess == "previous plan, carried with the moved frame, held after 5.1 s"
    assert mission.robustness(again.trajectory, frames={"operator": moved}) \
        >= again.kappa - 1e-6
    states, inputs = table_states(mission.compiled, again.trajectory)
    old_states, old_inputs = table_states(mission.compiled, plan.trajectory)
    np.testing.assert_array_equal(states[:, :21], prefix.states)
    np.testing.assert_array_equal(inputs[:, 51:], old_inputs[:, 51:])  # the old inputs
    carried = carried_states(old_states, mission.compiled.poses["operator"], moved, 20, 30,
                             prefix.states[:, 20])
    # the verification re-simulated the held inputs from the window's end: the carried
    # plan, up to the NLP's integration error carried along the tail
    np.testing.assert_allclose(states[0:3, 51:], carried[0:3, 51:], atol=0.02)
    assert np.abs(states[0:3, 51:] - old_states[0:3, 51:]).max() > 0.2


def test_a_move_that_tilts_the_frame_replans_the_whole_horizon(mission, plan):
    tilted = _pose(0.1, 0.0, 5.0, roll_deg=3.0)
    again = mission_problem(mission.compiled).solve(
        frames={"operator": tilted}, prefix=flown_prefix(mission, plan, 20), warm=plan)
    assert again.guess == "previous plan, carried with the moved frame"
    assert again.success


def test_a_window_of_zero_replans_the_whole_horizon(mission, plan):
    again = mission_problem(mission.compiled, FULL).solve(
        frames={"operator": _pose(0.3, 0.0, 10.0)}, prefix=flown_prefix(mission, plan, 20),
        warm=plan)
    assert again.guess == "previous plan, carried with the moved frame"
    assert again.success


def test_a_carried_tail_that_leaves_the_workspace_gets_a_longer_window(mission, plan):
    # turned by 30 deg, the carried stop leaves the workspace from 5.2 s to 7.9 s: the
    # 3 s window after 2 s cannot reach kappa, twice as long can
    turned = _pose(0.0, 0.0, 30.0)
    again = mission_problem(mission.compiled).solve(
        frames={"operator": turned}, prefix=flown_prefix(mission, plan, 20), warm=plan)
    assert again.guess == "previous plan, carried with the moved frame, held after 8.1 s"
    assert again.success
    assert mission.robustness(again.trajectory, frames={"operator": turned}) \
        >= again.kappa - 1e-6


def test_a_window_too_short_for_the_move_falls_back_to_the_full_replan(mission, plan):
    # 0.6 m in 0.2 s (and then 0.4 s) is infeasible: the full re-plan verifies
    aside = _pose(0.6, 0.0, 0.0)
    again = mission_problem(mission.compiled, {"replan_window": 0.2}).solve(
        frames={"operator": aside}, prefix=flown_prefix(mission, plan, 20), warm=plan)
    assert again.success
    assert again.guess == "previous plan, carried with the moved frame"
    assert again.message.startswith("verified; the windowed re-plan before it: ")
    assert mission.robustness(again.trajectory, frames={"operator": aside}) \
        >= again.kappa - 1e-6


def test_a_window_whose_optimum_misses_kappa_is_solved_once_before_the_longer_one(
        mission, plan):
    # pose 100 of the closed-loop risk draw at level 1: from the plan for the level's mean
    # pose, the 6.1 s window's optimum verifies 0.19 < kappa and its kappa-floor round is
    # infeasible (IPOPT took 192 iterations to say so, twice); the 9.1 s window verifies
    tilt = rotation_matrix(0.07, 0.07, 0.09)
    problem = mission_problem(mission.compiled)
    mean = problem.solve(frames={"operator": FramePose(np.zeros(3), tilt)}, warm=plan)
    pose = FramePose(np.array([-0.217, 0.482, 0.0]), tilt)
    again = problem.solve(frames={"operator": pose}, warm=mean)
    assert again.success
    assert again.guess == "previous plan, carried with the moved frame, held after 9.1 s"
    assert again.solves == 2
    assert mission.robustness(again.trajectory, frames={"operator": pose}) \
        >= again.kappa - 1e-6


@pytest.mark.slow
def test_windowed_and_full_replans_reproduce_a_plan_from_scratch_for_the_pose(
        mission, plan):
    moved = _pose(0.25, -0.15, -12.0)
    scratch = plan_mission(mission.compiled.with_poses({"operator": moved}))
    windowed = mission_problem(mission.compiled).solve(frames={"operator": moved},
                                                       warm=plan)
    full = mission_problem(mission.compiled, FULL).solve(frames={"operator": moved},
                                                         warm=plan)
    assert scratch.success and windowed.success and full.success
    assert windowed.guess.endswith("held after 3.1 s")
    assert windowed.robustness == pytest.approx(scratch.robustness, abs=0.01)
    assert full.robustness == pytest.approx(scratch.robustness, abs=0.01)


def test_a_timed_pose_is_carried_from_its_final_pose_and_judges_the_prefix_where_it_was(
        mission, plan):
    nominal, moved = mission.compiled.poses["operator"], _pose(0.3, 0.0, 10.0)
    steps = mission.compiled.steps + 1
    timed = FramePose.moved_at(21, nominal, moved, steps)  # stepped aside at 2.1 s
    problem = mission_problem(mission.compiled)
    prefix = flown_prefix(mission, plan, 20)
    again = problem.solve(frames={"operator": timed}, prefix=prefix, warm=plan.trajectory,
                          warm_frames={"operator": nominal})
    assert again.success
    assert again.guess == "previous plan, carried with the moved frame, held after 5.1 s"
    assert again.frames["operator"][0] == pytest.approx(0.3)  # the pose it ends in
    assert mission.robustness(again.trajectory, frames={"operator": timed}) \
        == pytest.approx(again.robustness, abs=1e-12)
    # a timed pose that never moves is the constant pose
    still = FramePose.moved_at(0, nominal, moved, steps)
    constant = problem.solve(frames={"operator": moved}, prefix=prefix, warm=plan)
    repeated = problem.solve(frames={"operator": still}, prefix=prefix, warm=plan)
    assert repeated.robustness == pytest.approx(constant.robustness, abs=1e-9)


def test_a_timed_pose_of_the_wrong_length_is_a_planning_error(mission):
    moved = _pose(0.3, 0.0, 10.0)
    short = FramePose.moved_at(2, moved, moved, 5)
    with pytest.raises(PlanningError, match=r"frame 'operator' needs a FramePose of position "
                                            r"\(3,\) and rotation \(3, 3\), or one per "
                                            r"sample: \(171, 3\) and \(171, 3, 3\)"):
        mission_problem(mission.compiled).solve(frames={"operator": short})
