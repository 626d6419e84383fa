"""Vehicles whose rigid body comes from a URDF: the shipped tool-stick hexarotor, its
equality with the TOML hexarotor when the stick is massless, dynamics and frame kinematics
against Pinocchio on the URDF's own model, and the errors."""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

import casadi
import numpy as np
import pinocchio
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlmission.compiler.language.errors import MissionError, MissionFileError
from stlmission.compiler.language.limits import MAX_FILE_BYTES
from stlmission.compiler.vehicles.dynamics import continuous_dynamics, quaternion_from_euler
from stlmission.compiler.vehicles.files import load_vehicle_file
from stlmission.compiler.vehicles.kinematics import (
    frame_position,
    frame_velocity,
    rotation_matrices,
)
from stlmission.compiler.vehicles.multirotor import (
    Vehicle,
    VehicleError,
    allocation_matrix,
    load_vehicle,
)
from stlmission.compiler.vehicles.urdf import urdf_model
from stlmission.mission import load_mission
from tests.support.paths import VEHICLES

TOOL_TOML = VEHICLES / "tilted_hexarotor_tool.toml"
TOOL_URDF = VEHICLES / "tilted_hexarotor_tool.urdf"
TILTED = VEHICLES / "tilted_hexarotor.toml"

# The stick as the URDF's comment states it: 0.1 kg, tip at (0.8, 0, -0.1) m from the
# body's centre, its own centre of mass 0.4 m behind the tip.
BODY_MASS, STICK_MASS = 2.25, 0.1
STICK_CENTRE = np.array([0.4, 0.0, -0.1])
TIP = np.array([0.8, 0.0, -0.1])


def _copy(tmp_path: Path, urdf: str | None = None, toml: str | None = None) -> Path:
    """The shipped pair in ``tmp_path``, optionally with other texts."""
    (tmp_path / TOOL_URDF.name).write_text(TOOL_URDF.read_text() if urdf is None else urdf)
    path = tmp_path / TOOL_TOML.name
    path.write_text(TOOL_TOML.read_text() if toml is None else toml)
    return path


def _massless_stick(tmp_path: Path) -> Path:
    urdf = TOOL_URDF.read_text()
    stick = re.search(r'<link name="tool">.*?</link>', urdf, re.S)
    assert stick is not None
    return _copy(tmp_path, urdf.replace(stick.group(0), '<link name="tool"/>'))


@pytest.fixture(scope="module")
def tool() -> Vehicle:
    return load_vehicle(TOOL_TOML)


