"""`simulate` with an articulated vehicle: the arm mission's vehicle flies a plan-shaped
reference (the base hovering at the mission's start while the arm swings), the flight
table's joint columns, the summary's sentences, the monitor without recovery, and the
refusals."""

from __future__ import annotations

import numpy as np
import pinocchio
import pytest

from stlmission.compiler.vehicles.articulated import tree_model
from stlmission.mission import load_mission
from stlmission.runtime.arm_flight import ARM_BACKEND_NOTE, ARM_RECOVERY_NOTE
from stlmission.runtime.config import load_runtime_config
from stlmission.runtime.disturbances import Disturbances, Gust, load_disturbances
from stlmission.runtime.flight_step import flight_step
from stlmission.runtime.plant import rotation_from_euler
from stlmission.runtime.simulate import simulate
from tests.support.arm_plan import swinging_arm_plan
from tests.support.paths import SPECS


@pytest.fixture(scope="module")
def mission():
    return load_mission(SPECS / "handover_arm.stl").compiled


@pytest.fixture(scope="module")
def hover_plan(mission):
    """The base holds the mission's start pose, the arm pitches down and back (shoulder
    0 -> 0.9 rad, elbow 0 -> -0.5 rad), consistent with the tree (`swinging_arm_plan`)."""
    return swinging_arm_plan(mission)


@pytest.fixture(scope="module")
def calm(mission, hover_plan):
    return simulate(mission, hover_plan, None, 0, load_runtime_config())


def test_the_arm_flies_its_reference_and_the_table_has_the_joints(calm, hover_plan):
    table, summary = calm.table, calm.summary
    assert summary["status"] == "completed"
    for name in ("shoulder", "elbow"):
        for column in (f"q_{name}", f"qd_{name}", f"tau_{name}", f"ref_q_{name}",
                       f"ref_qd_{name}", f"ref_tau_{name}"):
            assert column in table.columns
    assert table["ref_q_shoulder"].max() == pytest.approx(0.9, abs=1e-3)
    assert summary["tracking_error_max"] < 0.02  # [m], the body while the arm swings
    assert summary["joint_tracking_error_max"] < 0.01  # [rad]
    assert np.abs(table["tau_shoulder"]).max() <= 4.0  # the URDF's effort


def test_the_summary_says_what_ran(calm):
    assert calm.summary["recovery"] == ARM_RECOVERY_NOTE
    assert calm.summary["backend"] == ARM_BACKEND_NOTE
    # the critical terms on the arm are not monitored (the monitor sees no joint angles);
    # those on the body, and the body's height bound, are
    assert calm.summary["monitor_skips"] == ("tool.position outside obstacle, "
                                             "tool.position outside behind")
    assert calm.summary["min_rho_hat"] == pytest.approx(0.4, abs=1e-3)  # z 1.9 >= 1.5 m


REACH = """mission arm_reach
vehicle "{vehicle}"
horizon 17 s
step 0.1 s
start position (-1.8, 0, 1.9) m rpy (0, 0, 90) deg
region workspace = box x [-3.6, 3.6] y [-2.85, 2.85] z [0, 2.5] m
ws := position in workspace
low := tool.position.z <= 1.7 m
spec := eventually[0 s, 17 s] low
critical := ws
"""


def test_flown_robustness_reads_the_arm(tmp_path):
    """``eventually tool.position.z <= 1.7 m`` of the flown arm is 1.7 m less the tool's
    lowest height, computed here with Pinocchio's forward kinematics of the flown root
    pose and joint angles at the mission's samples (the arm at rest would leave the tool
    near 1.78 m: robustness about -0.08)."""
    path = tmp_path / "reach.stl"
    path.write_text(REACH.format(vehicle=SPECS / "vehicles" / "tilted_hexarotor_arm.toml"))
    reach = load_mission(path).compiled
    flight = simulate(reach, swinging_arm_plan(reach), None, 0, load_runtime_config())
    model = tree_model(reach.vehicle)
    data = model.createData()
    tool = model.getFrameId("tool")
    samples = reach.steps + 1
    rows = flight.table.iloc[::10]  # the mission's 0.1 s samples of the 0.01 s table
    assert np.allclose(rows["t"].to_numpy()[:samples], np.arange(samples) * 0.1)
    heights = []
    for _, row in rows.iloc[:samples].iterrows():
        R = rotation_from_euler(row[["roll", "pitch", "yaw"]].to_numpy(dtype=float))
        q = np.concatenate([row[["p_x", "p_y", "p_z"]].to_numpy(dtype=float),
                            pinocchio.Quaternion(R).coeffs(),
                            row[["q_shoulder", "q_elbow"]].to_numpy(dtype=float)])
        pinocchio.framesForwardKinematics(model, data, q)
        heights.append(data.oMf[tool].translation[2])
    assert 1.7 - min(heights) > 0.2  # the arm pitched down reaches well below 1.7 m
    assert flight.summary["mission_robustness"] == pytest.approx(1.7 - min(heights), abs=1e-6)


