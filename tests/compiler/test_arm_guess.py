"""The arm's warm start (`planning.arm_guess`, `planning.milp`): the point-mass MILP plans
an arm frame as the base plus a bounded offset, so on specs/handover_arm.stl the body
above the head band and the tool in the handover box no longer conflict; the inverse
kinematics puts the tool where the MILP planned it; the held configurations are
equilibria of the tree's dynamics."""

from __future__ import annotations

import casadi
import numpy as np
import pytest

from stlmission.compiler.planning.arm_guess import arm_guess, holding_forces, reach
from stlmission.compiler.planning.milp import coarse_factor, coarse_mission, point_mass_path
from stlmission.compiler.vehicles.arm_reach import REACH_MARGIN, arm_offsets
from stlmission.compiler.vehicles.articulated import ArticulatedVehicle
from stlmission.compiler.vehicles.dynamics import continuous_dynamics, hover_state
from stlmission.compiler.vehicles.files import load_vehicle_file
from stlmission.mission import load_mission
from tests.support.paths import SPECS, VEHICLES

ARM = load_vehicle_file(VEHICLES / "tilted_hexarotor_arm.toml")
assert isinstance(ARM, ArticulatedVehicle)
TOOL = next(point for point in ARM.arm_frames if point.name == "tool")


def _base(positions: np.ndarray, yaw: float) -> np.ndarray:
    return np.column_stack([hover_state(ARM, p, yaw) for p in positions.T])


def _tool(states: np.ndarray) -> np.ndarray:
    layout = ARM.layout
    angles = {name: states[layout.joint_angles][i] for i, name in enumerate(layout.joints)}
    return states[layout.position] + arm_offsets(TOOL, angles, states[layout.euler])


def test_the_inverse_kinematics_puts_the_tool_on_reachable_targets():
    rng = np.random.default_rng(3)
    L = 40
    positions = rng.uniform(-1.0, 1.0, (3, L)) + np.array([[0.0], [0.0], [2.0]])
    angles = np.vstack([rng.uniform(0.1, 1.3, L), rng.uniform(-1.2, 1.2, L)])
    yaw = rng.uniform(-3.0, 3.0, L)
    euler = np.vstack([np.zeros((2, L)), yaw])
    targets = positions + arm_offsets(TOOL, {"shoulder": angles[0], "elbow": angles[1]},
                                      euler)
    # started at rest, facing elsewhere (the course's yaw is off by up to 1 rad)
    states = _base(positions, 0.0)
    states[5] = yaw + rng.uniform(-1.0, 1.0, L)
    found_yaw, found_angles = reach(ARM, states, {"tool": targets})
    states[5], states[ARM.layout.joint_angles] = found_yaw, found_angles
    # the pulls to the course's yaw and the rest angles cost millimetres at most
    assert np.max(np.linalg.norm(_tool(states) - targets, axis=0)) < 2e-3
    lower = np.array([[joint.lower] for joint in ARM.joints])
    upper = np.array([[joint.upper] for joint in ARM.joints])
    assert np.all(found_angles >= lower) and np.all(found_angles <= upper)


def test_an_unreachable_target_gets_the_nearest_reachable_point():
    positions = np.array([[0.0], [0.0], [2.0]])
    target = positions + np.array([[0.3], [-0.2], [-2.0]])  # 2 m below: out of reach
    states = _base(positions, 0.0)
    yaw, angles = reach(ARM, states, {"tool": target})
    states[5], states[ARM.layout.joint_angles] = yaw, angles
    found = np.linalg.norm(_tool(states) - target)
    # the nearest over a fine grid of the joint box and the yaw
    q1, q2, psi = np.meshgrid(np.linspace(-0.2, 1.4, 161), np.linspace(-1.5, 1.5, 301),
                              np.linspace(-np.pi, np.pi, 73), indexing="ij")
    offsets = arm_offsets(TOOL, {"shoulder": q1.ravel(), "elbow": q2.ravel()},
                          np.vstack([np.zeros((2, q1.size)), psi.ravel()]))
    nearest = np.min(np.linalg.norm(positions + offsets - target, axis=0))
    assert found <= nearest + 1e-3
    assert angles[0, 0] == pytest.approx(1.4, abs=1e-6)  # the shoulder as low as it goes


