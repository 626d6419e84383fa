"""The arm controller on the articulated plant: hovering while the arm moves, and tracking
a dynamically consistent reference integrated from the planner's model."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pinocchio
import pytest

from stlmission.compiler.vehicles.articulated import (
    articulated_dynamics,
    joint_torque_function,
    load_articulated_vehicle,
    locked_vehicle,
)
from stlmission.runtime.arm_controller import ArmController
from stlmission.runtime.arm_stepper import ArmStepper
from stlmission.runtime.articulated_plant import ArticulatedPlant, from_articulated_state
from stlmission.runtime.config import load_runtime_config
from stlmission.runtime.disturbances import Disturbances
from stlmission.runtime.envelope import Envelope
from stlmission.runtime.joint_reference import JointReference, joint_columns
from stlmission.runtime.reference import Reference, Trajectory

ARM = "specs/vehicles/tilted_hexarotor_arm.toml"
P0 = np.array([0.0, 0.0, 1.0])


@pytest.fixture(scope="module")
def vehicle():
    return load_articulated_vehicle(ARM)


def _fly(vehicle, x0, nominal: Trajectory, joints: JointReference, duration: float,
         feedforward: str = "motion"):
    """Flies ``duration`` [s] from the planner state x0 with ``[arm] feedforward``: base
    states (M, 12 + N_p) and the arm's rows (t, q, q_dot, torque) per control period."""
    config = load_runtime_config().replace(arm={"feedforward": feedforward})
    nj = vehicle.n_joints
    plant = ArticulatedPlant(vehicle, config.plant, from_articulated_state(x0, nj))
    names = [joint.name for joint in vehicle.joints]
    locked = locked_vehicle(ARM, dict(zip(names, x0[12:12 + nj], strict=True)))
    controller = ArmController(vehicle, locked, config.controller, config.arm,
                               config.plant.rotor_time_constant)
    envelope = Envelope((-10.0,) * 3, (10.0,) * 3, 20.0, 30.0, 1.5, vehicle.force_min,
                        vehicle.force_max)
    reference = Reference(nominal)
    stepper = ArmStepper(plant, controller, reference, joints, Disturbances(), envelope,
                         config)
    times = np.arange(0.0, duration, config.controller.period)
    states, _ = stepper.advance(times, reference.sample_many(times))
    assert len(states) == times.size  # never left the envelope
    return times, states, np.array(stepper.arm_rows)


def _swinging_arm(vehicle, torques_known: bool):
    """The base hovering level at P0 with the rotor forces that hold the arm at its start
    pose, the arm swinging through 0.4 and 0.6 rad over 4 s, with the joint torques of
    that motion (RNEA) or zero ones (``torques_known`` False: a reference that gives only
    the motion): x0, base trajectory, arm reference."""
    plant = ArticulatedPlant(vehicle, load_runtime_config().plant)
    nj, n = vehicle.n_joints, vehicle.n_rotors
    t = np.arange(0.0, 4.0 + 1e-9, 0.01)
    envelope = np.sin(np.pi * t / 4.0) ** 2
    q = np.array([0.5, 0.0]) + np.array([0.4, 0.6]) * envelope[:, None] * np.sin(
        np.array([2.0, 3.0]) * t[:, None])
    qd = np.gradient(q, t, axis=0)
    qdd = np.gradient(qd, t, axis=0)
    rest = np.concatenate([P0, [0.0, 0.0, 0.0, 1.0], q[0]])
    hold = pinocchio.rnea(plant.model, plant.data, rest, np.zeros(6 + nj), np.zeros(6 + nj))
    xi = np.linalg.solve(plant.G, hold[:6])
    torques = np.array([pinocchio.rnea(plant.model, plant.data,
                                       np.concatenate([P0, [0.0, 0.0, 0.0, 1.0], q[k]]),
                                       np.concatenate([np.zeros(6), qd[k]]),
                                       np.concatenate([np.zeros(6), qdd[k]]))[6:]
                        for k in range(t.size)]) * (1.0 if torques_known else 0.0)
    states = np.zeros((t.size, 12 + n))
    states[:, 0:3], states[:, 12:] = P0, xi
    nominal = Trajectory(t, states, np.zeros((t.size, n)))
    names = tuple(joint.name for joint in vehicle.joints)
    joints = JointReference.from_table(
        pd.DataFrame(np.column_stack([t, q, qd, torques]), columns=["t", *joint_columns(names)]),
        names)
    return np.concatenate([P0, np.zeros(9), q[0], np.zeros(nj), xi]), nominal, joints


@pytest.mark.parametrize("feedforward", ["motion", "inputs"])
def test_hover_with_the_arm_moving_keeps_the_body_within_centimetres(vehicle, feedforward):
    """The coupling (rnea's base wrench) and the feedback keep the body in place while the
    arm swings (`_swinging_arm`), whichever way the reference's accelerations are taken."""
    nj = vehicle.n_joints
    x0, nominal, joints = _swinging_arm(vehicle, torques_known=True)
    times, flown, arm = _fly(vehicle, x0, nominal, joints, 4.0, feedforward)
    assert np.abs(flown[:, 0:3] - P0).max() < 0.02  # measured 0.23 mm (motion), 3.1 mm (inputs)
    assert np.abs(flown[:, 3:5]).max() < 0.02  # roll, pitch [rad]; measured 0.004
    reference = joints.sample_many(times)
    assert np.abs(arm[:, 1:1 + nj] - reference.q).max() < 0.005  # [rad]; measured 6e-4, 9e-4


