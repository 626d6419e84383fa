"""The simulated articulated multirotor (a multirotor with an arm): ``pinocchio.aba`` on the
URDF's whole model (free-flyer root link + the arm's revolute joints), rotor lag and
saturation as `plant.Plant`, joint torques saturated at the URDF's effort limits, rigid
joint stops at the angle limits, the same semi-implicit Euler step on the Lie group.

State, as `compiler.vehicles.articulated` (the planner's)::

    x = (p, eta, v, omega, q, q_dot, xi)    p, v: the ROOT LINK's origin, world; omega body

The flight loop's monitor, envelope and recorded rows read the base part in the rigid
layout, ``(p, eta, v, omega, xi)`` (`ArticulatedPlant.paper_state`); the arm's ``(q,
q_dot)`` is `ArticulatedPlant.joint_state`.

At a joint limit the joint meets a rigid, inelastic stop: the angle is held at the limit
and the rate away from the range is removed by the stop's impulse, which acts on the whole
tree (``dv = M^-1 S^T lambda`` with ``lambda`` making the outward rates zero), so the
base feels the arm's stop as a real arm's would. The URDF's velocity limit is the servo's
and is the controller's to respect; the plant does not clip rates.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio

from stlmission.compiler.vehicles.articulated import ArticulatedVehicle, tree_model
from stlmission.compiler.vehicles.multirotor import allocation_matrix
from stlmission.runtime.config import PlantConfig
from stlmission.runtime.plant import (
    FreeFlyerPlant,
    PlantState,
    euler_from_rotation,
    quaternion_from_rotation,
    rotation_from_euler,
    rotation_from_quaternion,
)

__all__ = ["ArticulatedPlant", "articulated_state", "from_articulated_state"]


def articulated_state(state: PlantState, n_joints: int) -> np.ndarray:
    """The planner's ``x = (p, eta, v_world, omega, q, q_dot, xi)`` of a plant state
    (configuration (7 + n_j,), velocity (6 + n_j,), rotor forces)."""
    R = rotation_from_quaternion(state.q[3:7])
    return np.concatenate([state.q[:3], euler_from_rotation(R), R @ state.v[:3],
                           state.v[3:6], state.q[7:7 + n_joints], state.v[6:6 + n_joints],
                           state.xi])


def from_articulated_state(x: np.ndarray, n_joints: int) -> PlantState:
    """The plant state of the planner's state ``x`` (inverse of `articulated_state`)."""
    x = np.asarray(x, dtype=float)
    R = rotation_from_euler(x[3:6])
    arm = slice(12, 12 + n_joints)
    rates = slice(12 + n_joints, 12 + 2 * n_joints)
    q = np.concatenate([x[:3], quaternion_from_rotation(R), x[arm]])
    v = np.concatenate([R.T @ x[6:9], x[9:12], x[rates]])
    return PlantState(q, v, x[12 + 2 * n_joints:].copy())


