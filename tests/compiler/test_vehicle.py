"""Vehicle files, validation, allocation matrix, hover forces and the Pinocchio model."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import casadi
import numpy as np
import pinocchio
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlmission.compiler.vehicles.multirotor import (
    Rotor,
    Vehicle,
    VehicleError,
    actuation_rank,
    allocation_matrix,
    hover_forces,
    load_vehicle,
    rotor_speed_hz,
)
from stlmission.compiler.vehicles.rigid_body import BODY_FRAME_NAME, build_model, rotor_frame_name
from tests.support.paths import VEHICLES

TILTED = VEHICLES / "tilted_hexarotor.toml"
FLAT = VEHICLES / "flat_hexarotor.toml"

# Paper, Table "tableParamters".
PAPER_MASS = 2.25
PAPER_INERTIA = np.diag([2.07e-2, 2.10e-2, 3.10e-2])
PAPER_C_F = 11.5e-4
PAPER_C_TAU = 2.38e-5


@pytest.fixture(scope="module")
def tilted() -> Vehicle:
    return load_vehicle(TILTED)


@pytest.fixture(scope="module")
def flat() -> Vehicle:
    return load_vehicle(FLAT)


def _hover_wrench(vehicle: Vehicle) -> np.ndarray:
    return np.array([0.0, 0.0, vehicle.mass * vehicle.gravity, 0.0, 0.0, 0.0])


# --- loading --------------------------------------------------------------------------


@pytest.mark.parametrize("path", [TILTED, FLAT], ids=["tilted", "flat"])
def test_shipped_vehicles_carry_the_paper_parameters(path: Path) -> None:
    vehicle = load_vehicle(path)
    assert vehicle.kind == "multirotor"
    assert vehicle.mass == PAPER_MASS
    np.testing.assert_array_equal(vehicle.inertia_matrix, PAPER_INERTIA)
    assert vehicle.gravity == 9.81
    assert (vehicle.force_min, vehicle.force_max) == (0.29, 11.5)
    assert (vehicle.c_f, vehicle.c_tau) == (PAPER_C_F, PAPER_C_TAU)
    assert vehicle.n_rotors == 6
    assert vehicle.source == str(path)
    for rotor in vehicle.rotors:
        assert np.linalg.norm(rotor.axis) == pytest.approx(1.0, abs=1e-15)
        assert np.linalg.norm(rotor.position[:2]) == pytest.approx(0.39, abs=1e-9)
    assert sum(rotor.spin for rotor in vehicle.rotors) == 0


def test_tilted_rotors_are_tilted_20_degrees_about_their_arms(tilted: Vehicle) -> None:
    for index, rotor in enumerate(tilted.rotors):
        axis, arm = np.array(rotor.axis), np.array(rotor.position) / 0.39
        assert np.degrees(np.arccos(axis[2])) == pytest.approx(20.0, abs=1e-9)
        assert axis @ arm == pytest.approx(0.0, abs=1e-12)  # tilt is about the arm
        tilt_sign = np.sign(np.cross(np.array([0.0, 0.0, 1.0]), axis) @ arm)
        assert tilt_sign == (1 if index % 2 == 0 else -1)


def test_vehicles_are_frozen_and_compare_by_value(tilted: Vehicle) -> None:
    with pytest.raises(AttributeError):
        tilted.mass = 3.0  # type: ignore[misc]
    assert load_vehicle(TILTED) == tilted
    assert hash(load_vehicle(TILTED)) == hash(tilted)


def test_full_inertia_matrix_and_nearly_unit_axis_are_accepted(tmp_path: Path) -> None:
    text = TILTED.read_text()
    text = text.replace(
        "inertia = [2.07e-2, 2.10e-2, 3.10e-2]",
        "inertia = [[2.07e-2, 1e-4, 0.0], [1e-4, 2.10e-2, 0.0], [0.0, 0.0, 3.10e-2]]",
    )
    text = text.replace(
        "axis = [0.0, -0.342020143326, 0.939692620786]", "axis = [0, 0, 1.0000001]", 1
    )
    path = tmp_path / "full.toml"
    path.write_text(text)
    vehicle = load_vehicle(path)
    assert vehicle.inertia[0][1] == vehicle.inertia[1][0] == 1e-4
    assert vehicle.rotors[0].axis == (0.0, 0.0, 1.0)


# --- validation errors ----------------------------------------------------------------

BAD_FILES = {
    "missing_mass": (("mass = 2.25", "# no mass"), "mass: missing key"),
    "negative_mass": (("mass = 2.25", "mass = -2.25"), "mass: must be positive"),
    "forces_inverted": (
        ("force_max = 11.5", "force_max = 0.2"),
        "force_min, force_max: force_min (0.29 N) must be below force_max (0.2 N)",
    ),
    "short_axis": (
        ("axis = [0.0, -0.342020143326, 0.939692620786]", "axis = [0.0, 1.0]"),
        "rotor[0].axis: expected 3 numbers, got 2 items",
    ),
    "non_unit_axis": (
        ("axis = [0.0, -0.342020143326, 0.939692620786]", "axis = [0.0, 0.0, 2.0]"),
        "rotor[0].axis: must be a unit vector, got norm 2",
    ),
    "indefinite_inertia": (
        ("inertia = [2.07e-2, 2.10e-2, 3.10e-2]", "inertia = [2.07e-2, -2.10e-2, 3.10e-2]"),
        "inertia: must be positive definite",
    ),
    "asymmetric_inertia": (
        (
            "inertia = [2.07e-2, 2.10e-2, 3.10e-2]",
            "inertia = [[2.07e-2, 1e-3, 0], [0, 2.10e-2, 0], [0, 0, 3.10e-2]]",
        ),
        "inertia: the inertia matrix must be symmetric",
    ),
    "impossible_inertia": (
        ("inertia = [2.07e-2, 2.10e-2, 3.10e-2]", "inertia = [1e-2, 1e-2, 3.10e-2]"),
        "violate the triangle inequality",
    ),
    "bad_spin": (("\nspin = -1", "\nspin = 0"), "rotor[0].spin: expected +1 or -1, got 0"),
    "misspelt_key": (("c_tau =", "c_tua ="), "c_tua: unknown key (did you mean 'c_tau'?)"),
    "wrong_kind": (('kind = "multirotor"', 'kind = "rover"'), "kind: expected one of"),
    "string_mass": (("mass = 2.25", 'mass = "2.25"'), "mass: expected a number, got '2.25'"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_vehicle_files_name_the_file_and_key(tmp_path: Path, case: str) -> None:
    (old, new), expected = BAD_FILES[case]
    text = TILTED.read_text()
    assert old in text
    path = tmp_path / f"{case}.toml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(VehicleError) as error:
        load_vehicle(path)
    message = str(error.value)
    assert message.startswith(f"{path}: ")
    assert expected in message


def test_unreadable_and_invalid_toml_files_raise_vehicle_error(tmp_path: Path) -> None:
    with pytest.raises(VehicleError, match="cannot read vehicle file"):
        load_vehicle(tmp_path / "absent.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("mass = = 2\n")
    with pytest.raises(VehicleError, match=r"broken\.toml: invalid TOML"):
        load_vehicle(broken)
    assert issubclass(VehicleError, ValueError)


# --- allocation -----------------------------------------------------------------------


def test_allocation_rank_is_6_tilted_and_4_flat(tilted: Vehicle, flat: Vehicle) -> None:
    assert allocation_matrix(tilted).shape == (6, 6)
    assert actuation_rank(tilted) == 6
    assert actuation_rank(flat) == 4


def test_spin_plus_one_gives_drag_torque_along_the_axis() -> None:
    # One rotor at the CoM pushing up: the only torque is the drag torque.
    vehicle = _single_rotor_vehicle(position=(0.0, 0.0, 0.0), axis=(0.0, 0.0, 1.0), spin=1)
    column = allocation_matrix(vehicle)[:, 0]
    np.testing.assert_allclose(column, [0, 0, 1, 0, 0, PAPER_C_TAU / PAPER_C_F], atol=1e-15)
    mirrored = _single_rotor_vehicle(position=(0.0, 0.0, 0.0), axis=(0.0, 0.0, 1.0), spin=-1)
    assert allocation_matrix(mirrored)[5, 0] == -column[5]


def test_rotor_on_the_x_arm_pushing_up_rolls_nothing_and_pitches_nose_down() -> None:
    vehicle = _single_rotor_vehicle(position=(0.39, 0.0, 0.0), axis=(0.0, 0.0, 1.0), spin=1)
    torque = allocation_matrix(vehicle)[3:, 0]
    # p x z = (0.39, 0, 0) x (0, 0, 1) = (0, -0.39, 0): negative pitch torque (nose down).
    np.testing.assert_allclose(torque, [0.0, -0.39, PAPER_C_TAU / PAPER_C_F], atol=1e-15)


@settings(max_examples=50, deadline=None)
@given(yaw=st.floats(-np.pi, np.pi), forces=st.lists(st.floats(0.29, 11.5), min_size=6, max_size=6))
def test_allocation_rotates_with_the_rotor_layout(yaw: float, forces: list[float]) -> None:
    # Turning every rotor position and axis by Rz(yaw) turns the wrench by Rz(yaw).
    vehicle = load_vehicle(TILTED)
    c, s = np.cos(yaw), np.sin(yaw)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    turned = _with_rotors(
        vehicle,
        tuple(
            Rotor(tuple(Rz @ r.position), tuple(Rz @ r.axis), r.spin)  # type: ignore[arg-type]
            for r in vehicle.rotors
        ),
    )
    xi = np.array(forces)
    wrench, turned_wrench = allocation_matrix(vehicle) @ xi, allocation_matrix(turned) @ xi
    np.testing.assert_allclose(turned_wrench[:3], Rz @ wrench[:3], atol=1e-12)
    np.testing.assert_allclose(turned_wrench[3:], Rz @ wrench[3:], atol=1e-12)


# --- hover ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["tilted", "flat"])
def test_hover_forces_balance_the_weight_within_bounds(name: str, request) -> None:
    vehicle: Vehicle = request.getfixturevalue(name)
    xi = hover_forces(vehicle)
    assert xi.shape == (6,)
    np.testing.assert_allclose(
        allocation_matrix(vehicle) @ xi - _hover_wrench(vehicle), 0, atol=1e-12
    )
    assert np.all(xi >= vehicle.force_min) and np.all(xi <= vehicle.force_max)


def test_tilted_hover_shares_the_weight_equally(tilted: Vehicle) -> None:
    expected = PAPER_MASS * 9.81 / (6 * np.cos(np.radians(20.0)))
    np.testing.assert_allclose(hover_forces(tilted), expected, rtol=1e-12)


def test_hover_outside_the_force_bounds_is_rejected_when_the_file_loads(tmp_path: Path) -> None:
    # 10 kg needs 98 N, more than 6 x 11.5 N.
    path = tmp_path / "heavy.toml"
    path.write_text(FLAT.read_text().replace("mass = 2.25", "mass = 10.0"))
    with pytest.raises(VehicleError, match="force_max: 6 rotors of at most 11.5 N cannot "
                                           "lift the weight m g = 98.1 N"):
        load_vehicle(path)
    # The tilted hex's G is square and invertible, so its 3.91 N per rotor is the only
    # hover solution; a 4 N lower bound excludes it.
    lifted = tmp_path / "lifted.toml"
    lifted.write_text(TILTED.read_text().replace("force_min = 0.29", "force_min = 4.0"))
    with pytest.raises(VehicleError, match=r"lifted\.toml: force_min, force_max"):
        hover_forces(load_vehicle(lifted))


def test_hover_with_an_uneven_layout_clips_into_bounds() -> None:
    # Four rotors on a line of unequal arms: the minimum-norm solution is uneven; a tight
    # upper bound forces the bounded solver to move weight to the other rotors.
    rotors = tuple(
        Rotor((x, 0.0, 0.0), (0.0, 0.0, 1.0), spin)
        for x, spin in ((-0.4, 1), (-0.1, -1), (0.1, 1), (0.5, -1))
    )
    base = _with_rotors(load_vehicle(FLAT), rotors)
    unbounded = hover_forces(base)
    # The smallest feasible cap is about 6.020 N against 6.061 N unbounded.
    cap = float(np.max(unbounded)) * 0.995
    capped = dataclasses.replace(base, force_min=0.0, force_max=cap)
    xi = hover_forces(capped)
    np.testing.assert_allclose(allocation_matrix(capped) @ xi, _hover_wrench(capped), atol=1e-6)
    assert np.all(xi <= cap + 1e-12) and np.all(xi >= 0.0)
    assert np.max(np.abs(xi - unbounded)) > 1e-3


def test_a_flat_rotor_set_cannot_hover_sideways() -> None:
    sideways = _single_rotor_vehicle(position=(0.0, 0.0, 0.0), axis=(1.0, 0.0, 0.0), spin=1)
    with pytest.raises(VehicleError, match="cannot produce the hover wrench"):
        hover_forces(sideways)


# --- rotor speed ----------------------------------------------------------------------


def test_rotor_speed_inverts_the_force_law(tilted: Vehicle) -> None:
    xi = hover_forces(tilted)
    speed = rotor_speed_hz(tilted, xi)
    np.testing.assert_allclose(PAPER_C_F * speed**2, xi, rtol=1e-14)
    assert rotor_speed_hz(tilted, PAPER_C_F * 80.0**2) == pytest.approx(80.0)
    forces = casadi.SX.sym("xi", 6)
    symbolic = rotor_speed_hz(tilted, forces)
    assert isinstance(symbolic, casadi.SX)
    evaluated = casadi.Function("speed", [forces], [symbolic])(xi)
    np.testing.assert_allclose(np.array(evaluated).ravel(), speed, rtol=1e-14)
    with pytest.raises(ValueError, match="non-negative"):
        rotor_speed_hz(tilted, -1.0)


# --- Pinocchio model ------------------------------------------------------------------


def test_model_has_the_vehicle_inertia_and_rotor_frames(tilted: Vehicle) -> None:
    model = build_model(tilted)
    assert (model.nq, model.nv) == (7, 6)
    body = model.inertias[1]
    assert body.mass == PAPER_MASS
    np.testing.assert_array_equal(body.lever, np.zeros(3))
    np.testing.assert_array_equal(body.inertia, PAPER_INERTIA)
    np.testing.assert_array_equal(model.gravity.linear, [0.0, 0.0, -9.81])
    assert model.existFrame(BODY_FRAME_NAME)

    data = model.createData()
    pinocchio.framesForwardKinematics(model, data, pinocchio.neutral(model))
    for index, rotor in enumerate(tilted.rotors):
        frame_id = model.getFrameId(rotor_frame_name(index))
        assert model.frames[frame_id].type == pinocchio.FrameType.OP_FRAME
        placement = data.oMf[frame_id]
        np.testing.assert_allclose(placement.translation, rotor.position, atol=1e-15)
        np.testing.assert_allclose(placement.rotation[:, 2], rotor.axis, atol=1e-15)
        np.testing.assert_allclose(placement.rotation.T @ placement.rotation, np.eye(3), atol=1e-15)
        assert np.linalg.det(placement.rotation) == pytest.approx(1.0)


def test_downward_rotor_frame_is_a_proper_rotation() -> None:
    model = build_model(_single_rotor_vehicle((0.0, 0.0, -0.1), (0.0, 0.0, -1.0), 1))
    rotation = model.frames[model.getFrameId(rotor_frame_name(0))].placement.rotation
    np.testing.assert_allclose(rotation[:, 2], [0.0, 0.0, -1.0])
    assert np.linalg.det(rotation) == pytest.approx(1.0)


# --- builders for synthetic vehicles --------------------------------------------------


def _with_rotors(vehicle: Vehicle, rotors: tuple[Rotor, ...]) -> Vehicle:
    return dataclasses.replace(vehicle, rotors=rotors, source="synthetic")


def _single_rotor_vehicle(
    position: tuple[float, float, float], axis: tuple[float, float, float], spin: int
) -> Vehicle:
    return _with_rotors(load_vehicle(FLAT), (Rotor(position, axis, spin),))


def test_an_edited_vehicle_file_is_read_again(tmp_path):
    """The vehicle cache is keyed by content: editing the file changes what loads."""
    from stlmission.compiler.vehicles.files import load_vehicle_file

    path = tmp_path / "v.toml"
    text = (VEHICLES / "tilted_hexarotor.toml").read_text()
    path.write_text(text)
    before = load_vehicle_file(path)
    path.write_text(text.replace(f"mass = {before.mass}", f"mass = {before.mass + 1.0}"))
    assert load_vehicle_file(path).mass == before.mass + 1.0
