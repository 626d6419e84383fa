"""Which vehicle limits a verified trajectory exceeds (`vehicle_limits.limit_excess`): the
rotor forces, the tilt, an arm's angles, rates and derived torques, beyond 1 % of each
limit, at the worst sample, never at the start or in a flown prefix."""

from __future__ import annotations

import numpy as np
import pytest

from stlmission.compiler.planning.multirotor_trajectory import hold_inputs
from stlmission.compiler.planning.vehicle_limits import limit_excess
from stlmission.compiler.vehicles.articulated import ArticulatedVehicle
from stlmission.compiler.vehicles.dynamics import hover_state
from stlmission.compiler.vehicles.files import load_vehicle_file
from tests.support.paths import VEHICLES

STEP = 0.1  # [s]
SAMPLES = 11


@pytest.fixture(scope="module")
def hexarotor():
    return load_vehicle_file(VEHICLES / "tilted_hexarotor.toml")


@pytest.fixture(scope="module")
def arm() -> ArticulatedVehicle:
    vehicle = load_vehicle_file(VEHICLES / "tilted_hexarotor_arm.toml")
    assert isinstance(vehicle, ArticulatedVehicle)
    return vehicle


def _hover(vehicle) -> tuple[np.ndarray, np.ndarray]:
    states = np.repeat(hover_state(vehicle, np.zeros(3))[:, None], SAMPLES, axis=1)
    return states, hold_inputs(vehicle, SAMPLES - 1)


def test_hover_is_within_every_limit(hexarotor, arm) -> None:
    for vehicle in (hexarotor, arm):
        assert limit_excess(vehicle, *_hover(vehicle), STEP, 1.2) == []


def test_a_rotor_force_and_a_tilt_beyond_their_limits_are_named_at_their_worst_sample(
        hexarotor) -> None:
    states, inputs = _hover(hexarotor)
    forces = hexarotor.layout.rotor_forces
    states[forces.start + 2, 4] = hexarotor.force_max * 1.03
    states[forces.start + 2, 6] = hexarotor.force_max * 1.05  # the worst
    states[4, 7] = -1.3  # pitch
    assert limit_excess(hexarotor, states, inputs, STEP, 1.2) == [
        f"rotor 3 force {hexarotor.force_max * 1.05:.4g} N > {hexarotor.force_max:.4g} N "
        "at t = 0.6 s",
        "pitch -1.3 rad < -1.2 rad at t = 0.7 s"]


def test_an_excess_within_one_percent_is_the_integration_error_and_not_named(hexarotor) -> None:
    states, inputs = _hover(hexarotor)
    states[hexarotor.layout.rotor_forces.start, 3] = hexarotor.force_min * 0.995
    states[3, 5] = 1.2 * 1.009  # roll
    assert limit_excess(hexarotor, states, inputs, STEP, 1.2) == []


def test_the_start_and_a_flown_prefix_are_not_checked(hexarotor) -> None:
    states, inputs = _hover(hexarotor)
    states[3, 0] = states[3, 3] = 1.5  # roll at the start and in a flown prefix of 3 steps
    assert limit_excess(hexarotor, states, inputs, STEP, 1.2, planned_from=4) == []
    assert limit_excess(hexarotor, states, inputs, STEP, 1.2) == [
        "roll 1.5 rad > 1.2 rad at t = 0.3 s"]


def test_an_arms_angle_rate_and_derived_torque_are_named_with_its_joint(arm) -> None:
    states, inputs = _hover(arm)
    layout = arm.layout
    states[layout.joint_angles.start + 1, 2] = 1.6  # elbow, limit 1.5 rad
    states[layout.joint_rates.start, 5] = -3.5  # shoulder, limit 3 rad/s
    # accelerating the shoulder at 600 rad/s^2 from hover takes more than its 4 N m (4.9)
    inputs[layout.joint_accelerations.start, 0] = 600.0
    phrases = limit_excess(arm, states, inputs, STEP, 1.2)
    assert phrases[:2] == ["joint elbow angle 1.6 rad > 1.5 rad at t = 0.2 s",
                           "joint shoulder rate -3.5 rad/s < -3 rad/s at t = 0.5 s"]
    assert len(phrases) == 3
    assert phrases[2].startswith("joint shoulder torque ")
    assert phrases[2].endswith(" N m > 4 N m at t = 0 s")


def test_a_flown_prefixs_torques_are_not_checked_but_the_first_planned_step_is(arm) -> None:
    states, inputs = _hover(arm)
    inputs[arm.layout.joint_accelerations.start, [1, 2]] = 600.0  # steps 1 and 2
    # a prefix of 2 flown steps: samples 0..2 and inputs 0, 1 are fixed, input 2 is planned
    phrases = limit_excess(arm, states, inputs, STEP, 1.2, planned_from=3)
    assert len(phrases) == 1 and phrases[0].endswith(" N m > 4 N m at t = 0.2 s")
    assert limit_excess(arm, states, inputs, STEP, 1.2, planned_from=4) == []


def test_rounding_noise_against_a_bound_of_zero_is_no_excess(arm) -> None:
    """A tolerance relative to a limit of 0 (a joint rate limit of 0 rad/s, which a
    loaded URDF is refused for, but a vehicle built in code may have) is zero: 3e-14 rad/s
    of rounding was named as an excess."""
    from dataclasses import replace

    shoulder, elbow = arm.joints
    frozen = replace(arm, joints=(shoulder, replace(elbow, velocity=0.0)))
    states, inputs = _hover(frozen)
    rate = frozen.layout.joint_rates.start + 1
    states[rate, 4] = 3e-14
    assert limit_excess(frozen, states, inputs, STEP, 1.2) == []
    states[rate, 4] = 0.01
    assert limit_excess(frozen, states, inputs, STEP, 1.2) == [
        "joint elbow rate 0.01 rad/s > 0 rad/s at t = 0.4 s"]
