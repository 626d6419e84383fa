"""A mission re-plan in flight after earlier ones: the flown samples are judged where the
runtime saw the worker, a request made while an earlier one computes waits for it, an
adopted re-plan is in force (and ends a fallback) only from its adoption, the event carries
the planner's iterations, and a blended late adoption has velocities consistent with its
positions."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from stlmission.compiler.planning.multirotor_trajectory import table_states
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.runtime.config import load_runtime_config
from stlmission.runtime.disturbances import Disturbances, WorkerMove
from stlmission.runtime.flight_events import blend_time, late_adoption
from stlmission.runtime.flight_loop import Progress
from stlmission.runtime.mission_replanner import MissionReplan
from stlmission.runtime.reference import Reference, Segment, Trajectory, hold_trajectory
from stlmission.runtime.simulate import simulate
from stlmission.runtime.worker_trigger import WorkerTrigger

ORIGIN = FramePose(np.zeros(3), np.eye(3))
CPU = {"replanner.budget_clock": "cpu"}


def _at(x: float, y: float = 0.0) -> FramePose:
    return FramePose(np.array([x, y, 0.0]), np.eye(3))


class Recorder:
    """A mission re-planner answering with the plan it is warm-started from (verified or
    not), reporting ``cpu`` [s] of CPU time and ``iterations``; it records each request's
    frames and warm table."""

    def __init__(self, verified: bool, cpu: float, iterations: int = 0):
        self.verified, self.cpu, self.iterations = verified, cpu, iterations
        self.requests: list[tuple[dict, object]] = []

    def solve(self, frames, prefix, warm, warm_poses=None):
        self.requests.append((dict(frames), warm))
        counted = {"iterations": self.iterations} if self.iterations else {}
        if not self.verified:
            return MissionReplan(None, -0.4, False, "robustness -0.4 < kappa 0.2", self.cpu,
                                 self.cpu, **counted)
        return MissionReplan(warm, 0.3, True, "verified", self.cpu, self.cpu, **counted)


def test_a_return_to_the_planned_pose_is_believed_from_the_check_that_saw_it():
    watch = WorkerTrigger({"operator": ORIGIN}, load_runtime_config().worker, seed=0)
    away = watch.change({"operator": _at(5.0)})
    watch.requested_for(away, 2.5)  # refused: no plan serves 5 m away
    back = {"operator": _at(0.02)}
    assert watch.change(back) is None  # within the thresholds of the planned pose
    watch.seen(back, 3.0)
    watch.seen({"operator": _at(0.05)}, 3.5)  # within the thresholds of the belief
    aside = watch.change({"operator": _at(0.0, 0.4)})
    times = np.round(np.arange(0.0, 8.05, 0.1), 9)
    x = watch.timed_poses(times, 6.0, aside.observed)["operator"].position
    np.testing.assert_allclose(x[:25, 0], 0.0)
    np.testing.assert_allclose(x[25:30, 0], 5.0)  # 2.5-2.9 s: the refused request's pose
    np.testing.assert_allclose(x[30:60], np.tile([0.02, 0.0, 0.0], (30, 1)))  # as seen
    np.testing.assert_allclose(x[60:], np.tile([0.0, 0.4, 0.0], (21, 1)))


def test_a_replan_after_a_refused_request_judges_the_flown_path_where_the_worker_was(
        mission, reference):
    # 5 m away at 1.9 s (refused), back at 2.9 s, 0.4 m aside at 5.9 s: the second
    # request's timed pose has the worker back at the origin from the 3.0 s check on
    away_and_back = Disturbances(workers=[
        WorkerMove("operator", 1.9, (5.0, 0.0, 0.0)),
        WorkerMove("operator", 2.9, (-5.0, 0.0, 0.0)),
        WorkerMove("operator", 5.9, (0.0, 0.4, 0.0))], sources=["test"])
    recorder = Recorder(verified=False, cpu=0.3)
    flight = simulate(mission.compiled, reference, away_and_back, 0,
                      load_runtime_config(overrides=CPU), mission_replanner=recorder)
    times = [e.time for e in flight.events if e.kind == "mission"]
    assert times == [pytest.approx(2.0), pytest.approx(6.0)]
    x = recorder.requests[1][0]["operator"].position
    np.testing.assert_allclose(x[20:30, 0], 5.0)
    np.testing.assert_allclose(x[30:60], 0.0, atol=1e-9)
    np.testing.assert_allclose(x[60:], np.tile([0.0, 0.4, 0.0], (x.shape[0] - 60, 1)))


def _two_steps(mission, reference, cpu: float, iterations: int = 0):
    # 0.15 m aside at 0.9 s, 0.15 m further at 1.4 s: requests at the 1.0 s and 1.5 s checks
    steps = Disturbances(workers=[WorkerMove("operator", 0.9, (0.0, 0.15, 0.0)),
                                  WorkerMove("operator", 1.4, (0.0, 0.15, 0.0))],
                         sources=["test"])
    recorder = Recorder(verified=True, cpu=cpu, iterations=iterations)
    flight = simulate(mission.compiled, reference, steps, 0,
                      load_runtime_config(overrides=CPU), mission_replanner=recorder)
    return [e for e in flight.events if e.kind == "mission"], flight, recorder


def test_a_request_made_while_a_replan_computes_waits_for_it(mission, planned):
    (first, second), flight, recorder = _two_steps(mission, planned, cpu=0.7)
    assert (first.time, second.time) == (pytest.approx(1.0), pytest.approx(1.5))
    assert first.status == second.status == "adopted"
    # the first is ready at 1.7 s; the second's solve starts then: ready at 2.4 s
    first_ready = first.time + first.cpu_time
    assert first.t_start == pytest.approx(1.7)
    assert second.t_start == pytest.approx(first_ready + second.cpu_time)
    assert "queued" not in second.fallback_reason
    # it starts once the first is known: warm from the first's (adopted) plan
    assert recorder.requests[1][1] is flight.mission_plans[first.index]


def test_a_mission_replan_event_carries_the_planners_iterations(mission, planned):
    events, flight, _ = _two_steps(mission, planned, cpu=0.3, iterations=17)
    assert [e.iterations for e in events] == [17, 17]
    assert flight.events_table().query("kind == 'mission'")["iterations"].tolist() == [17, 17]


def test_a_queued_replan_too_late_to_fly_says_it_waited(mission, planned):
    (first, second), _, _ = _two_steps(mission, planned, cpu=7.0)
    assert first.status == "adopted" and first.t_start == pytest.approx(8.0)
    # queued until 8.0 s, ready at 15.0 s
    assert second.status == "adopted" and second.t_start == pytest.approx(15.0)
    assert first.fallback_reason == second.fallback_reason == ""
    (_, second), _, _ = _two_steps(mission, planned, cpu=8.0)
    # queued until 9.0 s, ready at 17.0 s: the mission's last sample
    assert second.status == "too late"
    assert second.fallback_reason.startswith(
        "the solve took 8.00 s (cpu clock, queued until t = 9.00 s): ready at t = 17.00 s")


def test_a_replan_ready_before_the_last_sample_it_could_only_take_over_at(mission,
                                                                        reference):
    compiled = mission.compiled
    last = float(reference["t"].iloc[0]) + compiled.steps * compiled.step
    one_step = Disturbances(workers=[WorkerMove("operator", 2.0, (0.0, 0.6, 0.0))],
                            sources=["test"])
    ready = last - 0.05
    recorder = Recorder(verified=True, cpu=ready - 2.5)  # requested at the 2.5 s check
    flight = simulate(compiled, reference, one_step, 0, load_runtime_config(overrides=CPU),
                      mission_replanner=recorder)
    [event] = [e for e in flight.events if e.kind == "mission"]
    assert event.status == "too late" and not event.success
    assert event.fallback_reason.endswith(
        f"ready at t = {ready:.2f} s, it could take over only at the mission's last sample "
        f"(t = {last:.2f} s), leaving nothing of it to fly")


def test_an_adopted_replan_is_in_force_and_ends_the_fallback_only_at_its_adoption(
        mission, reference):
    from stlmission.runtime.flight_loop import PendingReplan, _adopt_due

    compiled = mission.compiled
    vehicle = compiled.vehicle
    plan = Trajectory.from_table(reference, vehicle.n_rotors)
    ref = Reference(plan)
    ref.add(Segment(2.9, math.inf, hold_trajectory(vehicle, np.zeros(3), 0.0, 2.9),
                    "fallback", 0))
    watch = WorkerTrigger({"operator": ORIGIN}, load_runtime_config().worker, seed=0)
    change = watch.change({"operator": _at(0.0, 0.6)})
    ref.switch_nominal(plan, 4.0)  # the re-plan requested at 2.5 s, adopted at 4.0 s
    table = reference.copy()
    progress = Progress(np.zeros(3), reference, in_fallback=True,
                        pending=[PendingReplan(table, change, dict(change.observed), 4.0)])
    parts = SimpleNamespace(watch=watch, reference=ref)
    _adopt_due(parts, progress, 3.5)
    assert progress.in_fallback and progress.pending  # the hold goes on: retry it
    assert progress.active_plan is reference and watch.planned["operator"] is ORIGIN
    _adopt_due(parts, progress, 4.0)
    assert not progress.in_fallback and not progress.pending
    assert progress.active_plan is table
    np.testing.assert_allclose(watch.planned["operator"].position, [0.0, 0.6, 0.0])
    # a fallback spliced in after the switch still holds at the adoption: not cleared
    ref.switch_nominal(plan, 6.0)
    ref.add(Segment(5.4, math.inf, hold_trajectory(vehicle, np.zeros(3), 0.0, 5.4),
                    "fallback", 1))
    progress.in_fallback = True
    progress.pending.append(PendingReplan(table, change, dict(change.observed), 6.0))
    _adopt_due(parts, progress, 6.0)
    assert progress.in_fallback and not progress.pending


def test_a_late_blend_has_velocities_and_rotor_force_rates_of_its_positions(mission,
                                                                          reference):
    compiled = mission.compiled
    layout = compiled.vehicle.layout
    step, a = compiled.step, 40
    states, _ = table_states(compiled, reference)
    path = states[:, : a + 1].T.copy()
    path[:, 1] += 0.2  # 0.2 m and 0.3 m/s off the re-plan in y, rotor forces 0.5 N off
    path[:, 7] += 0.3
    path[:, layout.rotor_forces] += 0.5
    # the blend's peak acceleration 6 gap / T^2 + 4 dv / T within K_p * kappa / 2
    seconds = blend_time(0.2, 9.0, 0.1, velocity_gap=0.3)
    assert 0.9 * seconds ** 2 - 1.2 * seconds - 1.2 == pytest.approx(0.0, abs=1e-12)
    assert blend_time(0.3, 9.0, 0.1) == pytest.approx(math.sqrt(2.0))  # as without dv
    blend = round(seconds / step)
    out, inputs = table_states(compiled, late_adoption(compiled, reference, path, 9.0))
    assert np.allclose(out[:, : a + 1], path.T)
    assert np.allclose(out[:, a + blend:], states[:, a + blend:])  # faded out

    def slope_gap(x: np.ndarray) -> np.ndarray:
        """|dp/dt - mean v| [m/s] per step (trapezoid), as the planner integrates."""
        p, v = x[layout.position], x[layout.velocity]
        return np.abs(np.diff(p, axis=1) / step - 0.5 * (v[:, 1:] + v[:, :-1])).max(axis=0)

    window = slice(a, a + blend)
    assert slope_gap(out)[window].max() <= slope_gap(states)[window].max() + 0.005
    def drift(x: np.ndarray) -> np.ndarray:
        """[m] the velocities integrated over the blend less the positions' change."""
        v = x[layout.velocity, a: a + blend + 1]
        return (x[layout.position, a] + step * 0.5 * (v[:, 1:] + v[:, :-1]).sum(axis=1)
                - x[layout.position, a + blend])

    # integrating the velocities over the blend lands on the positions as in the re-plan
    assert np.linalg.norm(drift(out) - drift(states)) < 0.002
    np.testing.assert_allclose(inputs[layout.rotor_force_rates],
                               np.diff(out[layout.rotor_forces], axis=1) / step, atol=1e-9)


