"""The third trigger, "the worker moved": thresholds, debouncing, the request the flight
makes (grid time, prefix) and what it does with the answer; and the mission robustness
every flight reports."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stlmission.compiler.semantics.geometry import FramePose, rotation_matrix
from stlmission.compiler.semantics.trajectory import mission_robustness
from stlmission.runtime.config import load_runtime_config
from stlmission.runtime.disturbances import Disturbances, WorkerMove, load_disturbances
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
    watch.requested_for(moved)
    # not adopted (a failed re-plan): the same place does not ask again, a new one does
    assert watch.change({"operator": _pose(0.65, 0.0)}) is None
    assert watch.change({"operator": _pose(0.8, 0.0)}) is not None
    watch.adopted(moved)
    assert watch.change({"operator": _pose(0.6, 0.05)}) is None


class StandIn:
    """A mission re-planner answering with the active plan itself (its samples 0..j set
    to the prefix): ``verified`` decides whether it reports success."""

    def __init__(self, verified: bool):
        self.verified = verified
        self.requests: list[tuple[dict, np.ndarray]] = []

    def solve(self, frames, prefix, warm):
        self.requests.append((dict(frames), prefix))
        if not self.verified:
            return MissionReplan(None, -0.4, False, "robustness -0.4 < kappa 0.2", 0.5)
        return MissionReplan(warm, 0.3, True, "verified", 0.5)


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
    [(frames, prefix)] = stand_in.requests
    assert prefix.shape == (30, 18)  # samples 0..29 of the 0.1 s grid, 18 states
    assert np.allclose(prefix[0, 0:3], reference[["p_x", "p_y", "p_z"]].iloc[0], atol=1e-6)
    assert np.allclose(frames["operator"].position, [0.0, 0.6, 0.0])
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


@pytest.fixture(scope="module")
def planned(mission):
    pytest.importorskip("stlmission.compiler.planning.replan")
    plan = mission.plan()
    assert plan.success
    return plan.trajectory


@pytest.mark.slow
def test_worker_steps_aside_completes_at_the_new_place(mission, planned):
    steps_aside = load_disturbances(SPECS / "disturbances" / "worker_steps_aside.toml")
    flight = simulate(mission.compiled, planned, steps_aside, 0)
    replans = [e for e in flight.events if e.kind == "mission"]
    assert [e.status for e in replans] == ["adopted"]
    assert replans[0].robustness >= mission.compiled.plan.kappa
    summary = flight.summary
    assert summary["status"] == "completed"
    assert summary["mission_robustness"] >= mission.compiled.plan.kappa
    assert summary["mission_satisfied"] and summary["collisions"] == 0


@pytest.mark.slow
def test_a_worker_five_metres_away_keeps_the_plan_and_records_why(mission, planned):
    far = Disturbances(workers=[WorkerMove("operator", 2.0, (5.0, 0.0, 0.0))],
                       sources=["test"])
    flight = simulate(mission.compiled, planned, far, 0)
    [event] = [e for e in flight.events if e.kind == "mission"]
    assert not event.success and event.status == "not verified" and event.fallback_reason
    assert np.allclose(flight.nominal.states[:, 0:3], planned[["p_x", "p_y", "p_z"]].to_numpy())
    assert flight.summary["mission_replans_adopted"] == 0
