"""The point-mass MILP from a fixed prefix (a re-plan's past), and the bound that says a
prefix alone already violates the spec."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stlmission.compiler.language.errors import PlanningError
from stlmission.compiler.language.frontend import compile_file
from stlmission.compiler.planning.kinematic_milp import linear_vehicle_guess
from stlmission.compiler.planning.milp import (
    ACCELERATION_FRACTION,
    VELOCITY_CAP,
    coarse_factor,
    coarse_milp_guess,
    milp_point_mass_guess,
    thrust_acceleration_margin,
)
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.compiler.semantics.trajectory import (
    mission_robustness,
    prefix_robustness_bound,
)
from stlmission.compiler.vehicles.dynamics import initial_state

SPECS = Path(__file__).resolve().parents[2] / "specs"
MILP_GAP = 0.02  # the point-mass MILP's relative gap
# [s] HiGHS's time limit is wall clock, so the planner's 4 s stopped a MILP short of
# "optimal" on a loaded machine; these tests are about the MILP's result, so the limit
# only ends a hang
TIME_LIMIT = 600.0


@pytest.fixture(scope="module")
def reach_avoid():
    mission = compile_file(SPECS / "examples" / "reach_avoid.stl")
    return mission, initial_state(mission, mission.vehicle)


@pytest.fixture(scope="module")
def handover():
    mission = compile_file(SPECS / "handover.stl")
    x0 = initial_state(mission, mission.vehicle)
    return mission, x0, coarse_milp_guess(mission, mission.vehicle, x0, TIME_LIMIT)


def moved_operator(mission, offset):
    nominal = mission.poses["operator"]
    return replace(mission, poses={
        **mission.poses, "operator": FramePose(nominal.position + np.asarray(offset),
                                               nominal.rotation)})


def point_mass_prefix(x0, accelerations, step, block):
    """Positions and velocities (3, j+1) of the point mass from x0 at rest under
    accelerations (3, j / block) [m/s^2] each held for ``block`` steps of ``step`` [s]."""
    p, v = [np.asarray(x0[0:3], float)], [np.zeros(3)]
    for a in np.repeat(accelerations, block, axis=1).T:
        p.append(p[-1] + step * v[-1] + step**2 / 2 * a)
        v.append(v[-1] + step * a)
    return np.array(p).T, np.array(v).T


# -- the fixed samples ---------------------------------------------------------------------
@pytest.mark.parametrize("j", [0, 7, 20])
def test_the_fixed_samples_come_back_exactly(reach_avoid, j):
    # j = 7 is not a multiple of the coarse factor 5: the MILP fixes coarse samples 0, 5
    mission, x0 = reach_avoid
    rng = np.random.default_rng(j)
    positions = x0[0:3, None] + np.cumsum(rng.uniform(-0.02, 0.02, (3, j + 1)), axis=1)
    velocities = rng.uniform(-0.3, 0.3, (3, j + 1))
    guess = coarse_milp_guess(mission, mission.vehicle, x0, TIME_LIMIT,
                              prefix=(positions, velocities))
    assert guess.milp_status == "optimal"
    np.testing.assert_array_equal(guess.states[0:3, : j + 1], positions)
    np.testing.assert_array_equal(guess.states[6:9, : j + 1], velocities)


def test_a_prefix_of_the_wrong_shape_is_a_planning_error(reach_avoid):
    mission, x0 = reach_avoid
    with pytest.raises(PlanningError, match=r"shape \(3, j\+1\) each; got \(3, 4\) and "
                                            r"\(3, 3\)"):
        coarse_milp_guess(mission, mission.vehicle, x0, TIME_LIMIT,
                          prefix=(np.zeros((3, 4)), np.zeros((3, 3))))
    with pytest.raises(PlanningError, match="a MILP prefix of 102 samples on a grid of 101"):
        coarse_milp_guess(mission, mission.vehicle, x0, TIME_LIMIT,
                          prefix=(np.zeros((3, 102)), np.zeros((3, 102))))


@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(blocks=st.integers(1, 4), seed=st.integers(0, 2**16))
def test_a_prefix_never_raises_the_milp_margin(reach_avoid, blocks, seed):
    # a prefix the point mass can fly on the coarse clock: its continuations are some of
    # the unconstrained MILP's trajectories, so its best margin is no larger (up to the
    # MILP's gap and its tiny acceleration penalty)
    mission, x0 = reach_avoid
    a_max = ACCELERATION_FRACTION * thrust_acceleration_margin(mission.vehicle)
    factor = coarse_factor(mission)
    accelerations = np.random.default_rng(seed).uniform(-a_max, a_max, (3, blocks))
    positions, velocities = point_mass_prefix(x0, accelerations, mission.step, factor)
    velocities = np.clip(velocities, -VELOCITY_CAP, VELOCITY_CAP)
    free = coarse_milp_guess(mission, mission.vehicle, x0, TIME_LIMIT)
    fixed = coarse_milp_guess(mission, mission.vehicle, x0, TIME_LIMIT,
                              prefix=(positions, velocities))
    assert free.milp_status == "optimal"
    penalty = 1e-3 * 3 * a_max
    assert fixed.milp_margin <= free.milp_margin + MILP_GAP * abs(free.milp_margin) + penalty


# -- a re-plan in moved poses --------------------------------------------------------------
def test_the_handover_with_the_worker_moved_re_plans_from_a_2_s_prefix(handover):
    mission, x0, nominal = handover
    j = round(2.0 / mission.step)
    prefix = (nominal.states[0:3, : j + 1], nominal.states[6:9, : j + 1])
    moved = moved_operator(mission, (0.0, 0.3, 0.0))
    guess = coarse_milp_guess(moved, mission.vehicle, x0, TIME_LIMIT, prefix=prefix)
    assert guess.milp_status == "optimal" and guess.milp_margin > 0
    np.testing.assert_array_equal(guess.states[0:3, : j + 1], prefix[0])


def test_the_milp_reads_the_replaced_poses(handover):
    # the worker moved so that the start lies 0.7 m inside `behind` (see below), which the
    # spec avoids from k = 0: the best margin of any trajectory is -0.7, and HiGHS proves it
    mission, x0, _ = handover
    moved = moved_operator(mission, (-1.4, 0.0, 0.0))
    guess = coarse_milp_guess(moved, mission.vehicle, x0, TIME_LIMIT)
    assert guess.milp_status == "optimal"
    assert guess.milp_margin == pytest.approx(-0.7, abs=MILP_GAP * 0.7)


# -- the prefix alone violates -------------------------------------------------------------
@pytest.fixture(scope="module")
def handover_table():
    return pd.read_csv(SPECS / "examples" / "handover_trajectory.csv")


def test_a_start_inside_behind_the_worker_violates_for_every_continuation(handover,
                                                                          handover_table):
    mission = handover[0]
    start = handover_table.iloc[:1]
    assert tuple(start[["p_x", "p_y", "p_z"]].iloc[0]) == (-1.8, 0.0, 1.0)
    # behind spans x in [-1.1, 0.3] in the operator's frame: at (-1.4, 0, 0) the start is
    # at x = -0.4, 0.7 m from the nearest face along x and 0.8 along y: 'outside behind'
    # is -0.7 at k = 0, and always[0, T_N] needs it there
    aside = FramePose(np.array([-1.4, 0.0, 0.0]), np.eye(3))
    assert prefix_robustness_bound(mission, start, frames={"operator": aside}) \
        == pytest.approx(-0.7)
    assert prefix_robustness_bound(mission, start) > 0


def test_the_bound_of_a_whole_trajectory_is_its_robustness(handover, handover_table):
    mission = handover[0]
    assert prefix_robustness_bound(mission, handover_table) \
        == pytest.approx(mission_robustness(mission, handover_table))


@settings(max_examples=20, deadline=None)
@given(j=st.integers(0, 170), seed=st.integers(0, 2**16))
def test_no_continuation_beats_the_prefix_bound(handover, handover_table, j, seed):
    mission = handover[0]
    rng = np.random.default_rng(seed)
    continued = handover_table.copy()
    later = continued.index > j
    for column in ("p_x", "p_y", "p_z", "v_x", "v_y", "yaw"):
        continued.loc[later, column] += rng.normal(0.0, 0.3, later.sum())
    bound = prefix_robustness_bound(mission, handover_table.iloc[: j + 1])
    assert mission_robustness(mission, continued) <= bound


# -- a timed pose in the MILP --------------------------------------------------------------
def timed_operator(mission, k, before, after):
    return replace(mission, poses={**mission.poses, "operator": FramePose.moved_at(
        k, before, after, mission.steps + 1)})


def test_a_timed_pose_that_never_moves_is_the_pose(handover):
    mission, x0, nominal = handover
    pose = mission.poses["operator"]
    still = timed_operator(mission, 50, pose, pose)
    guess = coarse_milp_guess(still, mission.vehicle, x0, TIME_LIMIT)
    assert guess.milp_margin == pytest.approx(nominal.milp_margin, abs=1e-9)
    np.testing.assert_allclose(guess.states, nominal.states, atol=1e-9)


def test_the_milp_follows_a_timed_pose(handover, handover_table):
    # the start is inside `behind` only while the worker stands at (-1.4, 0, 0), i.e. at
    # k = 0 alone: the best margin is still -0.7, the value of the prefix bound
    mission, x0, _ = handover
    aside = FramePose(np.array([-1.4, 0.0, 0.0]), np.eye(3))
    moved = timed_operator(mission, 1, aside, mission.poses["operator"])
    guess = coarse_milp_guess(moved, mission.vehicle, x0, TIME_LIMIT)
    assert guess.milp_status == "optimal"
    assert guess.milp_margin == pytest.approx(-0.7, abs=MILP_GAP * 0.7)
    assert prefix_robustness_bound(moved, handover_table.iloc[:1]) == pytest.approx(-0.7)


def test_the_handover_re_plans_for_the_worker_who_moved_at_2_s(handover):
    mission, x0, nominal = handover
    j = round(2.0 / mission.step)
    pose = mission.poses["operator"]
    aside = FramePose(pose.position + np.array([0.0, 0.3, 0.0]), pose.rotation)
    moved = timed_operator(mission, j, pose, aside)
    prefix = (nominal.states[0:3, : j + 1], nominal.states[6:9, : j + 1])
    guess = coarse_milp_guess(moved, mission.vehicle, x0, TIME_LIMIT, prefix=prefix)
    assert guess.milp_status == "optimal" and guess.milp_margin > 0


def test_a_timed_pose_of_another_length_is_a_planning_error(handover):
    mission, x0, _ = handover
    pose = mission.poses["operator"]
    short = replace(mission, poses={**mission.poses,
                                    "operator": FramePose.moved_at(3, pose, pose, 10)})
    for guess in (milp_point_mass_guess, coarse_milp_guess):
        with pytest.raises(PlanningError, match="frame 'operator' has a timed pose of 10 "
                                                "samples; the MILP plans 171"):
            guess(short, mission.vehicle, x0, TIME_LIMIT)


# -- a linear vehicle's exact MILP from a prefix -------------------------------------------
def test_the_exact_milp_from_its_own_optimal_prefix_keeps_the_proven_optimum():
    # stlpy's reach-avoid: the goal is 1 m wide, the proven optimum 0.5; from the first
    # samples of an optimal trajectory the optimum is still 0.5, after 6 s at rest at the
    # start it is lower, and both are proven
    mission = compile_file(SPECS / "benchmarks" / "reach_avoid.stl")
    vehicle = mission.vehicle
    x0 = vehicle.start_state(mission.start.position, mission.start.rpy[2])
    free = linear_vehicle_guess(mission, vehicle, x0, mission.step, mission.steps, TIME_LIMIT)
    assert free.global_optimum and free.milp_margin == pytest.approx(0.5, abs=1e-4)
    own = linear_vehicle_guess(mission, vehicle, x0, mission.step, mission.steps, TIME_LIMIT,
                               prefix=free.states[:, :4])
    assert own.global_optimum and own.milp_margin == pytest.approx(0.5, abs=1e-4)
    np.testing.assert_array_equal(own.states[:, :4], free.states[:, :4])
    rest = vehicle.rollout(x0, np.zeros((vehicle.nu, 6)), mission.step)
    late = linear_vehicle_guess(mission, vehicle, x0, mission.step, mission.steps, TIME_LIMIT,
                                prefix=rest)
    assert late.global_optimum and late.milp_margin < 0.5 - 1e-3
    np.testing.assert_array_equal(late.states[:, :7], rest)
    with pytest.raises(PlanningError, match=r"shape \(2, 3\); expected \(4, j\+1\)"):
        linear_vehicle_guess(mission, vehicle, x0, mission.step, mission.steps,
                             prefix=np.zeros((2, 3)))
