"""Frames on an articulated vehicle's arm (`semantics.arm_frame_signals`): the tool, the
forearm and the upper arm of the shipped arm hexarotor move with the joint angles, and
their position and velocity (world) equal Pinocchio's frame placement and
LOCAL_WORLD_ALIGNED frame velocity on the URDF's model to 1e-9, in NumPy (the evaluator)
and in CasADi (the NLP)."""

from __future__ import annotations

import casadi
import numpy as np
import pinocchio
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlmission.compiler import ir
from stlmission.compiler.semantics.arm_frame_signals import arm_frame_signal
from stlmission.compiler.semantics.casadi_margins import CASADI, state_signals
from stlmission.compiler.semantics.expressions import NUMPY
from stlmission.compiler.vehicles.articulated import ArticulatedVehicle, tree_model
from stlmission.compiler.vehicles.dynamics import quaternion_from_euler
from stlmission.compiler.vehicles.files import load_vehicle_file
from tests.support.paths import VEHICLES


@pytest.fixture(scope="module")
def arm() -> ArticulatedVehicle:
    vehicle = load_vehicle_file(VEHICLES / "tilted_hexarotor_arm.toml")
    assert isinstance(vehicle, ArticulatedVehicle)
    return vehicle


def _pinocchio_frames(vehicle: ArticulatedVehicle, x: np.ndarray
                      ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every arm frame's (position, velocity) from Pinocchio at state x (the layout's)."""
    layout = vehicle.layout
    model = tree_model(vehicle)
    data = model.createData()
    eta = x[layout.euler]
    quaternion = np.array(quaternion_from_euler(casadi.DM(eta))).ravel()
    q = np.concatenate([x[layout.position], quaternion, x[layout.joint_angles]])
    rotation = pinocchio.Quaternion(quaternion[3], *quaternion[:3]).toRotationMatrix()
    v = np.concatenate([rotation.T @ x[layout.velocity], x[layout.omega],
                        x[layout.joint_rates]])
    pinocchio.forwardKinematics(model, data, q, v)
    pinocchio.updateFramePlacements(model, data)
    out = {}
    for point in vehicle.arm_frames:
        frame = model.getFrameId(point.name)
        velocity = pinocchio.getFrameVelocity(model, data, frame,
                                              pinocchio.LOCAL_WORLD_ALIGNED).linear
        out[point.name] = (data.oMf[frame].translation.copy(), np.array(velocity))
    return out


angle = st.floats(-1.2, 1.2, allow_nan=False)
number = st.floats(-2.0, 2.0, allow_nan=False)
states = st.tuples(st.tuples(number, number, number), st.tuples(angle, angle, angle),
                   st.tuples(number, number, number), st.tuples(number, number, number),
                   st.tuples(angle, angle), st.tuples(number, number))


def _state(vehicle: ArticulatedVehicle, parts: tuple) -> np.ndarray:
    layout = vehicle.layout
    x = np.zeros(layout.state_size)
    for name, value in zip(("position", "euler", "velocity", "omega", "joint_angles",
                            "joint_rates"), parts, strict=True):
        x[getattr(layout, name)] = value
    x[layout.rotor_forces] = 4.0
    return x


def test_the_arm_frames_are_the_urdf_links_on_the_arm(arm: ArticulatedVehicle) -> None:
    assert [point.name for point in arm.arm_frames] == ["upper_arm", "forearm", "tool"]
    tool = arm.arm_frames[2]
    assert [link.joint for link in tool.chain] == ["shoulder", "elbow"]
    assert tool.offset == (0.3, 0.0, 0.0)
    assert tool.chain[0].translation == (0.15, 0.0, -0.12)
    assert len(arm.frames) == 0  # every other link carries a rotor


def test_the_tool_at_hand_computed_arm_poses(arm: ArticulatedVehicle) -> None:
    # root at the origin, level: shoulder at (0.15, 0, -0.12); arm links 0.35 + 0.3 m,
    # pitched down by q1 (about +y), the forearm by q1 + q2
    q1, q2 = 0.9, -0.4
    x = _state(arm, ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                     (q1, q2), (0.0, 0.0)))
    signals = state_signals(casadi.DM(x), arm.n_rotors, arm.c_f, arm.layout)
    tip = np.array(arm_frame_signal(CASADI, signals, "position", arm.arm_frames[2])).ravel()
    expected = np.array([0.15 + 0.35 * np.cos(q1) + 0.3 * np.cos(q1 + q2), 0.0,
                         -0.12 - 0.35 * np.sin(q1) - 0.3 * np.sin(q1 + q2)])
    np.testing.assert_allclose(tip, expected, rtol=0, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(parts=states)
def test_numpy_arm_frames_equal_pinocchio(arm: ArticulatedVehicle, parts: tuple) -> None:
    x = _state(arm, parts)
    layout = arm.layout
    signals = {"position": x[layout.position, None, None], "euler": x[layout.euler, None, None],
               "velocity": x[layout.velocity, None, None],
               "angular_velocity": x[layout.omega, None, None]}
    for j, name in enumerate(layout.joints):
        signals[f"joint.{name}"] = np.full((1, 1, 1), x[layout.joint_angles][j])
        signals[f"joint.{name}.rate"] = np.full((1, 1, 1), x[layout.joint_rates][j])
    expected = _pinocchio_frames(arm, x)
    for point in arm.arm_frames:
        for index, name in enumerate(("position", "velocity")):
            value = np.asarray(arm_frame_signal(NUMPY, signals, name, point)).ravel()
            np.testing.assert_allclose(value, expected[point.name][index], rtol=0, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(parts=states)
def test_casadi_arm_frames_equal_pinocchio(arm: ArticulatedVehicle, parts: tuple) -> None:
    x = _state(arm, parts)
    symbol = casadi.SX.sym("x", arm.layout.state_size)
    signals = state_signals(symbol, arm.n_rotors, arm.c_f, arm.layout)
    expected = _pinocchio_frames(arm, x)
    for point in arm.arm_frames:
        for index, name in enumerate(("position", "velocity")):
            value = casadi.Function("f", [symbol], [arm_frame_signal(CASADI, signals, name,
                                                                     point)])(x)
            np.testing.assert_allclose(np.array(value).ravel(), expected[point.name][index],
                                       rtol=0, atol=1e-9)


def test_an_arm_frame_reads_the_joints_of_its_chain() -> None:
    link = ir.ArmLink("shoulder", (1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0), (0.0, 0.0, 0.0),
                      (0.0, 1.0, 0.0))
    point = ir.ArmPoint("tool", (link,), (0.3, 0.0, 0.0))
    assert ir.SignalRef("position", frame=point).reads == ("position", "euler",
                                                           "joint.shoulder")
    assert ir.SignalRef("velocity", frame=point).reads == (
        "velocity", "euler", "angular_velocity", "joint.shoulder", "joint.shoulder.rate")
