"""Tracking controller: cascaded position / geometric attitude control of a fully actuated
multirotor, with the plan's states and inputs as feed-forward.

Given the measured paper state x (``compiler.dynamics``) and the reference state and input
``(x*, u*)`` at the same time:

- force (world frame) ``f = R* G_f xi* + m (K_p e_p + K_d e_v + K_i int e_p)``, where
  ``R* G_f xi*`` is the reference's own thrust (its acceleration minus gravity, so the plan's
  rotor forces are the feed-forward) and ``e_p = p* - p``, ``e_v = v* - v``; the integral is
  clipped to ``integral_limit`` [m s] per axis (anti-windup);
- attitude target: the reference attitude with its z axis turned toward
  ``R* e_z + (f - R* G_f xi*) / (m g)`` (heading kept, `tilted_attitude`): without feedback
  it is the plan's attitude; a large correction (a gust) is produced by tilting the thrust,
  as on any multirotor, since the tilted rotors give little lateral force;
- torque (body) ``tau = G_tau xi* - w* x J w* + w x J w - J (K_R e_R + K_w e_w)`` with the
  geometric errors of Lee et al. (2010): ``e_R = vee(R*^T R - R^T R*) / 2``,
  ``e_w = w - R^T R* w*``;
- allocation through G: ``xi = pinv(G) (R^T f, tau)`` with saturation handled in priority
  order (weight, roll/pitch torque, rest of the force, yaw torque; each stage scaled down
  to stay within ``[force_min, force_max]`` [N], see `TrackingController.allocate`), plus
  the rotor-lag feed-forward ``rotor_time_constant * u*`` (u* = d xi*/dt from the plan).

A flat (rank-4) vehicle would need the thrust direction to follow the attitude; the
shipped tilted hexarotor is fully actuated (rank 6), so attitude tracks the plan's attitude
and the lateral force comes from the tilted rotors.

Measured tracking without disturbances (``tests/test_runtime.py``, bound asserted 2 cm): on
the handover stand-in reference (example path flown and recorded), max position error
5 mm, median 0.24 mm, at a 5 ms control period and 1 ms plant step.
"""

from __future__ import annotations

import numpy as np

from stlmission.compiler.vehicle import Vehicle, allocation_matrix, hover_forces

from .config import ControllerConfig
from .plant import rotation_from_euler

__all__ = ["TrackingController", "attitude_error"]


def _vee(S: np.ndarray) -> np.ndarray:
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


def attitude_error(R: np.ndarray, R_ref: np.ndarray) -> np.ndarray:
    """Geometric attitude error e_R = vee(R_ref^T R - R^T R_ref) / 2 [-] (~ angle [rad])."""
    return 0.5 * _vee(R_ref.T @ R - R.T @ R_ref)


def tilted_attitude(R_ref: np.ndarray, correction: np.ndarray) -> np.ndarray:
    """R_ref with its z axis turned toward ``R_ref e_z + correction`` keeping its heading
    (x axis projected); ``correction`` is dimensionless (acceleration / g)."""
    b3 = R_ref[:, 2] + correction
    b3 = b3 / np.linalg.norm(b3)
    b2 = np.cross(b3, R_ref[:, 0])
    norm = np.linalg.norm(b2)
    if norm < 1e-6:
        return R_ref
    b2 = b2 / norm
    return np.column_stack([np.cross(b2, b3), b2, b3])


