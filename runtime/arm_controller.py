"""Tracking controller of an articulated multirotor: the base's cascaded position /
geometric attitude controller (`controller.TrackingController`, on the root link) and the
arm's computed-torque joint control, coupled through Pinocchio's inverse dynamics of the
whole tree (``docs/runtime.md``, "Articulated vehicles").

Per control period, with the reference ``(x*, u*)`` of the base and ``(q*, q_dot*, tau*)``
of the arm:

1. the reference's accelerations ``a*`` (root spatial acceleration, body frame, and joint
   accelerations) are ``pinocchio.aba`` at the reference with its rotor wrench ``G xi*``
   and joint torques ``tau*`` (zero past the plan's end, where the reference rests);
2. ``pinocchio.rnea`` of the tree at the reference's base pose and twist with the MEASURED
   arm ``(q, q_dot)`` and the accelerations ``a*`` plus the joints' PD, ``q_dd* +
   w^2 (q* - q) + 2 zeta w (q_dot* - q_dot)`` (``[arm]``), gives both the joint torques
   (gravity compensation, the plan's ``tau*`` as feed-forward when on the reference, and
   the PD scaled by the arm's inertia) and the base wrench that motion needs: the arm's
   reaction on the body. On the reference it equals ``(G xi*, tau*)``;
3. that base wrench replaces ``G xi*`` as the base controller's feed-forward; its
   force observer sees the tree's CoM velocity (the arm's motion moves the root without
   any external force) with the total mass.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio

from stlmission.compiler.vehicles.articulated import ArticulatedVehicle
from stlmission.compiler.vehicles.multirotor import Vehicle
from stlmission.runtime.articulated_plant import articulated_model
from stlmission.runtime.config import ArmConfig, ControllerConfig
from stlmission.runtime.controller import TrackingController
from stlmission.runtime.joint_reference import JointSamples
from stlmission.runtime.plant import quaternion_from_rotation, rotation_from_euler

__all__ = ["ArmController"]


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
        self.model = articulated_model(vehicle)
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

    def feedforward(self, x_ref: np.ndarray, q: np.ndarray, qd: np.ndarray,
                    joints: JointSamples, row: int) -> tuple[np.ndarray, np.ndarray]:
        """Steps 1 and 2 of the module docstring: the base wrench [N, N m] (root link's
        body frame, about its origin) and the joint torques [N m] (not saturated) for the
        measured arm ``(q, qd)`` and the reference (``x_ref``, ``joints`` at ``row``)."""
        model, data, n = self.model, self.data, self.n
        R_ref = rotation_from_euler(x_ref[3:6])
        pose = np.concatenate([x_ref[0:3], quaternion_from_rotation(R_ref)])
        twist = np.concatenate([R_ref.T @ x_ref[6:9], x_ref[9:12]])
        if joints.resting[row]:
            a_ref = np.zeros(model.nv)
        else:
            a_ref = pinocchio.aba(
                model, data, np.concatenate([pose, joints.q[row]]),
                np.concatenate([twist, joints.qd[row]]),
                np.concatenate([self.base.G @ x_ref[12:12 + n], joints.tau[row]]))
        w, zeta = self.arm.joint_frequency, self.arm.joint_damping
        a = a_ref.copy()
        a[6:] += w * w * (joints.q[row] - q) + 2.0 * zeta * w * (joints.qd[row] - qd)
        tau = pinocchio.rnea(model, data, np.concatenate([pose, q]),
                             np.concatenate([twist, qd]), a)
        return tau[:6], tau[6:]

    def command(self, x: np.ndarray, q: np.ndarray, qd: np.ndarray, com_velocity: np.ndarray,
                x_ref: np.ndarray, u_ref: np.ndarray, joints: JointSamples, row: int,
                dt: float, assumed_force: np.ndarray | None = None) -> np.ndarray:
        """The commands for one control period.

        Args:
            x: Measured base state, rigid layout (p, eta, v_world, omega_body, xi) of the
                root link.
            q, qd: Measured joint angles [rad] and rates [rad/s].
            com_velocity: Measured velocity of the tree's CoM [m/s, world].
            x_ref, u_ref: The base's reference state and rotor force rates [N/s].
            joints, row: The arm's reference samples and this period's row.
            dt: Control period [s].
            assumed_force: As `TrackingController.command`.

        Returns:
            ``(xi_cmd [N] (N_p,), joint torques [N m] (n_j,))``: rotor forces within the
            force limits, torques within the joints' efforts.
        """
        n = self.n
        wrench_ref, torque = self.feedforward(x_ref, q, qd, joints, row)
        R = rotation_from_euler(x[3:6])
        disturbance = self.base.observer.update(com_velocity, R, x[12:12 + n], dt)
        force_body, moment = self.base.body_wrench(x, x_ref, wrench_ref, disturbance, dt,
                                                   assumed_force)
        xi = self.base.allocate(force_body, moment, self.base.rotor_time_constant
                                * np.asarray(u_ref, dtype=float))
        return np.concatenate([xi, np.clip(torque, -self.effort, self.effort)])
