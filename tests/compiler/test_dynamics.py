"""The ABA artifact against Pinocchio, and the CasADi dynamics against Newton-Euler."""

from __future__ import annotations

import dataclasses

import casadi
import numpy as np
import pinocchio
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from stlmission.compiler.vehicles.dynamics import (
    ABA_ARTIFACT,
    ANGULAR_VELOCITY,
    ATTITUDE,
    POSITION,
    VELOCITY,
    aba_inertial_parameters,
    continuous_dynamics,
    discrete_dynamics,
    euler_rates_matrix,
    hover_state,
    load_aba_function,
    newton_euler_dynamics,
    quaternion_from_euler,
    rotation_from_euler,
    rotor_force_slice,
    state_size,
)
from stlmission.compiler.vehicles.multirotor import Vehicle, allocation_matrix, load_vehicle
from stlmission.compiler.vehicles.rigid_body import build_model
from tests.support.paths import VEHICLES

VEHICLE_FILES = [VEHICLES / "tilted_hexarotor.toml", VEHICLES / "flat_hexarotor.toml"]

seeds = st.integers(min_value=0, max_value=2**32 - 1)


# The shipped files have diagonal inertia; a full one checks the off-diagonal ordering of
# the artifact's inertial input end to end.
FULL_INERTIA = (
    (2.07e-2, 1.1e-3, -0.7e-3),
    (1.1e-3, 2.10e-2, 0.4e-3),
    (-0.7e-3, 0.4e-3, 3.10e-2),
)


@pytest.fixture(scope="module", params=["tilted", "flat", "tilted_full_inertia"])
def vehicle(request) -> Vehicle:
    if request.param == "tilted_full_inertia":
        return dataclasses.replace(load_vehicle(VEHICLE_FILES[0]), inertia=FULL_INERTIA)
    return load_vehicle(VEHICLES / f"{request.param}_hexarotor.toml")


@pytest.fixture(scope="module")
def f(vehicle: Vehicle) -> casadi.Function:
    return continuous_dynamics(vehicle)


def _evaluate(function: casadi.Function, *args: np.ndarray) -> np.ndarray:
    return np.array(function(*args)).ravel()


def _random_state(vehicle: Vehicle, rng: np.random.Generator) -> np.ndarray:
    """A state away from the Euler singularity: |roll|, |pitch| < 80 deg, any yaw."""
    x = np.zeros(state_size(vehicle))
    x[POSITION] = rng.uniform(-5.0, 5.0, 3)
    x[ATTITUDE] = rng.uniform([-1.4, -1.4, -np.pi], [1.4, 1.4, np.pi])
    x[VELOCITY] = rng.uniform(-3.0, 3.0, 3)
    x[ANGULAR_VELOCITY] = rng.uniform(-4.0, 4.0, 3)
    x[rotor_force_slice(vehicle)] = rng.uniform(
        vehicle.force_min, vehicle.force_max, vehicle.n_rotors
    )
    return x


def _random_body(rng: np.random.Generator) -> pinocchio.Inertia:
    """A physically valid rigid body with a CoM offset, so every artifact input matters."""
    principal = rng.uniform(0.5, 2.0, 3)
    principal[2] = rng.uniform(abs(principal[0] - principal[1]), principal[0] + principal[1])
    rotation = Rotation.random(random_state=rng).as_matrix()
    return pinocchio.Inertia(
        rng.uniform(0.1, 20.0),
        rng.uniform(-0.3, 0.3, 3),
        rotation @ np.diag(principal * rng.uniform(1e-3, 1.0)) @ rotation.T,
    )


def _free_flyer_model(body: pinocchio.Inertia, gravity: np.ndarray) -> pinocchio.Model:
    model = pinocchio.Model()
    joint = model.addJoint(0, pinocchio.JointModelFreeFlyer(), pinocchio.SE3.Identity(), "base")
    model.appendBodyToJoint(joint, body, pinocchio.SE3.Identity())
    model.gravity = pinocchio.Motion(gravity, np.zeros(3))
    return model


def _inertial(body: pinocchio.Inertia) -> np.ndarray:
    J = body.inertia
    return np.array([body.mass, *body.lever, J[0, 0], J[0, 1], J[1, 1], J[0, 2], J[1, 2], J[2, 2]])


def _random_configuration(model: pinocchio.Model, rng: np.random.Generator) -> np.ndarray:
    return pinocchio.integrate(model, pinocchio.neutral(model), rng.normal(size=6) * 3.0)


# --- the artifact ---------------------------------------------------------------------


def test_artifact_has_the_documented_signature() -> None:
    aba = load_aba_function()
    assert ABA_ARTIFACT.is_file()
    assert aba.name() == "freeflyer_aba"
    assert [aba.name_in(i) for i in range(aba.n_in())] == ["q", "v", "tau", "inertial"]
    assert [aba.size1_in(i) for i in range(aba.n_in())] == [7, 6, 6, 10]
    assert aba.name_out(0) == "a" and aba.size1_out(0) == 6
    assert not aba.has_free()


