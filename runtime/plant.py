"""The simulated vehicle: Pinocchio forward dynamics (``pinocchio.aba``), rotor lag and
saturation, integrated on SE(3) with a fixed step; the step-by-step scheme is in
``docs/runtime.md``. `paper_state` converts Pinocchio's free-flyer state to the paper's
``x = (p, eta, v_world, omega, xi)`` and `from_paper_state` back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio

from stlmission.compiler.vehicles.multirotor import Vehicle, allocation_matrix
from stlmission.compiler.vehicles.rigid_body import build_model
from stlmission.runtime.config import PlantConfig

__all__ = [
    "FreeFlyerPlant",
    "Plant",
    "PlantState",
    "euler_from_rotation",
    "from_paper_state",
    "paper_state",
    "quaternion_from_rotation",
    "rotation_from_euler",
    "rotation_from_quaternion",
]


def rotation_from_quaternion(quaternion: np.ndarray) -> np.ndarray:
    """Rotation matrix (body to world) of a unit quaternion in Pinocchio order (x, y, z, w)."""
    x, y, z, w = quaternion / np.linalg.norm(quaternion)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def quaternion_from_rotation(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of a rotation matrix (Shepperd's method), w >= 0."""
    trace = R[0, 0] + R[1, 1] + R[2, 2]
    if trace > 0.0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = np.array([(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s,
                      (R[1, 0] - R[0, 1]) / s, 0.25 * s])
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = np.array([0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s,
                      (R[2, 1] - R[1, 2]) / s])
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = np.array([(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s,
                      (R[0, 2] - R[2, 0]) / s])
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = np.array([(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s,
                      (R[1, 0] - R[0, 1]) / s])
    q /= np.linalg.norm(q)
    return -q if q[3] < 0.0 else q


def rotation_from_euler(eta: np.ndarray) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) for eta = (roll, pitch, yaw) [rad]."""
    cr, sr = math.cos(eta[0]), math.sin(eta[0])
    cp, sp = math.cos(eta[1]), math.sin(eta[1])
    cy, sy = math.cos(eta[2]), math.sin(eta[2])
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def euler_from_rotation(R: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) [rad], ZYX, of a rotation matrix; pitch in [-pi/2, pi/2]."""
    roll = math.atan2(R[2, 1], R[2, 2])
    pitch = -math.asin(max(-1.0, min(1.0, R[2, 0])))
    yaw = math.atan2(R[1, 0], R[0, 0])
    return np.array([roll, pitch, yaw])


@dataclass
class PlantState:
    """Pinocchio configuration q (7,), body twist v (6,), actual rotor forces xi (N_p,) [N]."""

    q: np.ndarray
    v: np.ndarray
    xi: np.ndarray

    def copy(self) -> PlantState:
        """An independent copy."""
        return PlantState(self.q.copy(), self.v.copy(), self.xi.copy())


def paper_state(state: PlantState) -> np.ndarray:
    """The paper's x = (p [m], eta [rad], v_world [m/s], omega_body [rad/s], xi [N])."""
    R = rotation_from_quaternion(state.q[3:7])
    return np.concatenate([state.q[:3], euler_from_rotation(R), R @ state.v[:3],
                           state.v[3:6], state.xi])


def from_paper_state(x: np.ndarray, n_rotors: int) -> PlantState:
    """The plant state of a paper state x (inverse of `paper_state`)."""
    x = np.asarray(x, dtype=float)
    R = rotation_from_euler(x[3:6])
    q = np.concatenate([x[:3], quaternion_from_rotation(R)])
    v = np.concatenate([R.T @ x[6:9], x[9:12]])
    return PlantState(q, v, x[12:12 + n_rotors].copy())


class FreeFlyerPlant:
    """What every plant on Pinocchio's free flyer has: ``state`` (`PlantState`, the free
    flyer's configuration first) and the clock ``time`` [s]."""

    state: PlantState
    time: float

    def set_state(self, state: PlantState, time: float | None = None) -> None:
        """Replace the state (copied); optionally the clock [s]."""
        self.state = state.copy()
        if time is not None:
            self.time = time

    def rotation(self) -> np.ndarray:
        """Current body-to-world rotation (the free flyer's)."""
        return rotation_from_quaternion(self.state.q[3:7])


class Plant(FreeFlyerPlant):
    """A multirotor integrated with Pinocchio's ABA (see the module docstring).

    Args:
        vehicle: The vehicle (mass, inertia, rotors, force limits).
        config: ``[plant]`` settings: ``step`` [s], ``rotor_time_constant`` [s].
        state: Initial state (default: at rest at the origin, level, rotors at zero).
    """

    def __init__(self, vehicle: Vehicle, config: PlantConfig, state: PlantState | None = None):
        self.vehicle = vehicle
        self.config = config
        self.model = build_model(vehicle)
        self.data = self.model.createData()
        self.G = allocation_matrix(vehicle)
        self.step_size = config.step
        self._lag = 1.0 - math.exp(-config.step / config.rotor_time_constant)
        n = vehicle.n_rotors
        self.state = state.copy() if state is not None else PlantState(
            pinocchio.neutral(self.model), np.zeros(6), np.zeros(n))
        self.efficiency = np.ones(n)
        self.time = 0.0

    def saturate(self, xi_cmd: np.ndarray) -> np.ndarray:
        """Rotor commands clipped to [force_min, force_max] [N]."""
        return np.clip(xi_cmd, self.vehicle.force_min, self.vehicle.force_max)

    def apply_impulse(self, linear: np.ndarray, angular: np.ndarray | None = None) -> None:
        """An instantaneous impulse: linear [N s] in the world frame through the CoM, angular
        [N m s] in the body frame; changes the velocity by m^-1 J_lin and J^-1 J_ang."""
        R = self.rotation()
        self.state.v[:3] += R.T @ np.asarray(linear, dtype=float) / self.vehicle.mass
        if angular is not None:
            self.state.v[3:6] += np.linalg.solve(self.vehicle.inertia_matrix,
                                                 np.asarray(angular, dtype=float))

    def step(self, xi_cmd: np.ndarray, force_world: np.ndarray | None = None,
             torque_body: np.ndarray | None = None, steps: int = 1) -> None:
        """Advance ``steps`` fixed steps with the rotor commands and disturbances held.

        Args:
            xi_cmd: Commanded rotor forces [N], shape (N_p,); saturated here.
            force_world: External force on the CoM [N], world frame (default none).
            torque_body: External torque [N m], body frame (default none).
            steps: Number of steps of ``config.step`` [s].
        """
        command = self.saturate(np.asarray(xi_cmd, dtype=float))
        state, model, data, dt = self.state, self.model, self.data, self.step_size
        external = np.zeros(6)
        for _ in range(steps):
            state.xi += (command - state.xi) * self._lag
            tau = self.G @ (self.efficiency * state.xi)
            if force_world is not None:
                R = rotation_from_quaternion(state.q[3:7])
                external[:3] = R.T @ force_world
                tau = tau + external
            if torque_body is not None:
                tau = tau + np.concatenate([np.zeros(3), torque_body])
            a = pinocchio.aba(model, data, state.q, state.v, tau)
            state.v = state.v + a * dt
            state.q = pinocchio.integrate(model, state.q, state.v * dt)
            self.time += dt

    def paper_state(self) -> np.ndarray:
        """The current state as the paper's x (see `paper_state`)."""
        return paper_state(self.state)
