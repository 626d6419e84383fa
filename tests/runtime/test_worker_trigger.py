"""The third trigger, "the worker moved": thresholds, debouncing, the request the flight
makes (grid time, prefix) and what it does with the answer; and the mission robustness
every flight reports."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stlmission.compiler.planning.multirotor_trajectory import table_states
from stlmission.compiler.semantics.geometry import FramePose, rotation_matrix
from stlmission.compiler.semantics.trajectory import mission_robustness
from stlmission.runtime.config import load_runtime_config
from stlmission.runtime.disturbances import Disturbances, WorkerMove, load_disturbances
from stlmission.runtime.flight_events import blend_time, late_adoption
from stlmission.runtime.mission_replanner import MissionReplan
from stlmission.runtime.simulate import simulate
from stlmission.runtime.worker_trigger import WorkerTrigger, pose_difference
from tests.support.paths import SPECS

ORIGIN = FramePose(np.zeros(3), np.eye(3))


def _pose(x: float, y: float, yaw: float = 0.0) -> FramePose:
    return FramePose(np.array([x, y, 0.0]), rotation_matrix(0.0, 0.0, yaw))


def test_pose_difference_is_distance_and_rotation_angle():
    distance, angle = pose_difference(_pose(0.3, 0.4, 0.2), ORIGIN)
    assert distance == pytest.approx(0.5)
    assert angle == pytest.approx(0.2)


def test_trigger_fires_beyond_a_threshold_once_per_pose_change():
    config = load_runtime_config().worker  # 0.1 m, 0.0873 rad
    watch = WorkerTrigger({"operator": ORIGIN}, config, seed=0)
    assert watch.change({"operator": _pose(0.09, 0.0)}) is None
    assert watch.change({"operator": _pose(0.0, 0.0, 0.08)}) is None
    change = watch.change({"operator": _pose(0.0, 0.0, 0.1)})
    assert change is not None and change.angle == pytest.approx(0.1)
    moved = watch.change({"operator": _pose(0.6, 0.0)})
    assert moved.frame == "operator" and moved.distance == pytest.approx(0.6)
    watch.requested_for(moved, 3.0)
    # not adopted (a failed re-plan): the same place does not ask again, a new one does
    assert watch.change({"operator": _pose(0.65, 0.0)}) is None
    assert watch.change({"operator": _pose(0.8, 0.0)}) is not None
    watch.adopted(moved)
    assert watch.change({"operator": _pose(0.6, 0.05)}) is None


class StandIn:
    """A mission re-planner answering with the active plan itself (its samples 0..j set
    to the prefix): ``verified`` decides whether it reports success."""

    def __init__(self, verified: bool, seconds: float = 0.3):
        self.verified, self.seconds = verified, seconds
        self.requests: list[tuple[dict, np.ndarray, dict]] = []

    def solve(self, frames, prefix, warm, warm_poses=None):
        self.requests.append((dict(frames), prefix, dict(warm_poses or {})))
        if not self.verified:
            return MissionReplan(None, -0.4, False, "robustness -0.4 < kappa 0.2",
                                 self.seconds, self.seconds)
        return MissionReplan(warm, 0.3, True, "verified", self.seconds, self.seconds)


def test_a_worker_move_requests_one_mission_replan_from_the_grid(mission, reference):
    steps_aside = load_disturbances(SPECS / "disturbances" / "worker_steps_aside.toml")
    stand_in = StandIn(verified=True)
    flight = simulate(mission.compiled, reference, steps_aside, 0,
                      mission_replanner=stand_in)
    [event] = [e for e in flight.events if e.kind == "mission"]
    # the drift from 2.0 s to 2.5 s is complete at the 2.5 s check; t_c = 0.4 s: t0 = 2.9 s
    assert event.time == pytest.approx(2.5)
    assert event.t_start == pytest.approx(2.9)
    assert (event.pose_y, event.pose_yaw) == (pytest.approx(0.6), pytest.approx(0.35))
    assert event.status == "adopted" and event.success and event.robustness == 0.3
    [(frames, prefix, warm_poses)] = stand_in.requests
    assert prefix.shape == (30, 18)  # samples 0..29 of the 0.1 s grid, 18 states
    assert np.allclose(prefix[0, 0:3], reference[["p_x", "p_y", "p_z"]].iloc[0], atol=1e-6)
    # a timed pose: the nominal one on the samples before the 2.5 s check, the new after
    pose = frames["operator"]
    assert pose.timed and pose.length == mission.compiled.steps + 1
    assert np.allclose(pose.position[:25], 0.0)
    assert np.allclose(pose.position[25:], [0.0, 0.6, 0.0])
    assert np.allclose(pose.rotation[25:], rotation_matrix(0.0, 0.0, 0.35))
    assert np.allclose(warm_poses["operator"].position, 0.0)  # the plan's: nominal
    assert flight.summary["mission_replans"] == 1
    assert flight.summary["mission_replans_adopted"] == 1


def test_a_replan_that_does_not_verify_keeps_the_plan(mission, reference):
    far = Disturbances(workers=[WorkerMove("operator", 2.0, (5.0, 0.0, 0.0))],
                       sources=["test"])
    stand_in = StandIn(verified=False)
    flight = simulate(mission.compiled, reference, far, 0, mission_replanner=stand_in)
    [event] = [e for e in flight.events if e.kind == "mission"]
    assert not event.success and event.status == "not verified"
    assert event.fallback_reason == "robustness -0.4 < kappa 0.2"
    assert len(stand_in.requests) == 1  # not asked again at every later check
    assert np.allclose(flight.nominal.states[:, 0:3],
                       reference[["p_x", "p_y", "p_z"]].to_numpy())
    assert flight.summary["mission_replans_adopted"] == 0


def test_mission_robustness_of_an_undisturbed_flight_is_that_of_its_samples(mission,
                                                                          reference):
    flight = simulate(mission.compiled, reference, None, 0, replan=False)
    table = flight.table
    compiled = mission.compiled
    times = reference["t"].iloc[0] + compiled.step * np.arange(compiled.steps + 1)
    rows = [int(np.argmin(np.abs(table["t"].to_numpy() - t))) for t in times]
    sampled = table.iloc[rows].reset_index(drop=True)
    sampled["t"] = times
    expected = mission_robustness(compiled, sampled)
    assert flight.summary["mission_robustness"] == pytest.approx(expected, abs=1e-6)
    assert flight.summary["mission_satisfied"] == (expected > 0)
    assert math.isfinite(expected)


@pytest.mark.slow
def test_a_worker_five_metres_away_keeps_the_plan_and_records_why(mission, planned):
    far = Disturbances(workers=[WorkerMove("operator", 2.0, (5.0, 0.0, 0.0))],
                       sources=["test"])
    flight = simulate(mission.compiled, planned, far, 0)
    [event] = [e for e in flight.events if e.kind == "mission"]
    assert not event.success and event.status == "not verified" and event.fallback_reason
    assert np.allclose(flight.nominal.states[:, 0:3], planned[["p_x", "p_y", "p_z"]].to_numpy())
    assert flight.summary["mission_replans_adopted"] == 0


def test_timed_poses_hold_each_requested_pose_from_its_time():
    config = load_runtime_config().worker
    watch = WorkerTrigger({"operator": ORIGIN}, config, seed=0)
    first = watch.change({"operator": _pose(0.5, 0.0)})
    watch.requested_for(first, 3.0)
    times = np.arange(11.0)  # a 1 s grid, samples 0..10
    track = watch.timed_poses(times, 6.0, {"operator": _pose(0.5, 0.7, 0.3)})["operator"]
    assert track.timed and track.length == 11
    assert np.allclose(track.position[:3], 0.0)  # nominal before the first request
    assert np.allclose(track.position[3:6], [0.5, 0.0, 0.0])  # requested at 3 s
    assert np.allclose(track.position[6:], [0.5, 0.7, 0.0])  # observed now, at 6 s
    assert np.allclose(track.rotation[6:], rotation_matrix(0.0, 0.0, 0.3))
    assert np.allclose(track.rotation[:6], np.eye(3))


def _late_flight(mission, reference, seconds: float, cpu: float, clock: str):
    steps_aside = load_disturbances(SPECS / "disturbances" / "worker_steps_aside.toml")
    stand_in = StandIn(verified=True, seconds=seconds)
    config = load_runtime_config(overrides={"replanner.budget_clock": clock})
    flight = simulate(mission.compiled, reference, steps_aside, 0, config,
                      mission_replanner=CpuStandIn(stand_in, cpu))
    [event] = [e for e in flight.events if e.kind == "mission"]
    return event, flight


class CpuStandIn:
    """`StandIn` reporting ``cpu`` [s] of CPU time beside its wall-clock seconds."""

    def __init__(self, inner: StandIn, cpu: float):
        self.inner, self.cpu = inner, cpu

    def solve(self, frames, prefix, warm, warm_poses=None):
        result = self.inner.solve(frames, prefix, warm, warm_poses)
        return MissionReplan(result.trajectory, result.robustness, result.success,
                             result.message, result.solve_time, self.cpu)


def test_a_replan_within_t_c_on_the_budget_clock_is_adopted_at_its_junction(mission,
                                                                           reference):
    # 1.0 s of wall clock but 0.1 s of CPU: on the CPU clock it is ready before t0 = 2.9 s
    event, _ = _late_flight(mission, reference, seconds=1.0, cpu=0.1, clock="cpu")
    assert event.status == "adopted" and event.t_start == pytest.approx(2.9)


def test_a_replan_slower_than_t_c_is_judged_where_it_can_be_adopted(mission, reference):
    # ready at 2.5 + 1.0 s (wall): the first sample after is 3.5 s, not t0 = 2.9 s; the
    # stand-in plan (made for the old pose) blended in there misses the moved handover box
    event, flight = _late_flight(mission, reference, seconds=1.0, cpu=0.1, clock="wall")
    assert event.status == "too late" and not event.success
    assert event.t_start == pytest.approx(3.5)
    assert "adopted at t = 3.50 s" in event.fallback_reason
    assert event.robustness < 0.0
    assert f"it verifies at {event.robustness:.4f} < kappa 0.2" in event.fallback_reason
    assert flight.summary["mission_replans_adopted"] == 0
    assert np.allclose(flight.nominal.states[:, 0:3],
                       reference[["p_x", "p_y", "p_z"]].to_numpy())


def test_a_replan_ready_after_the_mission_ends_is_refused(mission, reference):
    event, _ = _late_flight(mission, reference, seconds=20.0, cpu=20.0, clock="wall")
    assert event.status == "too late"
    assert event.fallback_reason.startswith("the solve took 20.00 s (wall clock): ready at "
                                            "t = 22.50 s, after the mission's last sample")


def test_late_adoption_follows_the_flown_path_then_blends_into_the_replan(mission,
                                                                         reference):
    compiled = mission.compiled
    states, _ = table_states(compiled, reference)
    path = states[:, :41].T.copy()
    path[:, 1] += 0.3  # the vehicle 0.3 m off the re-plan at sample 40
    # 0.3 m to fade with K_p = 9 / s^2 within kappa / 2 = 0.1 m: sqrt(6 * 0.3 / 0.9) s
    assert blend_time(0.3, 9.0, 0.1) == pytest.approx(math.sqrt(2.0))
    assert blend_time(0.01, 9.0, 0.1) == 1.0  # never faster than the carried blend
    table = late_adoption(compiled, reference, path, 9.0)
    out, _ = table_states(compiled, table)
    assert np.allclose(out[:, :41], path.T)
    blend = round(math.sqrt(2.0) / compiled.step)
    assert np.allclose(out[:, 40 + blend:], states[:, 40 + blend:])
    offset = out[1, 40:40 + blend + 1] - states[1, 40:40 + blend + 1]
    assert offset[0] == pytest.approx(0.3) and offset[-1] == pytest.approx(0.0)
    assert np.all(np.diff(offset) <= 1e-12)  # decays monotonically, no jump
    # the reference's y velocity is the derivative of its blended y position
    velocity = out[7, 40:40 + blend + 1] - states[7, 40:40 + blend + 1]
    s = np.arange(blend + 1) / blend
    np.testing.assert_allclose(velocity, -0.3 * 6.0 * s * (1.0 - s) / (blend * compiled.step),
                               atol=1e-12)
    np.testing.assert_allclose(velocity[1:-1], np.gradient(offset, compiled.step)[1:-1],
                               atol=0.01)
