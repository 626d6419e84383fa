"""Tracking controller: cascaded position / geometric attitude control of a fully actuated
multirotor, with the plan's states and inputs as feed-forward and an external-force
observer. The control law, its allocation and its measured behaviour are in
``docs/runtime.md``.
"""

from __future__ import annotations

import numpy as np

from stlmission.compiler.vehicles.multirotor import Vehicle, allocation_matrix, hover_forces
from stlmission.runtime.config import ControllerConfig
from stlmission.runtime.plant import rotation_from_euler

__all__ = ["ForceObserver", "TrackingController", "attitude_error"]


def _vee(S: np.ndarray) -> np.ndarray:
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


def attitude_error(R: np.ndarray, R_ref: np.ndarray) -> np.ndarray:
    """Geometric attitude error e_R = vee(R_ref^T R - R^T R_ref) / 2 [-] (~ angle [rad])."""
    return 0.5 * _vee(R_ref.T @ R - R.T @ R_ref)


def tilted_attitude(R_ref: np.ndarray, force_ref: np.ndarray, force: np.ndarray
                    ) -> np.ndarray:
    """R_ref turned by the rotation that takes the reference's force ``force_ref`` [N,
    world] onto the commanded ``force`` [N, world] (smallest rotation), keeping its
    heading (x axis projected).

    Rotating the whole vehicle rotates the force its rotors give with it, so this is the
    attitude that gives ``force``'s direction with the reference's rotor-force pattern.
    Turning the z axis toward ``R_ref e_z + (force - force_ref) / (m g)`` instead is the
    same for a level reference but wrong for a tilted one (a recovery planned leaning into
    a gust whose force then vanishes: it over-corrects by the ratio of thrust to weight).
    """
    norms = np.linalg.norm(force_ref), np.linalg.norm(force)
    if min(norms) < 1e-6:  # no thrust to turn (a free-falling reference or command)
        return R_ref
    a, b = force_ref / norms[0], force / norms[1]
    axis = np.cross(a, b)
    sin, cos = np.linalg.norm(axis), float(a @ b)
    if sin < 1e-9:
        return R_ref
    k = axis / sin
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    turn = np.eye(3) + sin * K + (1.0 - cos) * K @ K  # Rodrigues
    b3 = turn @ R_ref[:, 2]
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
        self.observer = ForceObserver(vehicle.mass, vehicle.gravity, self.G[:3],
                                      config.observer_gain)

    @property
    def force_estimate(self) -> np.ndarray:
        """The observer's current estimate of the external force [N, world]."""
        return self.observer.estimate

    def reset(self) -> None:
        """Forget the integral of the position error and the force estimate."""
        self.integral = np.zeros(3)
        self.observer.reset()

    def command(self, x: np.ndarray, x_ref: np.ndarray, u_ref: np.ndarray, dt: float,
                assumed_force: np.ndarray | None = None) -> np.ndarray:
        """Rotor force commands [N] for one control period.

        Args:
            x: Measured paper state (p, eta, v_world, omega_body, xi).
            x_ref: Reference paper state at the same time.
            u_ref: Reference rotor force rates [N/s].
            dt: Control period [s] (integrates the position error).
            assumed_force: External force [N, world] the reference was planned against
                (a recovery segment's); only the rest of the estimate is cancelled.

        Returns:
            xi_cmd [N], shape (N_p,), within the vehicle's force limits.
        """
        n = self.n
        R = rotation_from_euler(x[3:6])
        disturbance = self.observer.update(x[6:9], R, x[12:12 + n], dt)
        force_body, torque = self.body_wrench(x, x_ref, self.G @ x_ref[12:12 + n],
                                              disturbance, dt, assumed_force)
        return self.allocate(force_body, torque,
                             self.rotor_time_constant * np.asarray(u_ref, dtype=float))

    def body_wrench(self, x: np.ndarray, x_ref: np.ndarray, wrench_ref: np.ndarray,
                    disturbance: np.ndarray, dt: float,
                    assumed_force: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
        """The commanded body force [N, body] and torque [N m, body] for one period.

        Args:
            x, x_ref: Measured and reference states; only ``(p, eta, v, omega)`` are read.
            wrench_ref: The reference's own rotor wrench [N, N m] in its body frame (``G
                xi*`` for a rigid vehicle): the feed-forward.
            disturbance: The observer's estimate of the external force [N, world].
            dt: Control period [s] (integrates the position error).
            assumed_force: As `command`.
        """
        c = self.config
        m = self.vehicle.mass
        R = rotation_from_euler(x[3:6])
        R_ref = rotation_from_euler(x_ref[3:6])
        e_p = x_ref[0:3] - x[0:3]
        e_v = x_ref[6:9] - x[6:9]
        self.integral = np.clip(self.integral + e_p * dt, -c.integral_limit, c.integral_limit)
        if assumed_force is not None:
            disturbance = disturbance - assumed_force
        # the estimated external force is cancelled outright (feed-forward): the feedback
        # then only sees the estimate's lag, not the whole gust
        force = R_ref @ wrench_ref[:3] - disturbance + m * (
            c.position_gain * e_p + c.velocity_gain * e_v + c.integral_gain * self.integral)
        # tilt the reference attitude so that its thrust points along the commanded force:
        # a large correction is produced by tilting the thrust, as on any multirotor
        R_ref = tilted_attitude(R_ref, R_ref @ wrench_ref[:3], force)
        omega, omega_ref = x[9:12], x_ref[9:12]
        e_R = attitude_error(R, R_ref)
        e_w = omega - R.T @ R_ref @ omega_ref
        torque = (wrench_ref[3:] - np.cross(omega_ref, self.J @ omega_ref)
                  + np.cross(omega, self.J @ omega)
                  - self.J @ (c.attitude_gain * e_R + c.rate_gain * e_w))
        return R.T @ force, torque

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


class ForceObserver:
    """Momentum-based estimate of the external force on the vehicle [N, world frame].

    The vehicle's linear momentum obeys ``m dv/dt = R G_f xi - m g e_z + f_ext``; with
    ``I(t) = integral of (R G_f xi - m g e_z + f_hat) dt`` the estimate
    ``f_hat = L (m (v - v_0) - I)`` satisfies ``d f_hat / dt = L (f_ext - f_hat)``: a
    first-order low-pass of the true external force with bandwidth ``L`` [1/s]
    (``[controller] observer_gain``; 0 turns it off), from measured velocity, attitude and
    rotor forces only (no acceleration is differentiated). It sees gusts, wind drag and the
    force lost by a weak rotor alike. The rotor-force integrand uses the trapezoid rule over
    the control period because the rotors move within it (20 ms lag vs 5 ms period).

    Args:
        mass: m [kg]. gravity: g [m/s^2].
        force_matrix: G_f (3, N_p), body force per unit rotor force.
        gain: L [1/s].
    """

    def __init__(self, mass: float, gravity: float, force_matrix: np.ndarray, gain: float):
        self.mass = mass
        self.weight = np.array([0.0, 0.0, -mass * gravity])
        self.G_f = force_matrix
        self.gain = gain
        self.reset()

    def reset(self) -> None:
        """Start again: zero estimate, momentum reference taken at the next update."""
        self.estimate = np.zeros(3)
        self._momentum0: np.ndarray | None = None
        self._integral = np.zeros(3)
        self._last_force: np.ndarray | None = None

    def update(self, velocity: np.ndarray, R: np.ndarray, xi: np.ndarray, dt: float
               ) -> np.ndarray:
        """The estimate [N] after one control period ``dt`` [s] ending at the measured
        world velocity [m/s], attitude R and rotor forces xi [N]."""
        if self.gain <= 0.0:
            return self.estimate
        force = R @ (self.G_f @ xi) + self.weight
        momentum = self.mass * np.asarray(velocity, dtype=float)
        if self._momentum0 is None:
            self._momentum0 = momentum.copy()
        else:
            self._integral += 0.5 * dt * (force + self._last_force) + dt * self.estimate
        self._last_force = force
        self.estimate = self.gain * (momentum - self._momentum0 - self._integral)
        return self.estimate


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