@pytest.fixture(scope="module")
def massless(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _massless_stick(tmp_path_factory.mktemp("massless"))


# --- what loads ------------------------------------------------------------------------


def test_the_shipped_urdf_vehicle_has_the_bodys_and_the_sticks_mass(tool: Vehicle) -> None:
    com = STICK_MASS * STICK_CENTRE / (BODY_MASS + STICK_MASS)
    assert tool.mass == pytest.approx(BODY_MASS + STICK_MASS, abs=1e-12)
    assert list(tool.frames) == ["tool"]  # not the root link, not the rotors
    assert tool.frames["tool"].rotation is None  # the tool link has the body's axes
    np.testing.assert_allclose(tool.frames["tool"].offset, TIP - com, atol=1e-12)
    np.testing.assert_allclose(tool.rotors[0].position, np.array([0.39, 0, 0]) - com,
                               atol=1e-12)
    assert tool.urdf == str(TOOL_URDF.resolve())


def test_the_inertia_about_the_total_com_follows_the_parallel_axis_theorem(
        tool: Vehicle) -> None:
    total = BODY_MASS + STICK_MASS
    com = STICK_MASS * STICK_CENTRE / total
    stick_own = np.diag([6.4e-6, 5.3365e-3, 5.3365e-3])

    def shifted(mass: float, own: np.ndarray, at: np.ndarray) -> np.ndarray:
        d = at - com
        return own + mass * (d @ d * np.eye(3) - np.outer(d, d))

    expected = (shifted(BODY_MASS, np.diag([2.07e-2, 2.10e-2, 3.10e-2]), np.zeros(3))
                + shifted(STICK_MASS, stick_own, STICK_CENTRE))
    np.testing.assert_allclose(tool.inertia_matrix, expected, rtol=0, atol=1e-12)


def test_with_a_massless_stick_the_urdf_vehicle_is_the_toml_vehicle(massless: Path) -> None:
    from_urdf, from_toml = load_vehicle(massless), load_vehicle(TILTED)
    assert from_urdf.mass == from_toml.mass
    np.testing.assert_allclose(from_urdf.inertia_matrix, from_toml.inertia_matrix,
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(allocation_matrix(from_urdf), allocation_matrix(from_toml),
                               rtol=0, atol=1e-9)
    assert [r.spin for r in from_urdf.rotors] == [r.spin for r in from_toml.rotors]
    np.testing.assert_allclose(from_urdf.frames["tool"].offset, TIP, atol=1e-15)


def test_an_edited_urdf_is_read_again(tmp_path: Path) -> None:
    path = _copy(tmp_path)
    before = load_vehicle_file(path)
    urdf = tmp_path / TOOL_URDF.name
    urdf.write_text(urdf.read_text().replace('<mass value="0.1"/>', '<mass value="0.2"/>'))
    assert load_vehicle_file(path).mass == pytest.approx(before.mass + 0.1, abs=1e-12)


# --- dynamics and kinematics against Pinocchio on the URDF's model ----------------------

small = st.floats(-1.0, 1.0, allow_nan=False)
triples = st.tuples(small, small, small)
attitudes = st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-3.1, 3.1))
forces = st.lists(st.floats(0.3, 11.5), min_size=6, max_size=6)


def _root_link_state(vehicle: Vehicle, model: pinocchio.Model, p, eta, v, omega):
    """Pinocchio's (q, v) of the ROOT LINK for the vehicle state of the CoM (p, eta, v world,
    omega body): the CoM is at ``c`` in root-link coordinates."""
    data = model.createData()
    pinocchio.centerOfMass(model, data, pinocchio.neutral(model))
    c = data.com[0]  # at q0 the root link is the world frame
    R = rotation_matrices(np.array(eta))
    origin = np.array(p) - R @ c
    origin_velocity = np.array(v) - R @ np.cross(omega, c)
    q = np.concatenate([origin, np.array(quaternion_from_euler(casadi.DM(eta))).ravel()])
    return q, np.concatenate([R.T @ origin_velocity, omega])


def _wrench_at_root_link(vehicle: Vehicle, model: pinocchio.Model, xi: np.ndarray) -> np.ndarray:
    """The rotors' wrench (about the CoM, body axes) moved to the root link's origin."""
    data = model.createData()
    pinocchio.centerOfMass(model, data, pinocchio.neutral(model))
    wrench = allocation_matrix(vehicle) @ xi
    force, torque = wrench[:3], wrench[3:]
    return np.concatenate([force, torque + np.cross(data.com[0], force)])


def _check_dynamics(vehicle: Vehicle, model: pinocchio.Model, p, eta, v, omega, xi) -> None:
    q, twist = _root_link_state(vehicle, model, p, eta, v, omega)
    data = model.createData()
    a = pinocchio.aba(model, data, q, twist, _wrench_at_root_link(vehicle, model, np.array(xi)))
    pinocchio.centerOfMass(model, data, q, twist, a)
    x = np.concatenate([p, eta, v, omega, xi])
    x_dot = np.array(continuous_dynamics(vehicle)(x, np.zeros(6))).ravel()
    np.testing.assert_allclose(x_dot[6:9], data.acom[0], rtol=0, atol=1e-9)  # world CoM
    np.testing.assert_allclose(x_dot[9:12], a[3:6], rtol=0, atol=1e-9)  # same body axes


