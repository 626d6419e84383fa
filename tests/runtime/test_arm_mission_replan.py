"""A mission re-plan in the flight of an articulated vehicle (`arm_track.ArmTrack`): the
worker steps aside, the arm mission (specs/handover_arm.stl) is re-planned from the flown
prefix, joints included, and both references, the base's and the arm's, switch to it; the
arm's late adoption (`flight_events.late_adoption`) keeps its joint rows consistent."""

from __future__ import annotations

import numpy as np
import pytest

from stlmission.compiler.planning.multirotor_trajectory import table_states
from stlmission.experiments.figures.flight import draw_flight
from stlmission.experiments.figures.frame_paths import frame_paths
from stlmission.runtime.config import load_runtime_config
from stlmission.runtime.disturbances import Disturbances, WorkerMove
from stlmission.runtime.flight_events import late_adoption
from stlmission.runtime.joint_reference import JointReference
from stlmission.runtime.mission_replanner import MissionReplanner
from stlmission.runtime.simulate import Flight, simulate
from tests.support.replan_handover import mission_and_plan

mission, plan = mission_and_plan("specs/handover_arm.stl")

# the worker steps 0.2 m to their right at t = 0.5 s; the move is seen at the check at
# t = 1 s and the re-plan joins the flight at t_l + t_c = 4 s (`[worker] t_c` on the CPU
# clock, with room for a slower machine: the re-plan takes about 1 s)
STEP_ASIDE = Disturbances(workers=[WorkerMove("operator", 0.5, (0.0, -0.2, 0.0), 0.0, 0.5)],
                          sources=["the worker steps 0.2 m to their right"])
T_C = 3.0
JUNCTION = 4.0


