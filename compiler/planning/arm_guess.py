"""The warm start of an articulated vehicle's arm: from the point-mass MILP's base path
and the points it planned for the arm's frames (`milp`, the base plus a bounded offset),
the joint angles and yaw that put the frames there (inverse kinematics), the joint rates
by differences, and the rotor forces and joint torques that hold each configuration still
(Pinocchio's RNEA); docs/vehicles.md, "Articulated vehicles".

The inverse kinematics is a bounded least-squares problem per sample, solved for every
sample at once by damped Gauss-Newton (Levenberg-Marquardt, the Jacobian by forward
differences, steps clipped into the joint limits): per sample k, with the base at p_k and
level as the start (roll, pitch of x_0), the unknowns (yaw_k, q_k) minimise

    sum_f |p_k + R(eta_k) o_f(q_k) - target_f,k|^2
        + YAW_WEIGHT^2 (yaw_k - course yaw_k)^2 + REST_WEIGHT^2 |q_k - q_rest|^2

within the joint limits: the yaw turns the arm towards the targets (the MILP's offset may
point anywhere horizontally) and otherwise follows the course; the rest term picks one of
an arm's redundant solutions. The targets need not be reachable (the MILP's box is an
outer bound): the least-squares point is the guess.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import lru_cache

import numpy as np
import pinocchio
from scipy.spatial.transform import Rotation

from stlmission.compiler.vehicles.arm_reach import arm_offsets
from stlmission.compiler.vehicles.articulated import ArticulatedVehicle, tree_model
from stlmission.compiler.vehicles.multirotor import allocation_matrix

YAW_WEIGHT = 0.05  # [m/rad] pull of the course's yaw in the inverse kinematics
REST_WEIGHT = 0.01  # [m/rad] pull of the rest angles in the inverse kinematics
IK_ITERATIONS = 100  # damped Gauss-Newton steps at most
IK_STEP = 1e-7  # [rad] finite-difference step of the Jacobian
IK_TOLERANCE = 1e-9  # [rad] the largest accepted step that ends the iterations


def arm_guess(vehicle: ArticulatedVehicle, states: np.ndarray,
              points: Mapping[str, np.ndarray], step: float
              ) -> tuple[np.ndarray, np.ndarray]:
    """States (nx, N+1) and inputs (nu, N) of the arm's warm start.

    Args:
        vehicle: The articulated vehicle.
        states: The base's warm start (nx, N+1): positions, velocities and yaw along the
            course (`milp`), the arm at rest; column 0 is x_0 and is kept.
        points: Arm frame name -> its planned world positions [m] (3, N+1).
        step: The sample time [s].

    Returns:
        The states with yaw, joint angles (`reach`), joint rates and body yaw rate by
        differences (0 at both ends: the plan starts and ends at rest), rotor forces
        holding each configuration (`holding_wrench`), and the inputs: rotor-force rates
        by differences and the holding joint torques.
    """
    layout = vehicle.layout
    states = states.copy()
    yaw, angles = reach(vehicle, states, points)
    states[5, 1:] = yaw[1:]
    states[layout.joint_angles, 1:] = angles[:, 1:]
    rates = np.gradient(states[layout.joint_angles], step, axis=1)
    limits = np.array([joint.velocity for joint in vehicle.joints])[:, None]
    rates = np.clip(rates, -limits, limits)
    rates[:, [0, -1]] = 0.0
    states[layout.joint_rates] = rates
    states[layout.omega.start + 2, 1:-1] = np.gradient(states[5], step)[1:-1]
    forces, torques = holding_wrench(vehicle, states)
    states[layout.rotor_forces, 1:] = np.clip(forces[:, 1:], vehicle.force_min,
                                              vehicle.force_max)
    inputs = np.zeros((layout.input_size, states.shape[1] - 1))
    inputs[layout.rotor_force_rates] = np.diff(states[layout.rotor_forces], axis=1) / step
    effort = np.array([joint.effort for joint in vehicle.joints])[:, None]
    inputs[layout.joint_torques] = np.clip(torques[:, :-1], -effort, effort)
    return states, inputs


def reach(vehicle: ArticulatedVehicle, states: np.ndarray, points: Mapping[str, np.ndarray]
          ) -> tuple[np.ndarray, np.ndarray]:
    """(yaw (N+1,) [rad], joint angles (n_j, N+1) [rad]): the inverse kinematics of the
    module docstring, started from ``states``' yaw and joint angles."""
    layout = vehicle.layout
    frames = {point.name: point for point in vehicle.arm_frames}
    targets = [(frames[name], np.asarray(target, dtype=float)) for name, target in points.items()]
    names = [joint.name for joint in vehicle.joints]
    rest = np.array(vehicle.rest_angles)[:, None]
    course = states[5:6].copy()
    base, tilt = states[layout.position], states[3:5]
    lower = np.array([-np.inf, *(joint.lower for joint in vehicle.joints)])[:, None]
    upper = np.array([np.inf, *(joint.upper for joint in vehicle.joints)])[:, None]

    def residuals(z: np.ndarray) -> np.ndarray:  # z (1 + n_j, L): yaw, angles -> (m, L)
        euler = np.vstack([tilt, z[:1]])
        angles = {name: z[1 + i] for i, name in enumerate(names)}
        rows = [base + arm_offsets(point, angles, euler) - target for point, target in targets]
        return np.vstack([*rows, YAW_WEIGHT * (z[:1] - course), REST_WEIGHT * (z[1:] - rest)])

    z = np.clip(np.vstack([course, states[layout.joint_angles]]), lower, upper)
    r = residuals(z)
    cost = np.sum(r**2, axis=0)
    damping = np.full(z.shape[1], 1e-3)
    for _ in range(IK_ITERATIONS):
        jacobian = np.stack([(residuals(z + IK_STEP * unit[:, None]) - r) / IK_STEP
                             for unit in np.eye(z.shape[0])], axis=-1)  # (m, L, 1 + n_j)
        J = jacobian.transpose(1, 0, 2)  # (L, m, 1 + n_j)
        normal = J.transpose(0, 2, 1) @ J + damping[:, None, None] * np.eye(z.shape[0])
        gradient = np.einsum("lmi,ml->li", J, r)
        step = -np.linalg.solve(normal, gradient[..., None])[..., 0].T
        trial = np.clip(z + step, lower, upper)
        trial_r = residuals(trial)
        trial_cost = np.sum(trial_r**2, axis=0)
        better = trial_cost < cost
        z[:, better], r[:, better], cost[better] = trial[:, better], trial_r[:, better], \
            trial_cost[better]
        damping = np.where(better, damping / 3.0, damping * 4.0)
        if np.max(np.abs(trial - z)) < IK_TOLERANCE:
            break
    return z[0], z[1:]