def test_the_held_configurations_are_equilibria_of_the_tree():
    rng = np.random.default_rng(5)
    L = 6
    states = _base(rng.uniform(-1, 1, (3, L)), 0.4)
    states[ARM.layout.joint_angles] = np.vstack([rng.uniform(-0.2, 1.4, L),
                                                 rng.uniform(-1.5, 1.5, L)])
    states[ARM.layout.rotor_forces] = holding_forces(ARM, states)
    f = continuous_dynamics(ARM)
    layout = ARM.layout
    for k in range(L):
        # the joints held still (zero commanded accelerations): the body does not move
        x_dot = np.array(f(casadi.DM(states[:, k]), casadi.DM.zeros(layout.input_size)))
        np.testing.assert_allclose(x_dot.ravel()[6:12], 0.0, atol=1e-9)


@pytest.fixture(scope="module")
def handover_arm_path():
    mission = load_mission(SPECS / "handover_arm.stl").compiled
    from stlmission.compiler.vehicles.dynamics import initial_state

    x0 = initial_state(mission, mission.vehicle)
    coarse = coarse_mission(mission, coarse_factor(mission))
    return mission, x0, point_mass_path(coarse, mission.vehicle, x0, time_limit=30.0)


def test_the_milp_reaches_the_arms_hand_computed_margin(handover_arm_path):
    # body z >= 1.5 + r and tool z <= 1.4 - r with the tool at most `bottom` below the
    # body: r = (bottom - 0.1) / 2, bottom = 0.12 + 0.35 sin 1.4 + 0.3 (+ the margin)
    _, _, path = handover_arm_path
    bottom = 0.12 + 0.35 * np.sin(1.4) + 0.3 + REACH_MARGIN
    assert path.status == "optimal"
    assert path.margin == pytest.approx((bottom - 0.1) / 2, abs=1e-6)
    offsets = path.frame_points["tool"] - path.positions
    assert np.all(offsets[2] >= -bottom - 1e-9)


def test_the_milp_starts_the_tool_where_the_arm_is(handover_arm_path):
    mission, x0, path = handover_arm_path
    start = _tool(x0[:, None])[:, 0]
    np.testing.assert_allclose(path.frame_points["tool"][:, 0], start, atol=1e-9)


def test_the_arm_guess_follows_the_milp_tool_and_holds_it(handover_arm_path):
    mission, x0, path = handover_arm_path
    states = _base(path.positions, float(x0[5]))
    states[:, 0] = x0
    guessed, inputs = arm_guess(ARM, states, path.frame_points, mission.step * 5)
    np.testing.assert_array_equal(guessed[:, 0], x0)
    layout = ARM.layout
    assert np.all(guessed[layout.joint_rates][:, [0, -1]] == 0.0)  # at rest at both ends
    assert inputs.shape == (layout.input_size, path.positions.shape[1] - 1)
    # where the MILP's tool point is reachable the arm is there (within the pulls' mm)
    error = np.linalg.norm(_tool(guessed) - path.frame_points["tool"], axis=0)
    assert np.median(error) < 5e-3


def test_the_shipped_arm_missions_guess_turns_continuously():
    # the IK's yaw is a heading; unwrapped along the path, the guess never jumps by 2 pi
    # between samples (the shipped mission's IK wraps at sample 26: a 31 rad/s yaw rate)
    from stlmission.compiler.planning.multirotor_model import MultirotorModel
    from stlmission.compiler.planning.options import PlannerOptions

    mission = load_mission(SPECS / "handover_arm.stl").compiled
    states = MultirotorModel(mission, PlannerOptions()).guess().states
    yaw, yaw_rate = states[5], states[ARM.layout.omega.start + 2]
    assert np.max(np.abs(np.diff(yaw))) < np.pi
    np.testing.assert_allclose(yaw_rate[1:-1], np.gradient(yaw, mission.step)[1:-1],
                               atol=1e-12)