class RecordingReplanner(MissionReplanner):
    """The real mission re-planner, keeping the prefix of each request."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.prefixes: list[np.ndarray] = []

    def solve(self, frames, prefix, warm, warm_poses=None):
        self.prefixes.append(np.array(prefix))
        return super().solve(frames, prefix, warm, warm_poses)


def _config():
    return load_runtime_config().replace(worker={"t_c": T_C},
                                         replanner={"budget_clock": "cpu"})


@pytest.fixture(scope="module")
def replanner(mission) -> RecordingReplanner:
    return RecordingReplanner(mission.compiled, _config().worker)


@pytest.fixture(scope="module")
def replanned(mission, plan, replanner) -> Flight:
    return simulate(mission.compiled, plan.trajectory, STEP_ASIDE, 0, _config(),
                    mission_replanner=replanner)


@pytest.fixture(scope="module")
def flown_on(mission, plan) -> Flight:
    return simulate(mission.compiled, plan.trajectory, STEP_ASIDE, 0, _config(), replan=False)


def test_the_arm_mission_is_replanned_and_adopted_at_its_junction(replanned, mission):
    [move] = [e for e in replanned.events if e.kind == "mission"]
    assert move.status == "adopted"
    assert move.t_start == pytest.approx(JUNCTION)
    assert move.robustness >= mission.compiled.plan.kappa
    assert replanned.summary["mission_replans_adopted"] == 1


def _flown_states(flight: Flight, times: np.ndarray) -> np.ndarray:
    """The flight table's states in the planner's layout (p, eta, v, omega, q, q_dot, xi)
    at ``times`` [s], interpolated."""
    table = flight.table
    columns = ["p_x", "p_y", "p_z", "roll", "pitch", "yaw", "v_x", "v_y", "v_z", "omega_x",
               "omega_y", "omega_z", "q_shoulder", "q_elbow", "qd_shoulder", "qd_elbow",
               *(f"xi_{i}" for i in range(1, 7))]
    return np.column_stack([np.interp(times, table["t"], table[c]) for c in columns])


def test_the_prefix_is_the_flown_arm_then_the_prediction_of_its_flight(
        replanned, replanner, mission):
    [prefix] = replanner.prefixes
    step = mission.compiled.step
    assert prefix.shape == (round(JUNCTION / step) + 1, 22)
    times = step * np.arange(prefix.shape[0])
    flown = _flown_states(replanned, times)
    seen = times <= 1.0 + 1e-9  # the move is seen at the check at t_l = 1 s
    assert np.allclose(prefix[seen], flown[seen], atol=1e-12)
    # nothing but the worker moved: the copies of the plant and controller flew what the
    # vehicle then flew, joints included, but for the observer's force estimate they hold
    # (up to the sample before the junction: from there the reference runs to the
    # re-plan's); rotor forces [N] aside, within 5 mm, 5 mrad, 5 mm/s and 5 mrad/s
    predicted = ~seen & (times <= JUNCTION - step + 1e-9)
    assert np.abs(prefix[predicted] - flown[predicted])[:, :16].max() < 5e-3
    assert np.abs(prefix[predicted] - flown[predicted])[:, 16:].max() < 5e-2


def test_the_replan_meets_kappa_against_the_moved_worker_where_the_plan_does_not(
        replanned, flown_on, mission):
    kappa = mission.compiled.plan.kappa
    # the flown robustness is judged against where the worker really stood
    assert flown_on.summary["mission_robustness"] < kappa - 0.05
    assert replanned.summary["mission_robustness"] >= kappa


def test_the_arms_reference_switches_at_the_junction(replanned, flown_on, plan):
    table, before_table = replanned.table, flown_on.table
    t = table["t"].to_numpy()
    # the plan's reference up to its last sample before the junction (from there it runs
    # to the re-plan's first, as the base's does), the re-plan's from the junction on
    before, after = t <= JUNCTION - 0.1 + 1e-9, t >= JUNCTION - 1e-9
    during = after & (t <= plan.trajectory["t"].iloc[-1])
    for name in ("shoulder", "elbow"):
        planned = np.interp(t, plan.trajectory["t"], plan.trajectory[f"q_{name}"])
        reference, flown = table[f"ref_q_{name}"].to_numpy(), table[f"q_{name}"].to_numpy()
        assert np.allclose(reference[before], planned[before], atol=1e-12)
        assert np.array_equal(before_table[f"ref_q_{name}"], planned)
        # where the re-plan moves the arm elsewhere than the plan did, the arm flies the
        # re-plan: far closer to the re-plan's angles than to the plan's
        apart = during & (np.abs(reference - planned) > 0.2)  # [rad]
        assert apart.sum() >= 10
        assert np.all(np.abs(flown - reference)[apart] < 0.25 * np.abs(flown - planned)[apart])


def test_the_flight_keeps_the_adopted_replans_joints(replanned):
    [(index, adopted)] = replanned.mission_plans.items()
    assert replanned.events[index].status == "adopted"
    table = replanned.table
    # at the re-plan's samples from the junction on, the arm's reference is the re-plan's
    # own joint angles: the table kept is the one the arm flew
    on_grid = adopted["t"].to_numpy() >= JUNCTION - 1e-9
    rows = np.searchsorted(table["t"].to_numpy(), adopted["t"].to_numpy()[on_grid] - 1e-9)
    for name in ("shoulder", "elbow"):
        assert {f"qd_{name}", f"qdd_{name}", f"tau_{name}"} <= set(adopted.columns)
        np.testing.assert_allclose(table[f"ref_q_{name}"].to_numpy()[rows],
                                   adopted[f"q_{name}"].to_numpy()[on_grid], atol=1e-9)


def test_the_flight_figure_draws_the_tools_replanned_path(replanned, mission):
    [(index, adopted)] = replanned.mission_plans.items()
    later = adopted["t"].to_numpy() >= replanned.events[index].t_start - 1e-9
    tool = frame_paths(mission, adopted)["tool"][later]
    body = adopted.loc[later, ["p_x", "p_y", "p_z"]].to_numpy()
    # the arm holds the tool well below the body during the hold (0.44 m or more)
    assert np.max(body[:, 2] - tool[:, 2]) > 0.4
    figure = draw_flight(replanned, mission)
    for ax, (i, j) in zip(figure.axes[:2], [(0, 1), (0, 2)], strict=True):
        [line] = [line for line in ax.get_lines() if line.get_label() == "tool's re-planned path"]
        np.testing.assert_allclose(np.column_stack(line.get_data()), tool[:, [i, j]])
        [base] = [line for line in ax.get_lines() if line.get_label() == "mission re-plan"]
        np.testing.assert_allclose(np.column_stack(base.get_data()), body[:, [i, j]])


def test_the_viewer_records_the_tools_replanned_path(replanned, mission, plan, tmp_path):
    pytest.importorskip("rerun", reason="the viewer extra (rerun-sdk) is not installed")
    from stlmission.experiments.viewer import entities
    from stlmission.experiments.viewer.rerun_export import export_flight
    from tests.experiments.viewer.recordings import read_recording

    [(index, adopted)] = replanned.mission_plans.items()
    later = adopted["t"].to_numpy() >= replanned.events[index].t_start - 1e-9
    path = tmp_path / "arm_replan.rrd"
    export_flight(mission, plan.trajectory, replanned, path)
    recording = read_recording(path)
    strip = recording[entities.path(f"replan/{index}/tool")]
    (time,) = strip.timed["time"]
    assert time == pytest.approx(replanned.events[index].time)
    np.testing.assert_allclose(np.stack(list(strip.timed["LineStrips3D:strips"][0][0])),
                               frame_paths(mission, adopted)["tool"][later], atol=1e-6)


def test_a_late_adoption_keeps_the_arms_rows_consistent(mission, plan):
    compiled = mission.compiled
    layout = compiled.vehicle.layout
    states, _ = table_states(compiled, plan.trajectory)
    a = 30
    path = states[:, : a + 1].T.copy()
    path[:, layout.joint_angles] += 0.05  # the flown arm 0.05 rad off the re-plan's
    adopted = late_adoption(compiled, plan.trajectory, path, 9.0)
    out, inputs = table_states(compiled, adopted)

    assert np.array_equal(out[:, : a + 1], path.T)
    assert np.allclose(out[:, -1], states[:, -1])  # the shift has faded out
    # joint rates integrate the joint accelerations exactly, as in the planner's model
    assert np.allclose(np.diff(out[layout.joint_rates], axis=1) / compiled.step,
                       inputs[layout.joint_accelerations], atol=1e-9)
    # the fading angle shift's rate is in the rates: the angles' differences match them
    angle_rate = np.diff(out[layout.joint_angles, a:], axis=1) / compiled.step
    mean_rate = 0.5 * (out[layout.joint_rates, a:-1] + out[layout.joint_rates, a + 1:])
    planned_rate = np.diff(states[layout.joint_angles, a:], axis=1) / compiled.step
    planned_mean = 0.5 * (states[layout.joint_rates, a:-1] + states[layout.joint_rates, a + 1:])
    assert np.allclose(angle_rate - mean_rate, planned_rate - planned_mean, atol=2e-3)


def test_a_switched_joint_reference_splices_the_two_plans():
    old = JointReference(("j",), np.array([0.0, 1.0, 2.0, 3.0]), np.zeros((4, 1)),
                         np.zeros((4, 1)), np.zeros((4, 1)))
    new = JointReference(("j",), np.array([0.0, 1.0, 2.0, 3.0]), np.ones((4, 1)),
                         np.full((4, 1), 2.0), np.full((4, 1), 3.0))
    spliced = old.switched(new, 2.0)

    assert spliced.times.tolist() == [0.0, 1.0, 2.0, 3.0]
    assert spliced.q[:, 0].tolist() == [0.0, 0.0, 1.0, 1.0]
    assert spliced.qd[:, 0].tolist() == [0.0, 0.0, 2.0, 2.0]
    assert spliced.tau[:, 0].tolist() == [0.0, 0.0, 3.0, 3.0]
    assert spliced.sample_many(np.array([1.5])).q[0, 0] == pytest.approx(0.5)
