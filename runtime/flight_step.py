"""One control period of a flight as one CasADi function, compiled to C: the tracking
controller with its force observer, then ``substeps`` plant steps (Pinocchio's ABA on
SE(3), rotor lag, saturation) with the command held, the same arithmetic as
`controller.TrackingController.command` and `plant.Plant.step`.

`FlightStep.advance` runs many control periods in one call (``mapaccum`` over a chunk of
`CHUNK` periods, generated C with a loop), so Python is entered only at the monitor's
rate. The library is cached like the planner's dynamics (`codegen.compiled_library`,
kind "flight"); without a compiler the same function runs in CasADi's virtual machine.

Carried state (`Layout.carried`): the plant's q (7), body twist v (6), rotor forces xi
(N_p); the controller's position-error integral (3); the observer's estimate, momentum
reference, integral and last force (3 each) and whether it has its momentum reference (1).
Per-period inputs (`Layout.inputs`): the reference x* (12 + N_p) and u* (N_p), the force the
reference was planned against (3), rotor efficiencies (N_p), the gusts' force [N, world] (3)
and torque [N m, body] (3), the winds' drag-weighted air velocity sum_w d_w a_w(t) [N] (3)
and drag sum_w d_w [N s/m] (1), the impulses [N s, world] (3) and angular impulses
[N m s, body] (3) applied at the period's start.
"""

from __future__ import annotations

import math
import threading
import warnings
from dataclasses import dataclass

import casadi
import numpy as np

from stlmission.compiler.vehicles.articulated import ArticulatedVehicle
from stlmission.compiler.vehicles.codegen import compiled_library
from stlmission.compiler.vehicles.dynamics import aba_inertial_parameters, load_aba_function
from stlmission.compiler.vehicles.multirotor import Vehicle, allocation_matrix, hover_forces
from stlmission.runtime.config import ControllerConfig, PlantConfig
from stlmission.runtime.controller import TrackingController
from stlmission.runtime.plant import PlantState

__all__ = ["CHUNK", "FlightStep", "Layout", "carried_state", "flight_step", "parameters",
           "restore_state"]

CHUNK = 100  # control periods per compiled call (T_e / period by default); a window
# pads its last chunk
COMPILER_FLAGS = ("-O2", "-fPIC", "-shared")  # a small function: -O2 compiles in seconds
SMALL_ANGLE = 0.1  # [rad] below it the SE(3) exponential's coefficients are Taylor series


@dataclass(frozen=True)
class Layout:
    """Sizes of the carried state and the per-period inputs for ``n`` rotors."""

    n: int

    @property
    def nx(self) -> int:
        """Paper state size 12 + N_p."""
        return 12 + self.n

    @property
    def carried(self) -> int:
        """Carried state size (module docstring)."""
        return 7 + 6 + self.n + 3 + 4 * 3 + 1

    @property
    def inputs(self) -> int:
        """Per-period input size (module docstring)."""
        return self.nx + self.n + 3 + self.n + 3 + 3 + 3 + 1 + 3 + 3


PARAMETERS = ("position_gain", "velocity_gain", "integral_gain", "integral_limit",
              "attitude_gain", "rate_gain", "observer_gain", "period", "plant_step", "lag",
              "rotor_time_constant")


def parameters(controller: ControllerConfig, plant: PlantConfig, period: float,
               plant_step: float) -> np.ndarray:
    """The function's parameter vector (`PARAMETERS`): the controller's gains, the control
    period and plant step [s] (the predictor flies other ones), the rotor lag factor
    ``1 - exp(-step / tau)`` and tau [s]."""
    c = controller
    lag = 1.0 - math.exp(-plant_step / plant.rotor_time_constant)
    return np.array([c.position_gain, c.velocity_gain, c.integral_gain, c.integral_limit,
                     c.attitude_gain, c.rate_gain, c.observer_gain, period, plant_step, lag,
                     plant.rotor_time_constant])


# --- the arithmetic (SX), one function per piece of the Python implementation ------------


def _rotation_from_quaternion(q: casadi.SX) -> casadi.SX:
    x, y, z, w = (q[i] / casadi.norm_2(q) for i in range(4))
    return casadi.vertcat(
        casadi.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
        casadi.horzcat(2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
        casadi.horzcat(2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)))