def test_a_gust_triggers_the_monitor_only(mission, hover_plan):
    config = load_runtime_config().replace(monitor={"zeta": 0.05})
    gust = Disturbances(gusts=(Gust((15.0, 0.0, 0.0), 3.0, 1.5),))
    flight = simulate(mission, hover_plan, gust, 0, config)
    assert flight.summary["status"] == "completed"
    assert flight.events and all(e.status == "monitor only" for e in flight.events)
    assert flight.summary["recoveries"] == 0
    assert 0.05 < flight.summary["tracking_error_max"] < 0.5


def test_a_worker_move_on_a_plan_without_joint_accelerations_is_not_replanned(
        mission, hover_plan):
    # the hand-made plan has no qdd_ columns (as arm plans saved by 0.2.0): the re-plan
    # cannot warm-start from it, says so, and the flight goes on with the plan in force
    flight = simulate(mission, hover_plan, load_disturbances(
        SPECS / "disturbances" / "worker_steps_aside.toml"), 0, load_runtime_config())
    [move] = [e for e in flight.events if e.kind == "mission"]
    assert move.status == "not verified"
    assert move.fallback_reason == ("the plan in force cannot warm-start a re-plan: the "
                                    "trajectory has no column 'qdd_shoulder'")
    assert flight.summary["status"] == "completed"
    assert flight.summary["mission_replans_adopted"] == 0


def test_the_compiled_step_refuses_an_articulated_vehicle(mission):
    with pytest.raises(ValueError, match=r"plant.backend = \"compiled\" flies rigid "
                                         r"multirotors only; an articulated vehicle"):
        flight_step(mission.vehicle, 5)


def test_a_plan_without_the_arms_columns_is_refused(mission, hover_plan):
    with pytest.raises(ValueError, match=r"^the plan's trajectory table: the trajectory has "
                                         r"no column 'q_shoulder' \(the arm's joints "):
        simulate(mission, hover_plan.drop(columns=["q_shoulder"]), None, 0,
                 load_runtime_config())


def test_a_non_finite_joint_value_is_refused(mission, hover_plan):
    broken = hover_plan.copy()
    broken.loc[3, "tau_elbow"] = np.nan
    # rows counted from 1, as docs/cli.md counts a trajectory's rows
    with pytest.raises(ValueError, match=r"^the plan's trajectory table: row 4 \(t = [0-9.]+ "
                                         r"s\): column 'tau_elbow' is empty or NaN; "):
        simulate(mission, broken, None, 0, load_runtime_config())


PLANNED = """mission arm_reach_planned
vehicle "{vehicle}"
horizon 8 s
step 0.1 s
start position (-1.8, 0, 1.9) m rpy (0, 0, 90) deg
region workspace = box x [-3.6, 3.6] y [-2.85, 2.85] z [0, 2.5] m
region spot = box x [-1.6, -0.6] y [-0.5, 0.5] z [1.0, 1.5] m
ws := position in workspace
high := position.z >= 1.75 m
reach := tool.position in spot
spec := always[0 s, 8 s] (ws and high) and eventually[3 s, 6 s] always[0 s, 1 s] reach
critical := ws and high
plan
  minimize 0.5 * energy - robustness
  robustness >= 0.1
  smoothing 10
"""


@pytest.fixture(scope="module")
def planned_flight(tmp_path_factory):
    """The plan of `PLANNED` and its calm flight. The body must stay above 1.75 m while the
    tool reaches a box at 1.0-1.5 m: only the arm pitched down meets both."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("STLMISSION_NO_COMPILE", "1")  # the arm NLP's C takes many minutes
        path = tmp_path_factory.mktemp("planned") / "reach.stl"
        path.write_text(PLANNED.format(vehicle=SPECS / "vehicles" / "tilted_hexarotor_arm.toml"))
        mission = load_mission(path)
        plan = mission.plan()
        return plan, simulate(mission.compiled, plan.trajectory, None, 0, load_runtime_config())


@pytest.mark.slow  # plans an arm mission: about a minute, the NLP in CasADi's VM
def test_a_planned_arm_trajectory_flies_to_its_robustness(planned_flight):
    """Measured: plan 0.1495, flight 0.1497, body tracking error 0.2 mm."""
    plan, flight = planned_flight
    assert plan.success and plan.robustness >= 0.1
    assert flight.summary["status"] == "completed"
    assert flight.summary["mission_robustness"] == pytest.approx(plan.robustness, abs=0.01)
    assert flight.summary["tracking_error_max"] < 0.03


@pytest.mark.slow
def test_a_planned_arm_trajectory_tracks_its_joints_within_a_centiradian(planned_flight):
    """Measured: median 2.5e-5 rad (0.0196 with the joints commanded by torque, whose plan
    swung the elbow into its stop)."""
    _, flight = planned_flight
    assert flight.summary["joint_tracking_error_median"] < 0.01