@settings(max_examples=30, deadline=None)
@given(p=triples, eta=attitudes, v=triples, omega=triples, xi=forces)
def test_the_toml_vehicle_moves_as_aba_on_the_massless_stick_urdf(
        massless: Path, p, eta, v, omega, xi) -> None:
    model = urdf_model(massless.with_suffix(".urdf"), 9.81)
    _check_dynamics(load_vehicle(TILTED), model, p, eta, v, omega, xi)


@settings(max_examples=30, deadline=None)
@given(p=triples, eta=attitudes, v=triples, omega=triples, xi=forces)
def test_the_urdf_vehicle_with_the_stick_moves_as_aba_on_its_urdf(
        tool: Vehicle, p, eta, v, omega, xi) -> None:
    _check_dynamics(tool, urdf_model(TOOL_URDF, tool.gravity), p, eta, v, omega, xi)


@settings(max_examples=30, deadline=None)
@given(p=triples, eta=attitudes, v=triples, omega=triples)
def test_the_tool_frame_moves_as_pinocchios_tool_link(tool: Vehicle, p, eta, v, omega) -> None:
    model = urdf_model(TOOL_URDF, tool.gravity)
    data = model.createData()
    q, twist = _root_link_state(tool, model, p, eta, v, omega)
    pinocchio.forwardKinematics(model, data, q, twist)
    pinocchio.updateFramePlacements(model, data)
    index = model.getFrameId("tool")
    velocity = pinocchio.getFrameVelocity(model, data, index,
                                          pinocchio.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    frame = tool.frames["tool"]
    np.testing.assert_allclose(frame_position(np.array(p), np.array(eta), frame),
                               data.oMf[index].translation, rtol=0, atol=1e-9)
    np.testing.assert_allclose(
        frame_velocity(np.array(v), np.array(eta), np.array(omega), frame),
        velocity.linear, rtol=0, atol=1e-9)


# --- errors ----------------------------------------------------------------------------


def _error(path: Path) -> str:
    with pytest.raises(VehicleError) as caught:
        load_vehicle(path)
    return str(caught.value)


def test_a_urdf_that_is_not_xml_names_the_file_and_the_line(tmp_path: Path) -> None:
    path = _copy(tmp_path, urdf="<robot name='x'><link name='body'>")
    urdf = (tmp_path / TOOL_URDF.name).resolve()
    assert _error(path) == (f"{path}: urdf: {urdf}: not well-formed XML "
                            "(no element found: line 1, column 34)")


def test_a_urdf_the_parser_rejects_gives_the_parsers_reason(tmp_path: Path) -> None:
    urdf = TOOL_URDF.read_text().replace('<child link="tool"/>', '<child link="tol"/>')
    path = _copy(tmp_path, urdf=urdf)
    assert _error(path) == (
        f"{path}: urdf: {(tmp_path / TOOL_URDF.name).resolve()}: does not load as a URDF "
        "(Failed to build tree: child link [tol] of joint [stick] not found)")


def test_a_missing_urdf_names_it(tmp_path: Path) -> None:
    path = tmp_path / "v.toml"
    path.write_text(TOOL_TOML.read_text())
    missing = (tmp_path / TOOL_URDF.name).resolve()
    assert _error(path) == f"{path}: urdf: cannot read {missing} (No such file or directory)"


def test_a_rotor_frame_the_urdf_lacks_is_named(tmp_path: Path) -> None:
    toml = TOOL_TOML.read_text().replace('frame = "rotor_4"', 'frame = "rotor_7"')
    path = _copy(tmp_path, toml=toml)
    urdf = (tmp_path / TOOL_URDF.name).resolve()
    assert _error(path) == f"{path}: rotor[4].frame: the URDF {urdf} has no frame 'rotor_7'"


def test_a_moving_joint_is_refused_for_now(tmp_path: Path) -> None:
    urdf = TOOL_URDF.read_text().replace('name="stick" type="fixed"',
                                         'name="stick" type="revolute"')
    urdf = urdf.replace('<origin xyz="0.8 0 -0.1" rpy="0 0 0"/>',
                        '<origin xyz="0.8 0 -0.1" rpy="0 0 0"/><axis xyz="0 1 0"/>'
                        '<limit lower="-1" upper="1" effort="1" velocity="1"/>')
    path = _copy(tmp_path, urdf=urdf)
    assert _error(path) == (f"{path}: urdf: {(tmp_path / TOOL_URDF.name).resolve()}: joint "
                            "'stick' is JointModelRY: only fixed joints are supported "
                            "(a rigid vehicle; lock moving joints with a [lock] table of "
                            "angles)")


def test_a_stick_too_heavy_to_lift_is_the_hover_check(tmp_path: Path) -> None:
    urdf = TOOL_URDF.read_text().replace('<mass value="0.1"/>', '<mass value="70"/>')
    path = _copy(tmp_path, urdf=urdf)
    assert _error(path) == (f"{path}: force_max: 6 rotors of at most 11.5 N cannot lift "
                            "the weight m g = 708.8 N")


def test_a_stick_whose_torque_the_rotors_cannot_hold_fails_the_hover_check(
        tmp_path: Path) -> None:
    urdf = TOOL_URDF.read_text().replace('<mass value="0.1"/>', '<mass value="2.0"/>')
    path = _copy(tmp_path, urdf=urdf)
    assert _error(path) == (f"{path}: force_min, force_max: no rotor forces in [0.29, 11.5] N "
                            "hold level hover (weight 41.69 N)")


def test_rotors_that_do_not_span_the_torques_fail_the_rank_check(tmp_path: Path) -> None:
    toml = re.sub(r'frame = "rotor_\d"', 'frame = "rotor_0"', TOOL_TOML.read_text())
    path = _copy(tmp_path, toml=toml)
    assert _error(path).startswith(
        f"{path}: rotor: the 6 rotor(s) control 2 of the 6 wrench directions (allocation rank 2)")


@pytest.mark.parametrize(("line", "message"), [
    ("mass = 2.0", "mass: the URDF gives the mass, inertia and frames; remove mass from the "
                   "vehicle file"),
    ('urdf = 3', "urdf: expected a file name relative to the vehicle file, got 3"),
])
def test_keys_that_clash_with_the_urdf_are_errors(tmp_path: Path, line: str,
                                                  message: str) -> None:
    toml = TOOL_TOML.read_text()
    if line.startswith("urdf"):
        toml = toml.replace('urdf = "tilted_hexarotor_tool.urdf"', line)
    else:
        toml = toml.replace("gravity =", f"{line}\ngravity =")
    path = _copy(tmp_path, toml=toml)
    assert _error(path) == f"{path}: {message}"


def test_a_rotor_of_a_urdf_vehicle_takes_frame_spin_and_axis_only(tmp_path: Path) -> None:
    toml = TOOL_TOML.read_text().replace('frame = "rotor_0"',
                                         'frame = "rotor_0"\nposition = [0, 0, 0]', 1)
    assert "rotor[0]" in _error(_copy(tmp_path, toml=toml))


def test_an_axis_is_read_in_the_rotor_frames_own_axes(tmp_path: Path) -> None:
    toml = TOOL_TOML.read_text().replace('frame = "rotor_0"',
                                         'frame = "rotor_0"\naxis = [0.0, 0.0, 1.0]', 1)
    given_axis = load_vehicle(_copy(tmp_path, toml=toml))
    np.testing.assert_allclose(given_axis.rotors[0].axis, load_vehicle(TILTED).rotors[0].axis,
                               atol=1e-12)


def test_a_link_named_like_a_signal_is_an_error_naming_the_urdf(tmp_path: Path) -> None:
    urdf = TOOL_URDF.read_text().replace('"tool"', '"speed"')
    path = _copy(tmp_path, urdf=urdf)
    urdf_file = (tmp_path / TOOL_URDF.name).resolve()
    assert _error(path) == (f"{path}: urdf: {urdf_file}: frame 'speed': the name is a "
                            "vehicle signal's; rename the frame")


def test_check_prints_one_sentence_and_exits_2_for_a_bad_urdf(tmp_path: Path, capsys) -> None:
    from stlmission.experiments.cli.main import main

    vehicle = _copy(tmp_path, urdf="<robot")
    mission = tmp_path / "m.stl"
    shutil.copy(VEHICLES.parent / "handover.stl", mission)
    text = mission.read_text()
    mission.write_text(re.sub(r'vehicle "[^"]+"', f'vehicle "{vehicle.name}"', text))
    assert main(["check", str(mission)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "vehicle file:" in err and "not well-formed XML" in err


def test_a_urdf_without_mass_is_an_error(tmp_path: Path) -> None:
    urdf = re.sub(r"<inertial>.*?</inertial>", "", TOOL_URDF.read_text(), flags=re.S)
    path = _copy(tmp_path, urdf=urdf)
    assert _error(path) == (f"{path}: urdf: {(tmp_path / TOOL_URDF.name).resolve()}: the "
                            "links have no mass (total 0.0 kg)")


# a URDF is read as a mission file is: a regular file of at most 1 MB (README, "Files")
def _naming(tmp_path: Path, urdf: str) -> Path:
    path = tmp_path / "v.toml"
    path.write_text(TOOL_TOML.read_text().replace(f'"{TOOL_URDF.name}"', f'"{urdf}"'))
    assert f'urdf = "{urdf}"' in path.read_text()
    return path


def test_a_urdf_that_is_a_device_is_refused_without_reading_it(tmp_path: Path) -> None:
    path = _naming(tmp_path, "/dev/zero")  # read_bytes() of it never ends
    assert _error(path) == f"{path}: urdf: '/dev/zero' is not a regular file (a device or a pipe)"
    with pytest.raises(VehicleError, match="'/dev/zero' is not a regular file"):
        load_vehicle_file(path)


def test_a_urdf_that_is_a_pipe_or_a_directory_is_refused(tmp_path: Path) -> None:
    os.mkfifo(tmp_path / "pipe.urdf")  # no writer: opening it would block forever
    path = _naming(tmp_path, "pipe.urdf")
    pipe = (tmp_path / "pipe.urdf").resolve()
    assert _error(path) == f"{path}: urdf: '{pipe}' is not a regular file (a device or a pipe)"
    (tmp_path / "folder.urdf").mkdir()
    path = _naming(tmp_path, "folder.urdf")
    folder = (tmp_path / "folder.urdf").resolve()
    assert _error(path) == f"{path}: urdf: '{folder}' is a directory, not a URDF file"


def test_a_urdf_over_the_size_limit_is_refused(tmp_path: Path) -> None:
    big = tmp_path / "big.urdf"
    big.write_text(TOOL_URDF.read_text() + "<!--" + "x" * MAX_FILE_BYTES + "-->\n")
    path = _naming(tmp_path, "big.urdf")
    size = big.stat().st_size
    assert _error(path) == (f"{path}: urdf: '{big.resolve()}' has {size} bytes; a file may "
                            f"have at most {MAX_FILE_BYTES}")
    with pytest.raises(VehicleError, match="a file may have at most"):
        urdf_model(big, 9.81)


def test_a_mission_whose_vehicle_urdf_is_a_device_is_one_error_at_the_vehicle_line(
        tmp_path: Path) -> None:
    vehicle = _naming(tmp_path, "/dev/zero")
    mission = tmp_path / "m.stl"
    mission.write_text(f'mission m\nvehicle "{vehicle.name}"\nhorizon 10 s\nstep 0.1 s\n'
                       "region goal = box center (3, 0, 1) m size (0.6, 0.6, 0.6) m\n"
                       "spec := eventually[0 s, 8 s] (tool.position in goal)\n")
    with pytest.raises(MissionError) as caught:
        load_mission(mission)
    # one error, not "'tool' is no frame of a vehicle" as well (MissionErrors has several)
    assert isinstance(caught.value, MissionFileError)
    assert str(caught.value) == (f"{mission}:2:1: error: vehicle file: {vehicle}: urdf: "
                                 "'/dev/zero' is not a regular file (a device or a pipe)")