def test_motion_feedforward_tracks_a_reference_without_torques(vehicle):
    """A reference that gives only the arm's motion (zero torques): "motion" takes its
    accelerations from the motion and tracks; "inputs" believes the zero torques, lets the
    arm fall in its feed-forward and tracks far worse."""
    nj = vehicle.n_joints
    x0, nominal, joints = _swinging_arm(vehicle, torques_known=False)
    errors = {}
    for feedforward in ("motion", "inputs"):
        times, _, arm = _fly(vehicle, x0, nominal, joints, 4.0, feedforward)
        errors[feedforward] = np.abs(arm[:, 1:1 + nj] - joints.sample_many(times).q).max()
    assert errors["motion"] < 0.005  # [rad]; measured 5.7e-4 (inputs: 0.13)
    assert errors["inputs"] > 5 * errors["motion"]


def _integrated_reference(vehicle, duration: float, step: float, period: float):
    """A reference from the planner's model: RK4 of `articulated_dynamics` from hover at
    the start pose with smooth rotor-force rates and commanded joint accelerations
    (sinusoids of ``period`` [s]), sampled every ``step`` [s]: times, states (planner
    layout), and the rotor-force rates with the torques that give those accelerations
    (`joint_torque_function`, the plan's ``tau_`` columns). The model is open-loop unstable
    (the arm's reaction tips the body), so the reference is short and gentle: 0.5 m and
    0.25 rad of pitch in 1.2 s."""
    f = articulated_dynamics(vehicle)
    torque = joint_torque_function(vehicle)
    plant = ArticulatedPlant(vehicle, load_runtime_config().plant)
    nj, n = vehicle.n_joints, vehicle.n_rotors
    q0 = np.array([0.6, -0.4])
    rest = np.concatenate([P0, [0.0, 0.0, 0.0, 1.0], q0])
    hold = pinocchio.rnea(plant.model, plant.data, rest, np.zeros(6 + nj), np.zeros(6 + nj))
    x = np.concatenate([P0, np.zeros(9), q0, np.zeros(nj), np.linalg.solve(plant.G, hold[:6])])
    h, substeps = step / 10, 10

    def u_at(time: float) -> np.ndarray:
        rates = 0.2 * np.sin(2.0 * np.pi * time / period) * np.ones(n)
        accelerations = np.array([1.0, 1.0]) * np.sin(2.0 * np.pi * time / period)
        return np.concatenate([rates, accelerations])

    def derivative(state: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.array(f(state, u)).ravel()

    times = np.arange(0.0, duration + 1e-9, step)
    states, inputs = [x.copy()], []
    for k in range(times.size - 1):
        u = u_at(times[k])  # held over the interval, as the planner's input
        inputs.append(np.concatenate([u[:n], np.array(torque(x, u)).ravel()]))
        for _ in range(substeps):
            k1 = derivative(x, u)
            k2 = derivative(x + h / 2 * k1, u)
            k3 = derivative(x + h / 2 * k2, u)
            k4 = derivative(x + h * k3, u)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        states.append(x.copy())
    inputs.append(np.zeros(n + nj))
    return times, np.array(states), np.array(inputs)


@pytest.mark.parametrize("feedforward", ["motion", "inputs"])
def test_tracks_a_reference_integrated_from_the_planners_model(vehicle, feedforward):
    nj, n = vehicle.n_joints, vehicle.n_rotors
    times, states, inputs = _integrated_reference(vehicle, 1.2, 0.02, 2.0)
    base = np.column_stack([states[:, :12], states[:, 12 + 2 * nj:]])
    nominal = Trajectory(times, base, inputs[:, :n])
    names = tuple(joint.name for joint in vehicle.joints)
    joints = JointReference.from_table(pd.DataFrame(
        np.column_stack([times, states[:, 12:12 + 2 * nj], inputs[:, n:]]),
        columns=["t", *joint_columns(names)]), names)
    assert np.abs(states[-1, 0:3] - P0).max() > 0.05  # the reference goes somewhere
    assert np.ptp(states[:, 12]) > 0.1  # and the arm moves
    flown_times, flown, arm = _fly(vehicle, states[0], nominal, joints, 1.2, feedforward)
    expected = nominal.sample_many(flown_times)[0]
    error = np.linalg.norm(flown[:, 0:3] - expected[:, 0:3], axis=1)
    assert error.max() < 0.005  # [m]; measured 0.6 mm
    reference = joints.sample_many(flown_times)
    assert np.abs(arm[:, 1:1 + nj] - reference.q).max() < 0.005  # [rad]; measured 6e-4