def holding_wrench(vehicle: ArticulatedVehicle, states: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(rotor forces [N] (N_p, N+1), joint torques [N m] (n_j, N+1)) that hold each
    column's configuration still (zero velocities and accelerations): Pinocchio's RNEA on
    the tree gives the root's wrench and the joints' torques; the rotor forces are the
    least-squares solution of allocation @ xi = that wrench (exact when the allocation has
    full rank, as a tilted hexarotor's)."""
    layout = vehicle.layout
    model = _tree_model(vehicle)
    data = model.createData()
    allocation = allocation_matrix(vehicle)  # type: ignore[arg-type]
    zero = np.zeros(model.nv)
    forces, torques = [], []
    for x in states.T:
        roll, pitch, yaw = x[layout.euler]
        quaternion = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_quat()  # x y z w
        q = np.concatenate([x[layout.position], quaternion, x[layout.joint_angles]])
        tau = pinocchio.rnea(model, data, q, zero, zero)
        forces.append(np.linalg.lstsq(allocation, tau[:6], rcond=None)[0])
        torques.append(np.array(tau[6:]))
    return np.array(forces).T, np.array(torques).T


@lru_cache(maxsize=4)
def _tree_model(vehicle: ArticulatedVehicle) -> pinocchio.Model:
    return tree_model(vehicle)
