"""Tracking controller of an articulated multirotor: the base's cascaded position /
geometric attitude controller (`controller.TrackingController`, on the root link) and the
arm's computed-torque joint control, coupled through Pinocchio's inverse dynamics of the
whole tree (``docs/runtime.md``, "Articulated vehicles").

Per control period, with the reference ``(x*, u*)`` of the base and ``(q*, q_dot*, tau*)``
of the arm:

1. the reference's accelerations ``a*`` (root spatial acceleration, body frame, and joint
   accelerations), by ``[arm] feedforward``: "motion" (default) differences the
   reference's own velocities over the period (`motion_acceleration`), whatever its inputs
   say; "inputs" is ``pinocchio.aba`` at the reference with the plan's rotor wrench
   ``G xi*`` and joint torques ``tau*`` (`ArmController.input_acceleration`), exact for a
   plan of the same model and wrong for one that is not (a stand-in with zero torques
   drops the arm in ``a*``); both are zero past the plan's end, where the reference rests;
2. ``pinocchio.rnea`` of the tree at the reference's base pose and twist with the MEASURED
   arm ``(q, q_dot)`` and the accelerations ``a*`` plus the joints' PD, ``q_dd* +
   w^2 (q* - q) + 2 zeta w (q_dot* - q_dot)`` (``[arm]``), gives both the joint torques
   (gravity compensation, the plan's ``tau*`` as feed-forward when on the reference, and
   the PD scaled by the arm's inertia) and the base wrench that motion needs: the arm's
   reaction on the body. On a consistent reference it is ``(G xi*, tau*)`` (exactly with
   "inputs");
3. that base wrench replaces ``G xi*`` as the base controller's feed-forward; its
   force observer sees the tree's CoM velocity (the arm's motion moves the root without
   any external force) with the total mass.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio

from stlmission.compiler.vehicles.articulated import ArticulatedVehicle, tree_model
from stlmission.compiler.vehicles.multirotor import Vehicle
from stlmission.runtime.config import ArmConfig, ControllerConfig
from stlmission.runtime.controller import TrackingController
from stlmission.runtime.joint_reference import JointSamples
from stlmission.runtime.plant import quaternion_from_rotation, rotation_from_euler

__all__ = ["ArmController", "motion_acceleration"]


class ArmController:
    """The controller of the module docstring.

    Args:
        vehicle: The articulated vehicle.
        locked: The rigid vehicle of its arm locked at the plan's start angles
            (`articulated.locked_vehicle`): total mass and inertia, which scale the base's
            feedback.
        config: ``[controller]`` gains and period; arm: ``[arm]`` joint gains.
        rotor_time_constant: tau [s] of the plant's rotor lag, for the lag feed-forward.
    """

    def __init__(self, vehicle: ArticulatedVehicle, locked: Vehicle, config: ControllerConfig,
                 arm: ArmConfig, rotor_time_constant: float):
        self.vehicle = vehicle
        self.arm = arm
        self.model = tree_model(vehicle)
        self.data = self.model.createData()
        # the base controller allocates about the root link's origin, where the plant's
        # rotor wrench and the rnea feed-forward are taken
        self.base = TrackingController(dataclasses.replace(locked, rotors=vehicle.rotors),
                                       config, rotor_time_constant)
        self.n = vehicle.n_rotors
        self.effort = np.array([joint.effort for joint in vehicle.joints])

    @property
    def force_estimate(self) -> np.ndarray:
        """The observer's current estimate of the external force [N, world]."""
        return self.base.force_estimate

    def reset(self) -> None:
        """Forget the integral of the position error and the force estimate."""
        self.base.reset()

    def input_acceleration(self, x_ref: np.ndarray, joints: JointSamples, row: int
                           ) -> np.ndarray:
        """``[arm] feedforward = "inputs"``: the reference's generalized acceleration (nv,)
        (root spatial acceleration, body frame; joint accelerations) as ``pinocchio.aba``
        at the reference with the plan's rotor wrench ``G xi*`` and joint torques
        ``tau*``; zero where the reference rests."""
        if joints.resting[row]:
            return np.zeros(self.model.nv)
        pose, twist = _root(x_ref)
        return pinocchio.aba(self.model, self.data, np.concatenate([pose, joints.q[row]]),
                             np.concatenate([twist, joints.qd[row]]),
                             np.concatenate([self.base.G @ x_ref[12:12 + self.n],
                                             joints.tau[row]]))

    def feedforward(self, x_ref: np.ndarray, q: np.ndarray, qd: np.ndarray,
                    joints: JointSamples, row: int, acceleration: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
        """Step 2 of the module docstring: the base wrench [N, N m] (root link's body
        frame, about its origin) and the joint torques [N m] (not saturated) for the
        measured arm ``(q, qd)``, the reference (``x_ref``, ``joints`` at ``row``) and its
        generalized ``acceleration`` (nv,)."""
        pose, twist = _root(x_ref)
        w, zeta = self.arm.joint_frequency, self.arm.joint_damping
        a = np.array(acceleration, dtype=float)
        a[6:] += w * w * (joints.q[row] - q) + 2.0 * zeta * w * (joints.qd[row] - qd)
        tau = pinocchio.rnea(self.model, self.data, np.concatenate([pose, q]),
                             np.concatenate([twist, qd]), a)
        return tau[:6], tau[6:]

    def command(self, x: np.ndarray, q: np.ndarray, qd: np.ndarray, com_velocity: np.ndarray,
                x_ref: np.ndarray, u_ref: np.ndarray, joints: JointSamples, row: int,
                acceleration: np.ndarray, dt: float,
                assumed_force: np.ndarray | None = None) -> np.ndarray:
        """The commands for one control period.

        Args:
            x: Measured base state, rigid layout (p, eta, v_world, omega_body, xi) of the
                root link.
            q, qd: Measured joint angles [rad] and rates [rad/s].
            com_velocity: Measured velocity of the tree's CoM [m/s, world].
            x_ref, u_ref: The base's reference state and rotor force rates [N/s].
            joints, row: The arm's reference samples and this period's row.
            acceleration: The reference's generalized acceleration (nv,): root spatial
                acceleration [m/s^2, rad/s^2] (body frame), joint accelerations [rad/s^2]
                (`input_acceleration` or `motion_acceleration`).
            dt: Control period [s].
            assumed_force: As `TrackingController.command`.

        Returns:
            ``(xi_cmd [N] (N_p,), joint torques [N m] (n_j,))``: rotor forces within the
            force limits, torques within the joints' efforts.
        """
        n = self.n
        wrench_ref, torque = self.feedforward(x_ref, q, qd, joints, row, acceleration)
        R = rotation_from_euler(x[3:6])
        disturbance = self.base.observer.update(com_velocity, R, x[12:12 + n], dt)
        force_body, moment = self.base.body_wrench(x, x_ref, wrench_ref, disturbance, dt,
                                                   assumed_force)
        xi = self.base.allocate(force_body, moment, self.base.rotor_time_constant
                                * np.asarray(u_ref, dtype=float))
        return np.concatenate([xi, np.clip(torque, -self.effort, self.effort)])


def _root(x_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The free flyer's configuration (p, quaternion xyzw) and body twist of a base state."""
    R = rotation_from_euler(x_ref[3:6])
    return (np.concatenate([x_ref[0:3], quaternion_from_rotation(R)]),
            np.concatenate([R.T @ x_ref[6:9], x_ref[9:12]]))


def motion_acceleration(x_ref: np.ndarray, x_next: np.ndarray, qd: np.ndarray,
                        qd_next: np.ndarray, period: float) -> np.ndarray:
    """``[arm] feedforward = "motion"``: the reference's generalized acceleration (nv,)
    over one control period from its own velocities at the period's start (``x_ref``,
    joint rates ``qd``) and end (``x_next``, ``qd_next``), ``period`` [s] apart: the
    root's world acceleration as Pinocchio's body spatial one, ``R^T v_dot - omega x
    v_body``, the body angular and the joint accelerations by differences."""
    R = rotation_from_euler(x_ref[3:6])
    v_body, omega = R.T @ x_ref[6:9], x_ref[9:12]
    v_dot = (x_next[6:9] - x_ref[6:9]) / period
    return np.concatenate([R.T @ v_dot - np.cross(omega, v_body),
                           (x_next[9:12] - omega) / period, (qd_next - qd) / period])
