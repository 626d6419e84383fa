"""The warm start of an articulated vehicle's arm: from the point-mass MILP's base path
and the points it planned for the arm's frames (`milp`, the base plus a bounded offset),
the joint angles and yaw that put the frames there (inverse kinematics), the joint rates
and accelerations by differences, and the rotor forces that hold each configuration still
(Pinocchio's RNEA); docs/vehicles.md, "Articulated vehicles".

The inverse kinematics is a bounded least-squares problem per sample, solved for every
sample at once by damped Gauss-Newton (Levenberg-Marquardt, the Jacobian by forward
differences, steps clipped into the joint limits): per sample k, with the base at p_k and
level as the start (roll, pitch of x_0), the unknowns (yaw_k, q_k) minimise

    sum_f |p_k + R(eta_k) o_f(q_k) - target_f,k|^2
        + YAW_WEIGHT^2 (yaw_k - course yaw_k)^2 + REST_WEIGHT^2 |q_k - q_rest|^2

within the joint limits: the yaw turns the arm towards the targets (the MILP's offset may
point anywhere horizontally) and otherwise follows the course; the rest term picks one of
an arm's redundant solutions. The targets need not be reachable (the MILP's polytope is an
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

YAW_WEIGHT = 0.01  # [m/rad] pull of the course's yaw in the inverse kinematics
REST_WEIGHT = 0.01  # [m/rad] pull of the rest angles in the inverse kinematics
IK_ITERATIONS = 100  # damped Gauss-Newton steps at most
IK_STEP = 1e-7  # [rad] finite-difference step of the Jacobian
IK_TOLERANCE = 1e-9  # [rad] a largest step this small ends the iterations
IK_STARTS = (0.25, 0.75)  # more starts: these fractions of each joint's range (a grid)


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
        The states with yaw (`reach`'s, unwrapped along the path from x_0's), joint angles
        (`reach`), joint rates and body yaw rate by differences (0 at both ends: the plan
        starts and ends at rest), rotor forces holding each configuration
        (`holding_forces`), and the inputs: rotor-force rates and joint accelerations by
        differences.
    """
    layout = vehicle.layout
    states = states.copy()
    yaw, angles = reach(vehicle, states, points)
    # the IK's yaw is a heading, defined up to 2 pi: a jump of 2 pi between samples would
    # become a 31 rad/s yaw rate in the differences below (and a turn the NLP must undo)
    states[5, 1:] = yaw[1:]
    states[5] = np.unwrap(states[5])
    states[layout.joint_angles, 1:] = angles[:, 1:]
    rates = np.gradient(states[layout.joint_angles], step, axis=1)
    limits = np.array([joint.velocity for joint in vehicle.joints])[:, None]
    rates = np.clip(rates, -limits, limits)
    rates[:, [0, -1]] = 0.0
    states[layout.joint_rates] = rates
    states[layout.omega.start + 2, 1:-1] = np.gradient(states[5], step)[1:-1]
    forces = holding_forces(vehicle, states)
    states[layout.rotor_forces, 1:] = np.clip(forces[:, 1:], vehicle.force_min,
                                              vehicle.force_max)
    inputs = np.zeros((layout.input_size, states.shape[1] - 1))
    inputs[layout.rotor_force_rates] = np.diff(states[layout.rotor_forces], axis=1) / step
    inputs[layout.joint_accelerations] = np.diff(rates, axis=1) / step
    return states, inputs


def reach(vehicle: ArticulatedVehicle, states: np.ndarray, points: Mapping[str, np.ndarray]
          ) -> tuple[np.ndarray, np.ndarray]:
    """(yaw (N+1,) [rad], joint angles (n_j, N+1) [rad]): the inverse kinematics of the
    module docstring, per sample the best of the solves started from ``states``' own yaw
    and joint angles and from the `IK_STARTS` grid of the joint box (an arm's IK has
    several branches, elbow up and down, and a branch can stall at a joint limit)."""
    layout = vehicle.layout
    L = states.shape[1]
    frames = {point.name: point for point in vehicle.arm_frames}
    lower = np.array([joint.lower for joint in vehicle.joints])
    upper = np.array([joint.upper for joint in vehicle.joints])
    grid = np.meshgrid(*(lo + np.array(IK_STARTS) * (hi - lo) for lo, hi in zip(
        lower, upper, strict=True)), indexing="ij")
    starts = [states[layout.joint_angles], *(
        np.repeat(np.array(angles)[:, None], L, axis=1)
        for angles in zip(*(axis.ravel() for axis in grid), strict=True))]
    S = len(starts)
    # every start is one more block of samples of one batched problem
    problem = _Reach(
        vehicle, [(frames[name], np.tile(np.asarray(target, dtype=float), S))
                  for name, target in points.items()],
        np.tile(states[layout.position], S), np.tile(states[3:5], S),
        np.tile(states[5:6], S))
    z, cost = problem.solve(np.vstack([np.tile(states[5:6], S), np.hstack(starts)]))
    best = np.argmin(cost.reshape(S, L), axis=0)
    chosen = z.reshape(z.shape[0], S, L)[:, best, np.arange(L)]
    return chosen[0], chosen[1:]


