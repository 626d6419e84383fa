"""A mission re-plan in flight for timed frame poses: the planner's margin rows take a
numeric pose per sample, a re-plan for a timed pose that never moves is the re-plan for
that pose, and a flown prefix is judged against where the worker was while it was flown."""

from __future__ import annotations

import math
from dataclasses import replace

import casadi
import numpy as np
import pandas as pd
import pytest

from stlmission.compiler import ir
from stlmission.compiler.planning.multirotor_trajectory import table_states
from stlmission.compiler.planning.planner import pose_table
from stlmission.compiler.semantics.casadi_margins import predicate_components
from stlmission.compiler.semantics.geometry import FramePose, rotation_matrix
from stlmission.compiler.semantics.trajectory import prefix_robustness_bound
from stlmission.runtime.config import load_runtime_config
from stlmission.runtime.disturbances import load_disturbances
from stlmission.runtime.flight_events import Event
from stlmission.runtime.mission_replanner import MissionReplanner, final_poses
from stlmission.runtime.simulate import simulate
from tests.support.paths import SPECS

BOX = ir.Region("box", ir.Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0)), frame="f")
STILL = FramePose(np.zeros(3), np.eye(3))
SHIFTED = FramePose(np.array([2.0, 0.0, 0.0]), rotation_matrix(0.0, 0.0, np.pi / 2))


def test_margin_rows_follow_a_numeric_timed_pose():
    # the box centre (0.5, 0.5, 0.5) until k = 2; then the frame at (2, 0, 0) turned 90
    # deg: q = R^T (p - o) = (0.5, 1.5, 0.5), the y faces give 1 - 1.5 and 1.5 - 0
    moved = FramePose.moved_at(2, STILL, SHIFTED, 4)
    position = casadi.DM(np.tile([[0.5], [0.5], [0.5]], (1, 4)))
    rows = predicate_components(ir.InRegion(ir.SignalRef("position"), "box"),
                                {"position": position}, {"box": BOX}, {"f": moved}, 4)
    values = np.vstack([np.array(row).ravel() for row in rows])  # faces +x +y +z -x -y -z
    np.testing.assert_allclose(values[:, :2], 0.5)
    np.testing.assert_allclose(values[:, 2:].T, [[0.5, -0.5, 0.5, 0.5, 1.5, 0.5]] * 2)


def test_a_plan_for_a_timed_pose_records_the_pose_it_ends_in():
    moved = FramePose.moved_at(2, STILL, SHIFTED, 4)
    x, y, z, roll, pitch, yaw = pose_table({"f": moved})["f"]
    assert (x, y, z, roll, pitch) == pytest.approx((2.0, 0.0, 0.0, 0.0, 0.0))
    assert yaw == pytest.approx(np.pi / 2)
    assert final_poses({"f": moved})["f"].position.tolist() == [2.0, 0.0, 0.0]


def _moved(mission, dy: float, yaw: float) -> FramePose:
    nominal = mission.compiled.poses["operator"]
    return FramePose(np.asarray(nominal.position) + [0.0, dy, 0.0],
                     rotation_matrix(0.0, 0.0, yaw) @ np.asarray(nominal.rotation))


@pytest.mark.slow
def test_a_timed_pose_that_never_moves_replans_as_the_constant_pose(mission, planned):
    compiled = mission.compiled
    # converged, not stopped at the flight's iteration cap (where two runs may stop apart)
    config = load_runtime_config(overrides={"worker.planner_max_iter": "1000",
                                            "worker.planner_max_wall_time": "300"})
    replanner = MissionReplanner(compiled, config.worker)
    states, _ = table_states(compiled, planned)
    prefix = states[:, :21].T  # 2 s flown
    pose = _moved(mission, 0.3, 0.1)
    constant = replanner.solve({"operator": pose}, prefix, planned)
    timed = replanner.solve({"operator": FramePose.moved_at(0, pose, pose,
                                                            compiled.steps + 1)},
                            prefix, planned)
    assert constant.success and timed.success
    assert timed.robustness == pytest.approx(constant.robustness, abs=0.01)


@pytest.mark.slow
def test_the_flown_prefix_is_judged_where_the_worker_was(mission, planned):
    # the worker steps 0.4 m and turns -11 deg at 12.4 s, when the vehicle has been near
    # the old handover box for a while: scored against the new pose over the whole
    # horizon the flown prefix already fails; against the old pose before 12.5 s it does not
    compiled = mission.compiled
    kappa = compiled.plan.kappa
    prefix = planned.iloc[:130].reset_index(drop=True)
    new = _moved(mission, -0.4, -0.19)
    timed = FramePose.moved_at(125, compiled.poses["operator"], new, compiled.steps + 1)
    assert prefix_robustness_bound(compiled.with_poses({"operator": new}), prefix) < kappa
    assert prefix_robustness_bound(compiled.with_poses({"operator": timed}), prefix) >= kappa


@pytest.mark.slow
def test_worker_steps_aside_completes_on_the_cpu_budget_clock(mission, planned):
    # the re-plan takes seconds, not t_c = 0.4 s: it is adopted late, where the flight
    # can take it; on the CPU clock that does not depend on the machine's load
    steps_aside = load_disturbances(SPECS / "disturbances" / "worker_steps_aside.toml")
    config = load_runtime_config(overrides={"replanner.budget_clock": "cpu"})
    flight = simulate(mission.compiled, planned, steps_aside, 0, config)
    [replan] = [e for e in flight.events if e.kind == "mission"]
    assert replan.status == "adopted" and replan.robustness >= mission.compiled.plan.kappa
    assert replan.iterations > 0  # the planner's IPOPT iterations, not a placeholder
    assert replan.t_start >= replan.time + replan.cpu_time - 1e-9
    assert replan.t_start >= replan.t_junction
    summary = flight.summary
    assert summary["status"] == "completed" and summary["collisions"] == 0
    assert summary["mission_robustness"] >= mission.compiled.plan.kappa
    table = flight.events_table()
    assert {"cpu_time", "t_junction"} <= set(table.columns)
    assert isinstance(table, pd.DataFrame)


def test_a_replan_the_flown_prefix_rules_out_reports_no_robustness(mission, planned):
    # the worker steps 0.4 m and turns -11 deg once the vehicle has flown 13 s near the old
    # box: no continuation reaches kappa (the prefix bound, as above), so nothing is solved
    # and no re-plan's robustness exists: the carried old plan's re-simulation is not one
    compiled = mission.compiled
    replanner = MissionReplanner(compiled, load_runtime_config().worker)
    states, _ = table_states(compiled, planned)
    new = _moved(mission, -0.4, -0.19)
    result = replanner.solve({"operator": new}, states[:, :131].T, planned)
    assert not result.success and result.trajectory is None
    assert np.isnan(result.robustness)
    # the proof first, then what the carried old plan does (no re-plan's robustness)
    assert result.message.startswith("not solved: the start and the flown prefix bound the "
                                     "robustness by ")


def test_a_mission_event_without_a_solved_replan_says_so():
    event = Event(3, 2.0, "the worker moved", 0.0, 0.4, math.nan, math.nan, 0.0, 0,
                  "monitor only", False, False, "mission re-planning is off", 2.5, math.nan,
                  kind="mission", frame="operator", pose_x=0.0, pose_y=0.6, pose_z=0.0,
                  pose_yaw=0.35, robustness=math.nan)
    line = event.describe()
    assert "no re-plan solved" in line and "nan" not in line
    assert "robustness 0.250" in replace(event, robustness=0.25).describe()