def _rotation_from_euler(eta: casadi.SX) -> casadi.SX:
    cr, sr = casadi.cos(eta[0]), casadi.sin(eta[0])
    cp, sp = casadi.cos(eta[1]), casadi.sin(eta[1])
    cy, sy = casadi.cos(eta[2]), casadi.sin(eta[2])
    return casadi.vertcat(
        casadi.horzcat(cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        casadi.horzcat(sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        casadi.horzcat(-sp, cp * sr, cp * cr))


def _paper_state(q: casadi.SX, v: casadi.SX, xi: casadi.SX) -> casadi.SX:
    """`plant.paper_state`: (p, ZYX Euler angles, world velocity, body rate, xi)."""
    R = _rotation_from_quaternion(q[3:7])
    roll = casadi.atan2(R[2, 1], R[2, 2])
    pitch = -casadi.asin(casadi.fmax(-1.0, casadi.fmin(1.0, R[2, 0])))
    yaw = casadi.atan2(R[1, 0], R[0, 0])
    return casadi.vertcat(q[0:3], roll, pitch, yaw, R @ v[0:3], v[3:6], xi)


def _skew(k: casadi.SX) -> casadi.SX:
    return casadi.vertcat(casadi.horzcat(0, -k[2], k[1]), casadi.horzcat(k[2], 0, -k[0]),
                          casadi.horzcat(-k[1], k[0], 0))


def _positive(value: casadi.SX) -> casadi.SX:
    """A denominator never zero; only used where the result is discarded below a threshold."""
    return casadi.fmax(value, 1e-300)


def _tilted_attitude(R_ref: casadi.SX, force_ref: casadi.SX, force: casadi.SX) -> casadi.SX:
    """`controller.tilted_attitude`, its three "keep R_ref" cases as one condition."""
    n_ref, n_cmd = casadi.norm_2(force_ref), casadi.norm_2(force)
    a, b = force_ref / _positive(n_ref), force / _positive(n_cmd)
    axis = casadi.cross(a, b)
    sin, cos = casadi.norm_2(axis), casadi.dot(a, b)
    K = _skew(axis / _positive(sin))
    turn = casadi.SX.eye(3) + sin * K + (1.0 - cos) * (K @ K)
    b3 = turn @ R_ref[:, 2]
    b2 = casadi.cross(b3, R_ref[:, 0])
    norm = casadi.norm_2(b2)
    b2 = b2 / _positive(norm)
    tilted = casadi.horzcat(casadi.cross(b2, b3), b2, b3)
    keep = (casadi.fmin(n_ref, n_cmd) < 1e-6) + (sin < 1e-9) + (norm < 1e-6)
    return casadi.if_else(keep > 0, R_ref, tilted)


def _largest_scale(base: casadi.SX, direction: casadi.SX, lo: float, hi: float
                   ) -> casadi.SX:
    """`controller._largest_scale`: largest s in [0, 1] keeping base + s direction in
    [lo, hi]."""
    scale = casadi.SX(1.0)
    for i in range(base.numel()):
        d = direction[i]
        moves = casadi.fabs(d) > 1e-12
        limit = casadi.if_else(d > 0.0, hi, lo)
        bound = (limit - base[i]) / casadi.if_else(moves, d, 1.0)
        scale = casadi.fmin(scale, casadi.if_else(moves, bound, 1.0))
    return casadi.fmax(0.0, scale)


class _Vehicle:
    """The vehicle's constants as CasADi matrices."""

    def __init__(self, vehicle: Vehicle):
        self.m = vehicle.mass
        self.n = vehicle.n_rotors
        G = allocation_matrix(vehicle)
        self.G = casadi.DM(G)
        self.G_pinv = casadi.DM(np.linalg.pinv(G))
        self.J = casadi.DM(vehicle.inertia_matrix)
        self.J_inv = casadi.DM(np.linalg.inv(vehicle.inertia_matrix))
        self.hover = casadi.DM(hover_forces(vehicle))
        self.hover_force = casadi.DM(G[:3] @ hover_forces(vehicle))
        self.weight = casadi.DM([0.0, 0.0, -vehicle.mass * vehicle.gravity])
        self.gravity = casadi.DM(vehicle.gravity_vector)
        self.inertial = casadi.DM(aba_inertial_parameters(vehicle))
        self.lo, self.hi = vehicle.force_min, vehicle.force_max


def _allocate(V: _Vehicle, force_body: casadi.SX, torque: casadi.SX,
              lag_feedforward: casadi.SX) -> casadi.SX:
    """`TrackingController.allocate`."""
    xi = V.hover
    stages = (V.G_pinv[:, 3:5] @ torque[0:2], V.G_pinv[:, 0:3] @ (force_body - V.hover_force),
              V.G_pinv[:, 5] * torque[2])
    for direction in stages:
        xi = xi + _largest_scale(xi, direction, V.lo, V.hi) * direction
    return casadi.fmin(casadi.fmax(xi + lag_feedforward, V.lo), V.hi)


def _command(V: _Vehicle, x: casadi.SX, x_ref: casadi.SX, u_ref: casadi.SX,
             assumed: casadi.SX, ctrl: casadi.SX, p: dict[str, casadi.SX]
             ) -> tuple[casadi.SX, casadi.SX]:
    """`TrackingController.command` and `ForceObserver.update`: (xi_cmd, next ctrl)."""
    n, m, dt = V.n, V.m, p["period"]
    integral, estimate, momentum0, obs_integral, last_force, observed = (
        ctrl[0:3], ctrl[3:6], ctrl[6:9], ctrl[9:12], ctrl[12:15], ctrl[15])
    R, R_ref = _rotation_from_euler(x[3:6]), _rotation_from_euler(x_ref[3:6])
    xi_ref = x_ref[12:12 + n]
    e_p = x_ref[0:3] - x[0:3]
    e_v = x_ref[6:9] - x[6:9]
    limit = p["integral_limit"]
    integral = casadi.fmin(casadi.fmax(integral + e_p * dt, -limit), limit)
    # the observer (skipped entirely when its gain is 0, as the Python one is)
    on = p["observer_gain"] > 0.0
    force_meas = R @ (V.G[0:3, :] @ x[12:12 + n]) + V.weight
    momentum = m * x[6:9]
    new_momentum0 = casadi.if_else(observed, momentum0, momentum)
    new_integral = casadi.if_else(
        observed, obs_integral + 0.5 * dt * (force_meas + last_force) + dt * estimate,
        obs_integral)
    new_estimate = p["observer_gain"] * (momentum - new_momentum0 - new_integral)
    estimate = casadi.if_else(on, new_estimate, estimate)
    momentum0 = casadi.if_else(on, new_momentum0, momentum0)
    obs_integral = casadi.if_else(on, new_integral, obs_integral)
    last_force = casadi.if_else(on, force_meas, last_force)
    observed = casadi.if_else(on, 1.0, observed)
    disturbance = estimate - assumed
    wrench_ref = V.G @ xi_ref
    force = R_ref @ wrench_ref[0:3] - disturbance + m * (
        p["position_gain"] * e_p + p["velocity_gain"] * e_v + p["integral_gain"] * integral)
    R_ref = _tilted_attitude(R_ref, R_ref @ wrench_ref[0:3], force)
    omega, omega_ref = x[9:12], x_ref[9:12]
    e_R = 0.5 * _vee(R_ref.T @ R - R.T @ R_ref)
    e_w = omega - (R.T @ R_ref) @ omega_ref
    J = V.J
    torque = (wrench_ref[3:6] - casadi.cross(omega_ref, J @ omega_ref)
              + casadi.cross(omega, J @ omega)
              - J @ (p["attitude_gain"] * e_R + p["rate_gain"] * e_w))
    command = _allocate(V, R.T @ force, torque, p["rotor_time_constant"] * u_ref)
    ctrl = casadi.vertcat(integral, estimate, momentum0, obs_integral, last_force, observed)
    return command, ctrl


def _vee(S: casadi.SX) -> casadi.SX:
    return casadi.vertcat(S[2, 1], S[0, 2], S[1, 0])


def _integrate(q: casadi.SX, w: casadi.SX) -> casadi.SX:
    """`pinocchio.integrate` on the free-flyer: q M exp6(w), w = (linear, angular) body
    displacement [m, rad]; the quaternion through its own exponential, normalised."""
    omega = w[3:6]
    theta2 = casadi.dot(omega, omega)
    theta = casadi.sqrt(theta2)
    safe = casadi.if_else(theta > 1e-12, theta, 1.0)
    # V(omega) = I + a [omega]x + b [omega]x^2, a = (1 - cos)/theta^2 = 2 (sin(theta/2)/theta)^2
    # (no cancellation), b = (theta - sin)/theta^3 (a Taylor series for small angles)
    half = casadi.if_else(theta > 1e-12, casadi.sin(theta / 2) / safe, 0.5)
    a = 2.0 * half * half
    b = casadi.if_else(theta < SMALL_ANGLE, 1.0 / 6 - theta2 / 120 + theta2 ** 2 / 5040
                       - theta2 ** 3 / 362880, (theta - casadi.sin(theta)) / (safe ** 3))
    W = _skew(omega)
    translation = w[0:3] + a * (W @ w[0:3]) + b * (W @ (W @ w[0:3]))
    R0 = _rotation_from_quaternion(q[3:7])
    dv, dw = half * omega, casadi.cos(theta / 2)
    v0, w0 = q[3:6], q[6]
    quaternion = casadi.vertcat(w0 * dv + dw * v0 + casadi.cross(v0, dv),
                                w0 * dw - casadi.dot(v0, dv))
    return casadi.vertcat(q[0:3] + R0 @ translation, quaternion / casadi.norm_2(quaternion))


def _plant_step(V: _Vehicle, q: casadi.SX, v: casadi.SX, xi: casadi.SX, command: casadi.SX,
                efficiency: casadi.SX, force_world: casadi.SX, torque_body: casadi.SX,
                p: dict[str, casadi.SX]) -> tuple[casadi.SX, casadi.SX, casadi.SX]:
    """One step of `Plant.step`: rotor lag, wrench, ABA, semi-implicit Euler on SE(3)."""
    xi = xi + (command - xi) * p["lag"]
    R = _rotation_from_quaternion(q[3:7])
    tau = V.G @ (efficiency * xi) + casadi.vertcat(R.T @ force_world, torque_body)
    # the artifact's model has no gravity; on one body with its CoM at the joint it adds
    # R^T g to the linear part (as `pinocchio.aba` on `rigid_body.build_model` does)
    a = load_aba_function()(q, v, tau, V.inertial) + casadi.vertcat(R.T @ V.gravity,
                                                                     casadi.DM.zeros(3))
    v = v + a * p["plant_step"]
    return _integrate(q, v * p["plant_step"]), v, xi


def control_period(vehicle: Vehicle, substeps: int) -> casadi.Function:
    """``period(s, w, p) -> (s_next, x)``: one control period from carried state s with
    inputs w and parameters p (module docstring), and the paper state x at its start."""
    V = _Vehicle(vehicle)
    layout = Layout(V.n)
    n, nx = V.n, layout.nx
    s = casadi.SX.sym("s", layout.carried)
    w = casadi.SX.sym("w", layout.inputs)
    p_sym = casadi.SX.sym("p", len(PARAMETERS))
    p = {name: p_sym[i] for i, name in enumerate(PARAMETERS)}
    q, v, xi, ctrl = s[0:7], s[7:13], s[13:13 + n], s[13 + n:]
    cuts = np.cumsum([0, nx, n, 3, n, 3, 3, 3, 1, 3, 3])
    x_ref, u_ref, assumed, efficiency, gust_force, gust_torque, push, drag, impulse, angular = (
        w[int(cuts[i]):int(cuts[i + 1])] for i in range(len(cuts) - 1))
    x = _paper_state(q, v, xi)
    command, ctrl = _command(V, x, x_ref, u_ref, assumed, ctrl, p)
    R = _rotation_from_quaternion(q[3:7])
    v = casadi.vertcat(v[0:3] + (R.T @ impulse) / V.m, v[3:6] + V.J_inv @ angular)
    force_world = gust_force + push - drag * x[6:9]
    for _ in range(substeps):
        q, v, xi = _plant_step(V, q, v, xi, command, efficiency, force_world, gust_torque, p)
    # common subexpressions (the rotation of each step is built twice) merged: same values
    s_next, x = casadi.cse([casadi.vertcat(q, v, xi, ctrl), x])
    return casadi.Function("flight_period", [s, w, p_sym], [s_next, x], ["s", "w", "p"],
                           ["s_next", "x"])


class FlightStep:
    """Many control periods per call of the compiled `control_period` (module docstring).

    Args:
        vehicle: The vehicle.
        substeps: Plant steps per control period.
        compiled: Try generated C (else CasADi's virtual machine).
    """

    def __init__(self, vehicle: Vehicle, substeps: int, compiled: bool = True):
        self.layout = Layout(vehicle.n_rotors)
        period = control_period(vehicle, substeps)
        layout = self.layout
        s = casadi.MX.sym("s", layout.carried)
        w = casadi.MX.sym("w", layout.inputs, CHUNK)
        p = casadi.MX.sym("p", len(PARAMETERS))
        # one function of this name around the loop (mapaccum names its nested loops itself)
        accumulated = period.mapaccum("flight_loop", CHUNK, [0], [0], {"base": CHUNK})
        window = casadi.Function("flight_window", [s, w, p],
                                 accumulated(s, w, casadi.repmat(p, 1, CHUNK)),
                                 ["s", "w", "p"], ["s_next", "x"])
        library = compiled_library("flight_window", lambda: [window], window.serialize(),
                                   "flight", COMPILER_FLAGS, enabled=compiled)
        self.compiled = False
        if library is not None:
            try:
                window = casadi.external("flight_window", str(library))
                self.compiled = True
            except RuntimeError as error:
                warnings.warn(f"flight step not loaded ({error}); using CasADi's virtual "
                              "machine, which is slower", RuntimeWarning, stacklevel=2)
        self.window = window
        # evaluated in place on these arrays (`Function.buffer`): converting 5000 numbers
        # from and to DM per call would cost more than the flight itself. CasADi's dense
        # matrices are column-major, so a (CHUNK, n) C-ordered array is the (n, CHUNK) matrix.
        self._carried = np.zeros(layout.carried)
        self._inputs = np.zeros((CHUNK, layout.inputs))
        self._params = np.zeros(len(PARAMETERS))
        self._after = np.zeros((CHUNK, layout.carried))
        self._states = np.zeros((CHUNK, layout.nx))
        buffer, self._evaluate = window.buffer()
        for i, array in enumerate((self._carried, self._inputs, self._params)):
            buffer.set_arg(i, memoryview(array))
        for i, array in enumerate((self._after, self._states)):
            buffer.set_res(i, memoryview(array))
        self._buffer = buffer  # the arrays are bound to it: keep it
        self._lock = threading.Lock()  # one evaluation at a time on the shared arrays

    def advance(self, carried: np.ndarray, inputs: np.ndarray, params: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """Fly ``len(inputs)`` control periods from ``carried``.

        Args:
            carried: Carried state (`Layout.carried`,).
            inputs: Per-period inputs, one row per period (M, `Layout.inputs`).
            params: `parameters`.

        Returns:
            The carried state after each period (M, carried) and the paper state at the
            start of each period (M, 12 + N_p).
        """
        count = len(inputs)
        after = np.empty((count, self.layout.carried))
        states = np.empty((count, self.layout.nx))
        with self._lock:
            self._carried[:] = carried
            self._params[:] = params
            for begin in range(0, count, CHUNK):
                used = min(CHUNK, count - begin)
                self._inputs[:used] = inputs[begin:begin + used]
                self._inputs[used:] = inputs[begin + used - 1]  # padding, its outputs dropped
                self._evaluate()
                after[begin:begin + used] = self._after[:used]
                states[begin:begin + used] = self._states[:used]
                self._carried[:] = self._after[used - 1]
        return after, states


def carried_state(state: PlantState, controller: TrackingController) -> np.ndarray:
    """The carried state (module docstring) of a plant state and a controller."""
    observer = controller.observer
    observed = observer._momentum0 is not None
    return np.concatenate([
        state.q, state.v, state.xi, controller.integral, observer.estimate,
        observer._momentum0 if observed else np.zeros(3), observer._integral,
        observer._last_force if observed else np.zeros(3), [float(observed)]])


def restore_state(carried: np.ndarray, controller: TrackingController) -> PlantState:
    """The plant state of a carried state; the controller takes its part (`carried_state`
    inverted)."""
    n = controller.n
    ctrl = carried[13 + n:]
    controller.integral = ctrl[0:3].copy()
    observer = controller.observer
    if observer.gain > 0.0 and ctrl[15]:
        observer.estimate = ctrl[3:6].copy()
        observer._momentum0 = ctrl[6:9].copy()
        observer._integral = ctrl[9:12].copy()
        observer._last_force = ctrl[12:15].copy()
    return PlantState(carried[0:7].copy(), carried[7:13].copy(), carried[13:13 + n].copy())


_STEPS: dict[tuple[str, int, bool], FlightStep] = {}


def flight_step(vehicle: Vehicle, substeps: int, compiled: bool = True) -> FlightStep:
    """The `FlightStep` of a vehicle, built (and compiled, or loaded from the cache) once
    per process.

    Raises:
        ValueError: For an articulated vehicle (`articulated.ArticulatedVehicle`): the
            compiled step models a rigid multirotor; an arm flies the Python backend.
    """
    if isinstance(vehicle, ArticulatedVehicle):
        raise ValueError(f"{vehicle.source or vehicle.name}: plant.backend = \"compiled\" "
                         "flies rigid multirotors only; an articulated vehicle (an arm) flies "
                         "with plant.backend = \"python\"")
    key = (repr(vehicle), substeps, compiled)
    if key not in _STEPS:
        _STEPS[key] = FlightStep(vehicle, substeps, compiled)
    return _STEPS[key]