def test_committed_artifact_matches_installed_pinocchio() -> None:
    """CI check: regenerate the artifact (make aba) if Pinocchio's dynamics have changed."""
    rng = np.random.default_rng(20240601)
    aba = load_aba_function()
    for _ in range(200):
        body = _random_body(rng)
        model = _free_flyer_model(body, np.zeros(3))
        q, v, tau = (
            _random_configuration(model, rng),
            rng.normal(size=6) * 3,
            rng.normal(size=6) * 10,
        )
        expected = pinocchio.aba(model, model.createData(), q, v, tau)
        np.testing.assert_allclose(
            _evaluate(aba, q, v, tau, _inertial(body)), expected, rtol=1e-9, atol=1e-9
        )


@settings(max_examples=100, deadline=None)
@given(seed=seeds)
def test_artifact_plus_uniform_gravity_equals_pinocchio_with_gravity(seed: int) -> None:
    # The artifact has zero gravity; adding R^T g to its linear part must reproduce
    # pinocchio.aba with gravity, even with the CoM away from the body origin.
    rng = np.random.default_rng(seed)
    body = _random_body(rng)
    gravity = rng.normal(size=3) * 5.0
    model = _free_flyer_model(body, gravity)
    q, v, tau = _random_configuration(model, rng), rng.normal(size=6) * 3, rng.normal(size=6) * 10
    expected = pinocchio.aba(model, model.createData(), q, v, tau)
    R = pinocchio.Quaternion(q[3:]).toRotationMatrix()
    a = _evaluate(load_aba_function(), q, v, tau, _inertial(body))
    a[:3] += R.T @ gravity
    np.testing.assert_allclose(a, expected, rtol=1e-9, atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(seed=seeds)
def test_artifact_equals_pinocchio_on_the_vehicle_model(vehicle: Vehicle, seed: int) -> None:
    rng = np.random.default_rng(seed)
    model = build_model(vehicle)
    model.gravity = pinocchio.Motion.Zero()  # the artifact's convention
    q, v, tau = _random_configuration(model, rng), rng.normal(size=6) * 3, rng.normal(size=6) * 10
    expected = pinocchio.aba(model, model.createData(), q, v, tau)
    actual = _evaluate(load_aba_function(), q, v, tau, aba_inertial_parameters(vehicle))
    np.testing.assert_allclose(actual, expected, rtol=1e-9, atol=1e-9)


# --- attitude conventions -------------------------------------------------------------


@settings(max_examples=50, deadline=None)
@given(seed=seeds)
def test_attitude_maps_follow_the_zyx_convention(seed: int) -> None:
    rng = np.random.default_rng(seed)
    eta = rng.uniform([-1.4, -1.4, -np.pi], [1.4, 1.4, np.pi])
    roll, pitch, yaw = eta
    R = np.array(casadi.evalf(rotation_from_euler(casadi.DM(eta))))
    np.testing.assert_allclose(
        R, Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix(), atol=1e-14
    )
    quaternion = np.array(casadi.evalf(quaternion_from_euler(casadi.DM(eta)))).ravel()
    np.testing.assert_allclose(pinocchio.Quaternion(quaternion).toRotationMatrix(), R, atol=1e-14)

    # eta_dot = T(eta) omega must satisfy R^T dR/dt = [omega]_x (finite differences).
    omega = rng.normal(size=3)
    eta_dot = np.array(casadi.evalf(euler_rates_matrix(casadi.DM(eta)) @ omega)).ravel()
    h = 1e-6
    R_plus = np.array(casadi.evalf(rotation_from_euler(casadi.DM(eta + h * eta_dot))))
    R_minus = np.array(casadi.evalf(rotation_from_euler(casadi.DM(eta - h * eta_dot))))
    omega_hat = R.T @ (R_plus - R_minus) / (2 * h)
    np.testing.assert_allclose(
        [omega_hat[2, 1], omega_hat[0, 2], omega_hat[1, 0]], omega, atol=1e-7
    )


# --- continuous dynamics --------------------------------------------------------------


@settings(max_examples=100, deadline=None)
@given(seed=seeds)
def test_continuous_dynamics_equal_newton_euler(
    vehicle: Vehicle, f: casadi.Function, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    x = _random_state(vehicle, rng)
    u = rng.normal(size=vehicle.n_rotors) * 20.0
    np.testing.assert_allclose(
        _evaluate(f, x, u), newton_euler_dynamics(vehicle, x, u), rtol=1e-9, atol=1e-9
    )


@settings(max_examples=50, deadline=None)
@given(seed=seeds)
def test_continuous_dynamics_equal_pinocchio_aba_with_gravity(
    vehicle: Vehicle, f: casadi.Function, seed: int
) -> None:
    # The plant's forward dynamics: pinocchio.aba on build_model (gravity included).
    rng = np.random.default_rng(seed)
    x = _random_state(vehicle, rng)
    model = build_model(vehicle)
    R = Rotation.from_euler("ZYX", x[ATTITUDE][::-1]).as_matrix()
    q = np.concatenate([x[POSITION], Rotation.from_matrix(R).as_quat()])  # scipy is xyzw
    v_body = R.T @ x[VELOCITY]
    twist = np.concatenate([v_body, x[ANGULAR_VELOCITY]])
    tau = allocation_matrix(vehicle) @ x[rotor_force_slice(vehicle)]
    a = pinocchio.aba(model, model.createData(), q, twist, tau)

    x_dot = _evaluate(f, x, np.zeros(vehicle.n_rotors))
    np.testing.assert_allclose(
        x_dot[VELOCITY], R @ (a[:3] + np.cross(x[ANGULAR_VELOCITY], v_body)), atol=1e-9
    )
    np.testing.assert_allclose(x_dot[ANGULAR_VELOCITY], a[3:], atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(
    position=st.lists(st.floats(-10.0, 10.0), min_size=3, max_size=3),
    yaw=st.floats(-np.pi, np.pi),
)
def test_hover_state_is_an_equilibrium(
    vehicle: Vehicle, f: casadi.Function, position: list[float], yaw: float
) -> None:
    x = hover_state(vehicle, np.array(position), yaw)
    np.testing.assert_allclose(_evaluate(f, x, np.zeros(vehicle.n_rotors)), 0.0, atol=1e-9)


def test_free_fall_without_rotor_force(vehicle: Vehicle, f: casadi.Function) -> None:
    x = hover_state(vehicle, np.zeros(3), forces=np.zeros(vehicle.n_rotors))
    x_dot = _evaluate(f, x, np.ones(vehicle.n_rotors))
    np.testing.assert_allclose(x_dot[VELOCITY], [0.0, 0.0, -vehicle.gravity], atol=1e-12)
    np.testing.assert_allclose(x_dot[rotor_force_slice(vehicle)], 1.0)


# --- discrete dynamics ----------------------------------------------------------------


def test_rk4_step_matches_an_accurate_integrator(vehicle: Vehicle) -> None:
    # Flight-like states (near-hover forces, moderate rates), one planner step of 0.1 s.
    rng = np.random.default_rng(7)
    step = 0.1
    steppers = {n: discrete_dynamics(vehicle, step, n) for n in (1, 2, 4, 8)}
    for _ in range(5):
        x = hover_state(vehicle, rng.uniform(-5.0, 5.0, 3), rng.uniform(-np.pi, np.pi))
        x[ATTITUDE][:2] = rng.uniform(-0.3, 0.3, 2)
        x[VELOCITY] = rng.normal(size=3)
        x[ANGULAR_VELOCITY] = rng.normal(size=3) * 0.5
        x[rotor_force_slice(vehicle)] += rng.normal(size=vehicle.n_rotors) * 0.2
        u = rng.normal(size=vehicle.n_rotors) * 2.0
        reference = solve_ivp(
            lambda _t, y, u=u: newton_euler_dynamics(vehicle, y, u),
            (0.0, step),
            x,
            method="DOP853",
            rtol=1e-13,
            atol=1e-13,
        ).y[:, -1]
        errors = {n: np.max(np.abs(_evaluate(F, x, u) - reference)) for n, F in steppers.items()}
        # One RK4 step per 0.1 s is off by ~1e-4 at these rates; 8 substeps by ~1e-8.
        assert errors[1] < 1e-3
        assert errors[8] < 1e-7
        # Fourth order: halving the substep divides the error by about 16.
        for coarse, fine in ((1, 2), (2, 4), (4, 8)):
            assert errors[coarse] / errors[fine] > 12.0


def test_discrete_dynamics_work_on_mx_and_map(vehicle: Vehicle) -> None:
    F = discrete_dynamics(vehicle, 0.1)
    assert F.name() == "F" and F.name_in() == ["x", "u"] and F.name_out() == ["x_next"]
    horizon = 8
    rng = np.random.default_rng(3)
    states = np.column_stack([_random_state(vehicle, rng) for _ in range(horizon)])
    inputs = rng.normal(size=(vehicle.n_rotors, horizon))

    X = casadi.MX.sym("X", state_size(vehicle), horizon)
    U = casadi.MX.sym("U", vehicle.n_rotors, horizon)
    mapped = casadi.Function("rollout", [X, U], [F.map(horizon)(X, U)])
    one_by_one = np.column_stack([_evaluate(F, states[:, k], inputs[:, k]) for k in range(horizon)])
    np.testing.assert_allclose(np.array(mapped(states, inputs)), one_by_one, atol=1e-14)
    x, u = casadi.MX.sym("x", state_size(vehicle)), casadi.MX.sym("u", vehicle.n_rotors)
    jacobian = casadi.Function("J", [x, u], [casadi.jacobian(F(x, u), u)])
    assert jacobian(states[:, 0], inputs[:, 0]).shape == (state_size(vehicle), vehicle.n_rotors)


def test_discrete_dynamics_reject_bad_steps(vehicle: Vehicle) -> None:
    with pytest.raises(ValueError, match="step must be positive"):
        discrete_dynamics(vehicle, 0.0)
    with pytest.raises(ValueError, match="substeps"):
        discrete_dynamics(vehicle, 0.1, substeps=0)
