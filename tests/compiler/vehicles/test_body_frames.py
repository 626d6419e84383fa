"""Body frames: the ``[[frame]]`` tables of a TOML vehicle, their checks, and the forward
kinematics of a frame against Pinocchio's."""

from __future__ import annotations

from pathlib import Path

import casadi
import numpy as np
import pinocchio
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlmission.compiler.vehicles.dynamics import quaternion_from_euler
from stlmission.compiler.vehicles.frames import BodyFrame, BodyFrames
from stlmission.compiler.vehicles.kinematics import (
    frame_position,
    frame_position_expression,
    frame_rotation,
    frame_velocity,
    frame_velocity_expression,
    rotation_matrices,
)
from stlmission.compiler.vehicles.multirotor import VehicleError, load_vehicle
from stlmission.compiler.vehicles.rigid_body import build_model
from tests.support.paths import VEHICLES

TILTED = VEHICLES / "tilted_hexarotor.toml"


def _with_frames(tmp_path: Path, frames: str) -> Path:
    path = tmp_path / "framed.toml"
    path.write_text(TILTED.read_text() + "\n" + frames)
    return path


def test_toml_frames_load_by_name_in_body_axes(tmp_path: Path) -> None:
    path = _with_frames(tmp_path, '[[frame]]\nname = "tool"\noffset = [0.7, 0.0, -0.1]\n'
                                  '[[frame]]\nname = "camera"\noffset = [0.1, 0.0, 0.05]\n')
    vehicle = load_vehicle(path)
    assert list(vehicle.frames) == ["tool", "camera"]
    assert vehicle.frames["tool"] == BodyFrame("tool", (0.7, 0.0, -0.1))
    np.testing.assert_array_equal(vehicle.frames["camera"].rotation_matrix, np.eye(3))


def test_a_vehicle_without_frames_has_none_and_stays_hashable() -> None:
    vehicle = load_vehicle(TILTED)
    assert dict(vehicle.frames) == {}
    assert hash(vehicle) == hash(load_vehicle(TILTED))


def test_frames_are_part_of_a_vehicles_identity(tmp_path: Path) -> None:
    near = load_vehicle(_with_frames(tmp_path, '[[frame]]\nname = "tool"\noffset = [0.5, 0, 0]\n'))
    far = load_vehicle(_with_frames(tmp_path, '[[frame]]\nname = "tool"\noffset = [0.6, 0, 0]\n'))
    assert near != far
    assert near != load_vehicle(TILTED)


def test_a_mapping_given_in_code_is_stored_immutable_and_hashable() -> None:
    import dataclasses

    tool = BodyFrame("tool", (0.5, 0.0, 0.0))
    vehicle = dataclasses.replace(load_vehicle(TILTED), frames={"tool": tool})
    assert isinstance(vehicle.frames, BodyFrames)
    assert vehicle.frames["tool"] is tool
    hash(vehicle)


@pytest.mark.parametrize(("name", "message"), [
    ('"position"', "frame 'position': the name is a vehicle signal's; rename the frame"),
    ('"rotor_force"', "frame 'rotor_force': the name is a vehicle signal's; rename the frame"),
    ('"tool tip"', "frame 'tool tip': a frame name must be an identifier"),
    ('"2tool"', "frame '2tool': a frame name must be an identifier"),
    ("3", "frame 3: a frame name must be an identifier"),
])
def test_a_bad_frame_name_is_an_error_naming_file_and_frame(
        tmp_path: Path, name: str, message: str) -> None:
    path = _with_frames(tmp_path, f"[[frame]]\nname = {name}\noffset = [0.5, 0, 0]\n")
    with pytest.raises(VehicleError) as error:
        load_vehicle(path)
    assert str(error.value).startswith(f"{path}: {message}")


def test_a_frame_declared_twice_is_an_error(tmp_path: Path) -> None:
    table = '[[frame]]\nname = "tool"\noffset = [0.5, 0, 0]\n'
    path = _with_frames(tmp_path, table + table)
    with pytest.raises(VehicleError, match=r"framed\.toml: frame 'tool': declared twice$"):
        load_vehicle(path)