class TrackingController:
    """The controller of the module docstring.

    Args:
        vehicle: The vehicle (mass, inertia, allocation, force limits).
        config: ``[controller]`` gains and period.
        rotor_time_constant: tau [s] of the plant's rotor lag, for the lag feed-forward.
    """

    def __init__(self, vehicle: Vehicle, config: ControllerConfig, rotor_time_constant: float):
        self.vehicle = vehicle
        self.config = config
        self.rotor_time_constant = rotor_time_constant
        self.G = allocation_matrix(vehicle)
        self.G_pinv = np.linalg.pinv(self.G)
        self.J = vehicle.inertia_matrix
        self.n = vehicle.n_rotors
        self.integral = np.zeros(3)
        self.hover = hover_forces(vehicle)
        self.hover_force = self.G[:3] @ self.hover

    def reset(self) -> None:
        """Forget the integral of the position error."""
        self.integral = np.zeros(3)

    def command(self, x: np.ndarray, x_ref: np.ndarray, u_ref: np.ndarray, dt: float
                ) -> np.ndarray:
        """Rotor force commands [N] for one control period.

        Args:
            x: Measured paper state (p, eta, v_world, omega_body, xi).
            x_ref: Reference paper state at the same time.
            u_ref: Reference rotor force rates [N/s].
            dt: Control period [s] (integrates the position error).

        Returns:
            xi_cmd [N], shape (N_p,), within the vehicle's force limits.
        """
        c = self.config
        m = self.vehicle.mass
        n = self.n
        R = rotation_from_euler(x[3:6])
        R_ref = rotation_from_euler(x_ref[3:6])
        xi_ref = x_ref[12:12 + n]
        e_p = x_ref[0:3] - x[0:3]
        e_v = x_ref[6:9] - x[6:9]
        self.integral = np.clip(self.integral + e_p * dt, -c.integral_limit, c.integral_limit)
        wrench_ref = self.G @ xi_ref
        force = R_ref @ wrench_ref[:3] + m * (
            c.position_gain * e_p + c.velocity_gain * e_v + c.integral_gain * self.integral)
        # tilt the reference attitude by the feedback acceleration (in units of g), so that
        # a large correction is produced by tilting the thrust, as on any multirotor
        correction = (force - R_ref @ wrench_ref[:3]) / (m * self.vehicle.gravity)
        R_ref = tilted_attitude(R_ref, correction)
        omega, omega_ref = x[9:12], x_ref[9:12]
        e_R = attitude_error(R, R_ref)
        e_w = omega - R.T @ R_ref @ omega_ref
        torque = (wrench_ref[3:] - np.cross(omega_ref, self.J @ omega_ref)
                  + np.cross(omega, self.J @ omega)
                  - self.J @ (c.attitude_gain * e_R + c.rate_gain * e_w))
        return self.allocate(R.T @ force, torque,
                             self.rotor_time_constant * np.asarray(u_ref, dtype=float))

    def allocate(self, force_body: np.ndarray, torque: np.ndarray,
                 lag_feedforward: np.ndarray) -> np.ndarray:
        """Rotor forces [N] for the body wrench ``(force_body, torque)`` within the limits.

        Starting from level hover forces (inside the limits), through ``pinv(G)`` in
        priority order, each stage scaled down (direction kept) by the largest factor in
        [0, 1] that stays within ``[force_min, force_max]``: the roll/pitch torque
        (attitude first, as usual for multirotors), the force minus the hover force, the
        yaw torque; then the lag feed-forward, clipped.
        """
        lo, hi = self.vehicle.force_min, self.vehicle.force_max
        G_pinv = self.G_pinv
        xi = self.hover.copy()
        stages = (G_pinv[:, 3:5] @ torque[:2],
                  G_pinv[:, :3] @ (force_body - self.hover_force),
                  G_pinv[:, 5] * torque[2])
        for direction in stages:
            xi = xi + _largest_scale(xi, direction, lo, hi) * direction
        return np.clip(xi + lag_feedforward, lo, hi)


def _largest_scale(base: np.ndarray, direction: np.ndarray, lo: float, hi: float) -> float:
    """Largest s in [0, 1] with lo <= base + s direction <= hi (base within the bounds)."""
    scale = 1.0
    up = direction > 1e-12
    down = direction < -1e-12
    if np.any(up):
        scale = min(scale, float(np.min((hi - base[up]) / direction[up])))
    if np.any(down):
        scale = min(scale, float(np.min((lo - base[down]) / direction[down])))
    return max(0.0, scale)