def test_a_replan_adopted_after_the_flight_diverged_was_not_flown(mission, reference):
    """Adopted at a sample after the flight diverged, a re-plan was never flown: its event
    says so, and it is no mission plan of the flight (nor counted as adopted)."""
    from stlmission.runtime.disturbances import Gust

    weight = mission.compiled.vehicle.mass * mission.compiled.vehicle.gravity
    moved_then_thrown = Disturbances(
        workers=[WorkerMove("operator", 1.9, (0.0, 0.4, 0.0))],
        gusts=[Gust((0.0, 0.0, 9.0 * weight), 2.0, 5.0)], sources=["test"])
    flight = simulate(mission.compiled, reference, moved_then_thrown, 0,
                      load_runtime_config(overrides=CPU),
                      mission_replanner=Recorder(verified=True, cpu=0.1))
    assert flight.summary["status"] == "diverged"
    (replan,) = [e for e in flight.events if e.kind == "mission"]
    assert replan.t_start > flight.summary["diverged_at"]
    assert (replan.status, replan.success) == ("not flown", False)
    assert replan.fallback_reason == (f"adopted from t = {replan.t_start:.2f} s, but the "
                                      f"flight ended at t = "
                                      f"{flight.summary['diverged_at']:.2f} s")
    assert flight.mission_plans == {}
    assert flight.summary["mission_replans_adopted"] == 0
