"""The smoothness figures of a trajectory table on hand-computed trajectories."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given
from hypothesis import strategies as st

from stlmission.compiler.planning.transients import transients
from stlmission.compiler.semantics.signals import TrajectoryError

ROTORS = 6


def table(t: np.ndarray, velocity: np.ndarray | None = None,
          omega: np.ndarray | None = None, roll: np.ndarray | None = None,
          pitch: np.ndarray | None = None, xi: np.ndarray | None = None,
          u: np.ndarray | None = None) -> pd.DataFrame:
    """A trajectory table: zeros (hover at rest, level, constant forces) unless given."""
    n = len(t)
    zeros = np.zeros(n)
    velocity = np.zeros((n, 3)) if velocity is None else velocity
    omega = np.zeros((n, 3)) if omega is None else omega
    xi = np.full((n, ROTORS), 3.9) if xi is None else xi
    columns = {"t": t, "p_x": zeros, "p_y": zeros, "p_z": zeros + 1.0,
               "roll": zeros if roll is None else roll,
               "pitch": zeros if pitch is None else pitch, "yaw": zeros}
    columns.update({f"v_{a}": velocity[:, i] for i, a in enumerate("xyz")})
    columns.update({f"omega_{a}": omega[:, i] for i, a in enumerate("xyz")})
    columns.update({f"xi_{i + 1}": xi[:, i] for i in range(ROTORS)})
    if u is not None:
        columns.update({f"u_{i + 1}": u[:, i] for i in range(ROTORS)})
    return pd.DataFrame(columns)


def test_hover_at_rest_has_every_figure_zero() -> None:
    figures = transients(table(np.arange(171) * 0.1))

    assert figures.as_dict() == {
        "max_rotor_force_rate_n_s": 0.0, "max_angular_speed_rad_s": 0.0, "max_tilt_deg": 0.0,
        "jerk_integral_m2_s5": 0.0, "rotor_force_rate_integral_n2_s": 0.0}


@given(st.floats(-5, 5), st.floats(-5, 5), st.floats(-5, 5), st.floats(-3, 3))
def test_constant_acceleration_has_no_jerk(ax: float, ay: float, az: float,
                                           v0: float) -> None:
    t = np.arange(51) * 0.1
    velocity = v0 + np.outer(t, [ax, ay, az])

    assert transients(table(t, velocity=velocity)).jerk_integral == pytest.approx(
        0.0, abs=1e-18)


def test_a_unit_velocity_pulse_has_the_jerk_of_its_second_differences() -> None:
    # v_x = 0, 0, 1, 0, 0 at step 1 s: second differences 1, -2, 1 m/s^3, squares 6
    t = np.arange(5.0)
    velocity = np.zeros((5, 3))
    velocity[2, 0] = 1.0

    assert transients(table(t, velocity=velocity)).jerk_integral == pytest.approx(6.0)


def test_a_sinusoid_has_the_jerk_integral_of_its_third_derivative() -> None:
    # x = A sin(w t) over whole periods: integral of (A w^3 cos)^2 = A^2 w^6 T / 2
    amplitude, period, step = 0.3, 2.0, 0.005
    w = 2 * math.pi / period
    t = np.arange(round(2 * period / step) + 2) * step
    velocity = np.zeros((len(t), 3))
    velocity[:, 1] = amplitude * w * np.cos(w * t)

    expected = amplitude**2 * w**6 * (2 * period) / 2
    assert transients(table(t, velocity=velocity)).jerk_integral == pytest.approx(
        expected, rel=1e-3)


def test_a_force_ramp_has_its_slope_as_rate_with_or_without_inputs() -> None:
    # every rotor from 2 N rising at 1.5 N/s for 4 s: integral 6 rotors * 1.5^2 * 4 s = 54
    t = np.arange(41) * 0.1
    xi = np.repeat((2.0 + 1.5 * t)[:, None], ROTORS, axis=1)
    u = np.full((41, ROTORS), 1.5)
    u[-1] = 100.0  # the last row's input is not used: it must not count

    from_inputs = transients(table(t, xi=xi, u=u))
    from_forces = transients(table(t, xi=xi))

    assert from_inputs.max_rotor_force_rate == pytest.approx(1.5)
    assert from_inputs.rotor_force_rate_integral == pytest.approx(54.0)
    assert from_forces.max_rotor_force_rate == pytest.approx(1.5)
    assert from_forces.rotor_force_rate_integral == pytest.approx(54.0)


def test_tilt_is_the_angle_of_body_z_from_world_z() -> None:
    t = np.arange(3) * 0.1
    level = transients(table(t))
    rolled = transients(table(t, roll=np.radians([0.0, 30.0, 10.0])))
    # roll = pitch = 45 deg: cos(tilt) = cos^2(45 deg) = 1/2, tilt = 60 deg
    both = transients(table(t, roll=np.radians([45.0] * 3), pitch=np.radians([45.0] * 3)))

    assert level.max_tilt == 0.0
    assert rolled.max_tilt == pytest.approx(30.0)
    assert both.max_tilt == pytest.approx(60.0)


def test_angular_speed_is_the_norm_of_the_body_rates() -> None:
    t = np.arange(3) * 0.1
    omega = np.array([[0.0, 0.0, 0.0], [3.0, -4.0, 0.0], [1.0, 1.0, 1.0]])

    assert transients(table(t, omega=omega)).max_angular_speed == pytest.approx(5.0)


def test_a_table_without_velocity_is_an_error_naming_the_column() -> None:
    with pytest.raises(TrajectoryError, match="no column 'v_x'"):
        transients(table(np.arange(5) * 0.1).drop(columns="v_x"))


def test_a_table_without_rotor_forces_is_an_error() -> None:
    bare = table(np.arange(5) * 0.1).drop(columns=[f"xi_{i}" for i in range(1, ROTORS + 1)])
    with pytest.raises(TrajectoryError, match="no rotor-force columns"):
        transients(bare)


def test_an_uneven_clock_is_an_error() -> None:
    with pytest.raises(TrajectoryError, match="not a uniform increasing clock"):
        transients(table(np.array([0.0, 0.1, 0.3, 0.4])))


def test_two_samples_are_too_few_for_a_jerk() -> None:
    with pytest.raises(TrajectoryError, match="has 2 samples; its jerk needs at least 3"):
        transients(table(np.array([0.0, 0.1])))