class ArticulatedPlant(FreeFlyerPlant):
    """An articulated multirotor integrated with Pinocchio's ABA over the tree (see the
    module docstring); the interface of `plant.Plant` with commands ``(xi_cmd [N],
    joint torques [N m])``.

    Args:
        vehicle: The articulated vehicle (its URDF, rotors about the root link's origin).
        config: ``[plant]`` settings: ``step`` [s], ``rotor_time_constant`` [s].
        state: Initial state (default: at rest at the origin, level, arm at zero angles,
            rotors at zero).
    """

    def __init__(self, vehicle: ArticulatedVehicle, config: PlantConfig,
                 state: PlantState | None = None):
        self.vehicle = vehicle
        self.config = config
        self.model = tree_model(vehicle)
        self.data = self.model.createData()
        self.G = allocation_matrix(vehicle)  # type: ignore[arg-type]  # about the root origin
        self.n_joints = vehicle.n_joints
        self.effort = np.array([joint.effort for joint in vehicle.joints])
        self.lower = np.array([joint.lower for joint in vehicle.joints])
        self.upper = np.array([joint.upper for joint in vehicle.joints])
        self.mass = float(sum(inertia.mass for inertia in self.model.inertias[1:]))
        self.step_size = config.step
        self._lag = 1.0 - math.exp(-config.step / config.rotor_time_constant)
        self.state = state.copy() if state is not None else PlantState(
            pinocchio.neutral(self.model), np.zeros(self.model.nv), np.zeros(vehicle.n_rotors))
        self.efficiency = np.ones(vehicle.n_rotors)
        self.time = 0.0
        self.applied_torque = np.zeros(self.n_joints)  # [N m] after saturation, last step

    def saturate(self, command: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotor commands clipped to [force_min, force_max] [N] and joint torques to
        [-effort, effort] [N m]."""
        n = self.vehicle.n_rotors
        return (np.clip(command[:n], self.vehicle.force_min, self.vehicle.force_max),
                np.clip(command[n:n + self.n_joints], -self.effort, self.effort))

    def center_of_mass(self) -> tuple[np.ndarray, np.ndarray]:
        """The tree's CoM [m] and its velocity [m/s], both world."""
        pinocchio.centerOfMass(self.model, self.data, self.state.q, self.state.v)
        return self.data.com[0].copy(), self.data.vcom[0].copy()

    def _external(self, q: np.ndarray, force_world: np.ndarray | None,
                  torque_body: np.ndarray | None) -> np.ndarray:
        """The generalized force (nv,) of a world force [N] through the tree's CoM and a
        body torque [N m] on the root link."""
        external = np.zeros(self.model.nv)
        if force_world is not None:
            R = rotation_from_quaternion(q[3:7])
            com = pinocchio.centerOfMass(self.model, self.data, q)
            force_body = R.T @ np.asarray(force_world, dtype=float)
            external[:3] = force_body
            external[3:6] = np.cross(R.T @ (com - q[:3]), force_body)
        if torque_body is not None:
            external[3:6] += np.asarray(torque_body, dtype=float)
        return external

    def generalized_force(self, xi: np.ndarray, torque: np.ndarray) -> np.ndarray:
        """The actuation (nv,): the rotors' wrench on the root link ``G (e xi)`` (body
        frame, about its origin) and the joint torques [N m]."""
        return np.concatenate([self.G @ (self.efficiency * xi), torque])

    def accelerations(self, state: PlantState, torque: np.ndarray,
                      force_world: np.ndarray | None = None,
                      torque_body: np.ndarray | None = None) -> np.ndarray:
        """``pinocchio.aba`` (nv,) at ``state`` with its rotor forces and the joint
        ``torque`` [N m] (not saturated here): the root's spatial acceleration (body frame)
        and the joint accelerations [rad/s^2]."""
        tau = self.generalized_force(state.xi, torque) + self._external(
            state.q, force_world, torque_body)
        return pinocchio.aba(self.model, self.data, state.q, state.v, tau)

    def apply_impulse(self, linear: np.ndarray, angular: np.ndarray | None = None) -> None:
        """An instantaneous impulse: linear [N s] in the world frame through the tree's CoM,
        angular [N m s] in the body frame on the root link; ``dv = M^-1 J^T impulse``."""
        impulse = self._external(self.state.q, np.asarray(linear, dtype=float),
                                 None if angular is None else np.asarray(angular, dtype=float))
        M = pinocchio.crba(self.model, self.data, self.state.q)
        M = np.triu(M) + np.triu(M, 1).T  # crba fills the upper triangle
        self.state.v = self.state.v + np.linalg.solve(M, impulse)

    def step(self, command: np.ndarray, force_world: np.ndarray | None = None,
             torque_body: np.ndarray | None = None, steps: int = 1) -> None:
        """Advance ``steps`` fixed steps with the commands and disturbances held.

        Args:
            command: ``(xi_cmd [N] (N_p,), joint torques [N m] (n_j,))``; saturated here.
            force_world: External force through the tree's CoM [N], world (default none).
            torque_body: External torque on the root link [N m], body (default none).
            steps: Number of steps of ``config.step`` [s].
        """
        xi_cmd, torque = self.saturate(np.asarray(command, dtype=float))
        self.applied_torque = torque
        state, dt = self.state, self.step_size
        for _ in range(steps):
            state.xi += (xi_cmd - state.xi) * self._lag
            a = self.accelerations(state, torque, force_world, torque_body)
            state.v = state.v + a * dt
            state.q = pinocchio.integrate(self.model, state.q, state.v * dt)
            self._stop_at_limits()
            self.time += dt

    def _stop_at_limits(self) -> None:
        """The rigid joint stops of the module docstring."""
        state = self.state
        angles, rates = state.q[7:], state.v[6:]
        low, high = angles < self.lower, angles > self.upper
        if not (low.any() or high.any()):
            return
        state.q[7:] = np.clip(angles, self.lower, self.upper)
        outward = np.flatnonzero((low & (rates < 0.0)) | (high & (rates > 0.0)))
        if not outward.size:
            return
        columns = 6 + outward
        M_inv = pinocchio.computeMinverse(self.model, self.data, state.q)
        M_inv = np.triu(M_inv) + np.triu(M_inv, 1).T
        impulse = -np.linalg.solve(M_inv[np.ix_(columns, columns)], state.v[columns])
        state.v = state.v + M_inv[:, columns] @ impulse

    def paper_state(self) -> np.ndarray:
        """The base's state in the rigid layout ``(p, eta, v_world, omega, xi)`` (the root
        link's): what the flight loop's monitor and envelope read."""
        x = articulated_state(self.state, self.n_joints)
        return np.concatenate([x[:12], x[12 + 2 * self.n_joints:]])

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The arm's angles [rad] and rates [rad/s]."""
        return self.state.q[7:].copy(), self.state.v[6:].copy()

    def articulated_state(self) -> np.ndarray:
        """The planner's x (see `articulated_state`)."""
        return articulated_state(self.state, self.n_joints)