@pytest.mark.parametrize(("table", "message"), [
    ('name = "tool"\noffset = [0.5, 0]', "frame[0].offset: expected 3 numbers, got 2 items"),
    ('name = "tool"', "frame[0].offset: missing key"),
    ('name = "tool"\noffset = [0.5, 0, 0]\nmass = 1.0', "frame[0]"),
])
def test_a_malformed_frame_table_is_an_error_naming_the_key(
        tmp_path: Path, table: str, message: str) -> None:
    path = _with_frames(tmp_path, f"[[frame]]\n{table}\n")
    with pytest.raises(VehicleError) as error:
        load_vehicle(path)
    assert str(error.value).startswith(f"{path}: {message}")


# --- forward kinematics -----------------------------------------------------------------

finite = st.floats(-2.0, 2.0, allow_nan=False)
vectors = st.tuples(finite, finite, finite)
attitudes = st.tuples(st.floats(-1.2, 1.2), st.floats(-1.2, 1.2), st.floats(-3.1, 3.1))


def _tool_vehicle(offset: tuple[float, float, float]):
    import dataclasses

    return dataclasses.replace(load_vehicle(TILTED), frames={"tool": BodyFrame("tool", offset)})


def _pinocchio_frame(vehicle, p, eta, v_world, omega):
    """Placement and LOCAL_WORLD_ALIGNED velocity of frame ``tool`` from Pinocchio."""
    model = build_model(vehicle)
    data = model.createData()
    R = rotation_matrices(np.array(eta))
    q = np.concatenate([p, np.array(quaternion_from_euler(casadi.DM(eta))).ravel()])
    twist = np.concatenate([R.T @ np.array(v_world), omega])
    pinocchio.forwardKinematics(model, data, q, twist)
    pinocchio.updateFramePlacements(model, data)
    index = model.getFrameId("tool")
    velocity = pinocchio.getFrameVelocity(model, data, index,
                                          pinocchio.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    return data.oMf[index], velocity.linear


@settings(max_examples=40, deadline=None)
@given(offset=vectors, p=vectors, eta=attitudes, v=vectors, omega=vectors)
def test_frame_kinematics_equal_pinocchios(offset, p, eta, v, omega) -> None:
    vehicle = _tool_vehicle(offset)
    tool = vehicle.frames["tool"]
    placement, velocity = _pinocchio_frame(vehicle, np.array(p), eta, v, omega)

    np.testing.assert_allclose(frame_position(np.array(p), np.array(eta), tool),
                               placement.translation, rtol=0, atol=1e-9)
    np.testing.assert_allclose(frame_velocity(np.array(v), np.array(eta), np.array(omega), tool),
                               velocity, rtol=0, atol=1e-9)
    np.testing.assert_allclose(frame_rotation(np.array(eta), tool), placement.rotation,
                               rtol=0, atol=1e-12)

    x = casadi.DM(np.concatenate([p, eta, v, omega, np.zeros(vehicle.n_rotors)]))
    np.testing.assert_allclose(np.array(frame_position_expression(x, tool)).ravel(),
                               placement.translation, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.array(frame_velocity_expression(x, tool)).ravel(),
                               velocity, rtol=0, atol=1e-9)


def test_frame_kinematics_take_a_batch_of_samples() -> None:
    tool = BodyFrame("tool", (0.5, 0.0, 0.0))
    euler = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, np.pi / 2]])
    positions = frame_position(np.zeros((2, 3)), euler, tool)
    np.testing.assert_allclose(positions, [[0.5, 0.0, 0.0], [0.0, 0.5, 0.0]], atol=1e-15)
    # spinning about body z at 2 rad/s: the tip moves along body y at 1 m/s
    velocities = frame_velocity(np.zeros((2, 3)), euler, np.array([[0, 0, 2.0]] * 2), tool)
    np.testing.assert_allclose(velocities, [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]], atol=1e-15)


def test_a_vehicle_with_frames_survives_pickling(tmp_path: Path) -> None:
    import pickle  # sweeps and risk workers receive vehicles from another process

    table = '[[frame]]\nname = "tool"\noffset = [0.5, 0, 0]\n'
    vehicle = load_vehicle(_with_frames(tmp_path, table))
    copied = pickle.loads(pickle.dumps(vehicle))
    assert copied == vehicle and hash(copied) == hash(vehicle)
    assert copied.frames["tool"] == BodyFrame("tool", (0.5, 0.0, 0.0))