class _Reach:
    """The batched inverse-kinematics problem of `reach` over B samples: the base's
    positions (3, B), roll and pitch (2, B), the course's yaw (1, B) and the targets
    (3, B) of each frame."""

    def __init__(self, vehicle: ArticulatedVehicle, targets: list, base: np.ndarray,
                 tilt: np.ndarray, course: np.ndarray):
        self.targets, self.base, self.tilt, self.course = targets, base, tilt, course
        self.names = [joint.name for joint in vehicle.joints]
        self.rest = np.array(vehicle.rest_angles)[:, None]
        self.lower = np.array([-np.inf, *(joint.lower for joint in vehicle.joints)])[:, None]
        self.upper = np.array([np.inf, *(joint.upper for joint in vehicle.joints)])[:, None]

    def residuals(self, z: np.ndarray, columns: np.ndarray | slice = slice(None)
                  ) -> np.ndarray:
        """The residuals (m, b) at z = (yaw, angles) (1 + n_j, b) of the samples
        ``columns`` (b of the B)."""
        euler = np.vstack([self.tilt[:, columns], z[:1]])
        angles = {name: z[1 + i] for i, name in enumerate(self.names)}
        rows = [self.base[:, columns] + arm_offsets(point, angles, euler) - target[:, columns]
                for point, target in self.targets]
        return np.vstack([*rows, YAW_WEIGHT * (z[:1] - self.course[:, columns]),
                          REST_WEIGHT * (z[1:] - self.rest)])

    def solve(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Damped Gauss-Newton from z (1 + n_j, B), steps clipped into the joint limits,
        each sample until its largest (clipped) step is below `IK_TOLERANCE`; (z, cost (B,))
        at the end."""
        z = np.clip(z, self.lower, self.upper)
        r = self.residuals(z)
        cost = np.sum(r**2, axis=0)
        damping = np.full(z.shape[1], 1e-3)
        active = np.arange(z.shape[1])  # the samples still iterating
        for _ in range(IK_ITERATIONS):
            za, ra = z[:, active], r[:, active]
            n, b = za.shape
            # the forward differences of every unknown in one batched evaluation
            shifted = np.hstack([za + IK_STEP * unit[:, None] for unit in np.eye(n)])
            J = ((self.residuals(shifted, np.tile(active, n)).reshape(-1, n, b)
                  - ra[:, None, :]) / IK_STEP).transpose(2, 0, 1)  # (b, m, n)
            normal = J.transpose(0, 2, 1) @ J + damping[active, None, None] * np.eye(n)
            gradient = np.einsum("bmi,mb->bi", J, ra)
            step = -np.linalg.solve(normal, gradient[..., None])[..., 0].T
            trial = np.clip(za + step, self.lower, self.upper)
            trial_r = self.residuals(trial, active)
            trial_cost = np.sum(trial_r**2, axis=0)
            better = trial_cost < cost[active]
            improved = active[better]
            z[:, improved], r[:, improved] = trial[:, better], trial_r[:, better]
            cost[improved] = trial_cost[better]
            damping[active] = np.where(better, damping[active] / 3.0, damping[active] * 4.0)
            # a step clipped at a joint limit moves nothing there: that is converged too
            active = active[np.max(np.abs(trial - za), axis=0) >= IK_TOLERANCE]
            if active.size == 0:
                break
        return z, cost


def holding_forces(vehicle: ArticulatedVehicle, states: np.ndarray) -> np.ndarray:
    """The rotor forces [N] (N_p, N+1) that hold each column's configuration still (zero
    velocities and accelerations): Pinocchio's RNEA on the tree gives the root's wrench;
    the rotor forces are the least-squares solution of allocation @ xi = that wrench (exact
    when the allocation has full rank, as a tilted hexarotor's)."""
    layout = vehicle.layout
    model = _tree_model(vehicle)
    data = model.createData()
    allocation = allocation_matrix(vehicle)  # type: ignore[arg-type]
    zero = np.zeros(model.nv)
    forces = []
    for x in states.T:
        roll, pitch, yaw = x[layout.euler]
        quaternion = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_quat()  # x y z w
        q = np.concatenate([x[layout.position], quaternion, x[layout.joint_angles]])
        tau = pinocchio.rnea(model, data, q, zero, zero)
        forces.append(np.linalg.lstsq(allocation, tau[:6], rcond=None)[0])
    return np.array(forces).T


@lru_cache(maxsize=4)
def _tree_model(vehicle: ArticulatedVehicle) -> pinocchio.Model:
    return tree_model(vehicle)
