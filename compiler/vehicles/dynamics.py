"""CasADi dynamics of a multirotor for the planner, from Pinocchio's ABA.

State (paper, Section "System modeling"), size ``12 + N_p``::

    x = (p, eta, v, omega, xi)
    p      x[0:3]     position of the CoM [m], world frame
    eta    x[3:6]     roll, pitch, yaw [rad]; R = Rz(yaw) Ry(pitch) Rx(roll) maps body to world
    v      x[6:9]     CoM velocity [m/s], WORLD frame
    omega  x[9:12]    angular velocity [rad/s], BODY frame
    xi     x[12:]     rotor forces [N], in rotor order of the vehicle file

Input ``u = xi_dot`` [N/s], size ``N_p``.

The rigid-body part comes from ``artifacts/freeflyer_aba.casadi``, Pinocchio's ``aba``
generated on ``casadi::SX`` by ``dynamics_generator/generate_aba.cpp``. Pinocchio's free-flyer
uses ``q = (p, quaternion xyzw)`` and a body-frame twist ``(v_body, omega)``, with
``v_body = R^T v``; its output ``a = d/dt (v_body, omega)`` maps back to the world as
``v_dot = R (a_lin + omega x v_body) + g``.

Gravity: the artifact's model has zero gravity, and ``(0, 0, -g)`` with g from the vehicle
file is added here in the world frame. For one rigid body that is exact (uniform gravity
gives every point the same acceleration and no angular acceleration), and it keeps g in
the vehicle file. ``rigid_body.build_model`` sets the same gravity on the numeric model, so
the CasADi dynamics equal ``pinocchio.aba`` on that model.

Euler angles are singular at pitch = +-90 deg, where ``T(eta)`` is undefined; the planner
must bound |pitch| well below that.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

import casadi
import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.vehicles.codegen import compiled_library
from stlmission.compiler.vehicles.multirotor import Vehicle, allocation_matrix, hover_forces

if TYPE_CHECKING:
    from stlmission.compiler.vehicles.articulated import ArticulatedVehicle

__all__ = [
    "ABA_ARTIFACT",
    "ANGULAR_VELOCITY",
    "ATTITUDE",
    "POSITION",
    "VELOCITY",
    "aba_inertial_parameters",
    "compiled_with_derivatives",
    "continuous_dynamics",
    "discrete_dynamics",
    "rk4_step",
    "euler_rates_matrix",
    "hover_state",
    "load_aba_function",
    "newton_euler_dynamics",
    "quaternion_from_euler",
    "rotation_from_euler",
    "rotor_force_slice",
    "state_size",
]

ABA_ARTIFACT = Path(__file__).parent / "artifacts" / "freeflyer_aba.casadi"

POSITION = slice(0, 3)
ATTITUDE = slice(3, 6)
VELOCITY = slice(6, 9)
ANGULAR_VELOCITY = slice(9, 12)
RIGID_BODY_STATES = 12

# The attitude maps below accept numbers (DM) as well as SX or MX expressions.
Expression = casadi.SX | casadi.MX | casadi.DM


def state_size(vehicle: Vehicle | ArticulatedVehicle) -> int:
    """Length of the state vector, 12 + N_p (12 + 2 n_j + N_p with an arm)."""
    return vehicle.layout.state_size


def rotor_force_slice(vehicle: Vehicle | ArticulatedVehicle) -> slice:
    """Slice of the state holding the rotor forces xi [N]."""
    return vehicle.layout.rotor_forces


@lru_cache(maxsize=1)
def load_aba_function() -> casadi.Function:
    """The committed ``freeflyer_aba(q[7], v[6], tau[6], inertial[10]) -> a[6]`` function.

    See ``dynamics_generator/generate_aba.cpp`` for the meaning of each port. Loaded once.
    """
    return casadi.Function.load(str(ABA_ARTIFACT))


def aba_inertial_parameters(vehicle: Vehicle) -> np.ndarray:
    """The artifact's ``inertial`` input for ``vehicle``.

    Returns:
        ``(m, c_x, c_y, c_z, Jxx, Jxy, Jyy, Jxz, Jyz, Jzz)``: mass [kg], CoM [m] (zero: the
        body frame is at the CoM) and the inertia about the CoM [kg m^2] in Pinocchio's
        Symmetric3 order.
    """
    J = vehicle.inertia_matrix
    return np.array(
        [vehicle.mass, 0.0, 0.0, 0.0, J[0, 0], J[0, 1], J[1, 1], J[0, 2], J[1, 2], J[2, 2]]
    )


def rotation_from_euler(eta: Expression) -> Expression:
    """R(eta) = Rz(yaw) Ry(pitch) Rx(roll), body to world, for eta = (roll, pitch, yaw) [rad]."""
    roll, pitch, yaw = eta[0], eta[1], eta[2]
    cr, sr = casadi.cos(roll), casadi.sin(roll)
    cp, sp = casadi.cos(pitch), casadi.sin(pitch)
    cy, sy = casadi.cos(yaw), casadi.sin(yaw)
    return casadi.vertcat(
        casadi.horzcat(cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        casadi.horzcat(sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        casadi.horzcat(-sp, cp * sr, cp * cr),
    )


def euler_rates_matrix(eta: Expression) -> Expression:
    """T(eta) with eta_dot = T(eta) omega, omega the body angular velocity [rad/s] (ZYX)."""
    roll, pitch = eta[0], eta[1]
    cr, sr = casadi.cos(roll), casadi.sin(roll)
    cp, tp = casadi.cos(pitch), casadi.tan(pitch)
    return casadi.vertcat(
        casadi.horzcat(1, sr * tp, cr * tp),
        casadi.horzcat(0, cr, -sr),
        casadi.horzcat(0, sr / cp, cr / cp),
    )


def quaternion_from_euler(eta: Expression) -> Expression:
    """Unit quaternion (x, y, z, w) of R(eta), Pinocchio's free-flyer ordering."""
    half = eta / 2
    cr, sr = casadi.cos(half[0]), casadi.sin(half[0])
    cp, sp = casadi.cos(half[1]), casadi.sin(half[1])
    cy, sy = casadi.cos(half[2]), casadi.sin(half[2])
    return casadi.vertcat(
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    )


def continuous_dynamics(vehicle: Vehicle | ArticulatedVehicle) -> casadi.Function:
    """x_dot = f(x, u) from Pinocchio's ABA; see the module docstring for x and u (an
    articulated vehicle's: `articulated.articulated_dynamics`, over the tree).

    Built once from SX symbols with the vehicle's inertia, allocation matrix and gravity
    as constants, so it can be called on SX or MX and mapped.

    Returns:
        ``casadi.Function("f", [x, u], [x_dot], ["x", "u"], ["x_dot"])``.
    """
    if not isinstance(vehicle, Vehicle):
        from stlmission.compiler.vehicles.articulated import articulated_dynamics

        return articulated_dynamics(vehicle)
    n_x = state_size(vehicle)
    x = casadi.SX.sym("x", n_x)
    u = casadi.SX.sym("u", vehicle.n_rotors)
    p, eta = x[POSITION], x[ATTITUDE]
    v_world, omega = x[VELOCITY], x[ANGULAR_VELOCITY]
    xi = x[rotor_force_slice(vehicle)]

    R = rotation_from_euler(eta)
    v_body = R.T @ v_world
    q = casadi.vertcat(p, quaternion_from_euler(eta))
    twist = casadi.vertcat(v_body, omega)
    wrench = casadi.DM(allocation_matrix(vehicle)) @ xi  # body frame, about the CoM
    a = load_aba_function()(q, twist, wrench, casadi.DM(aba_inertial_parameters(vehicle)))

    # a[:3] is d/dt of the body-frame components of the velocity; adding omega x v_body
    # gives the body-frame components of the CoM's world acceleration.
    v_world_dot = R @ (a[0:3] + casadi.cross(omega, v_body)) + casadi.DM(vehicle.gravity_vector)
    x_dot = casadi.vertcat(v_world, euler_rates_matrix(eta) @ omega, v_world_dot, a[3:6], u)
    return casadi.Function("f", [x, u], [x_dot], ["x", "u"], ["x_dot"])


def discrete_dynamics(vehicle: Vehicle | ArticulatedVehicle, step: float,
                      substeps: int = 1) -> casadi.Function:
    """x_next = F(x, u): classic RK4 over ``step`` [s], u held constant.

    Args:
        vehicle: The vehicle.
        step: Sampling period T_s [s].
        substeps: RK4 steps of ``step / substeps`` each within one sampling period.

    Returns:
        ``casadi.Function("F", [x, u], [x_next], ["x", "u"], ["x_next"])``, an SX function
        (call it on MX and ``.map(N)`` it freely).
    """
    if step <= 0.0:
        raise ValueError(f"step must be positive, got {step} s")
    if substeps < 1:
        raise ValueError(f"substeps must be >= 1, got {substeps}")
    f = continuous_dynamics(vehicle)
    x = casadi.SX.sym("x", vehicle.layout.state_size)
    u = casadi.SX.sym("u", vehicle.layout.input_size)
    h = step / substeps
    x_next = x
    for _ in range(substeps):
        x_next = rk4_step(f, x_next, u, h)
    return casadi.Function("F", [x, u], [x_next], ["x", "u"], ["x_next"])


def rk4_step(f: Callable[[Expression, Expression], Expression], x: Expression,
             u: Expression, h: Expression | float) -> Expression:
    """One classic RK4 step of ``x_dot = f(x, u)`` over ``h`` [s] (a number or a symbol),
    u held constant."""
    k1 = f(x, u)
    k2 = f(x + h / 2 * k1, u)
    k3 = f(x + h / 2 * k2, u)
    k4 = f(x + h * k3, u)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


COMPILER_FLAGS = ("-O1", "-fPIC", "-shared")  # -O2 compiles much longer for little speed


def compiled_with_derivatives(function: casadi.Function) -> casadi.Function | None:
    """``function`` as generated C with the derivatives an exact-Hessian NLP asks of it.

    The library holds ``name``, ``jac_name`` (Jacobian), ``adj1_name`` (reverse mode) and
    ``jac_adj1_name`` (its Jacobian: the Hessian of a Lagrangian), which is CasADi's
    naming convention for an external's derivatives, so ``.map(N)`` of the result inside
    an MX NLP evaluates compiled code for the Jacobian and the Hessian instead of the
    virtual machine. Compiled once with the system C compiler (``$CC``, else ``gcc``) and
    cached in `codegen.cache_directory` ("planner") by a hash of the function; None (with
    a warning) when no compiler works or ``STLMISSION_NO_COMPILE`` is set, and the caller
    keeps the SX function (the planner's option ``compile = false`` asks for it too).
    """
    name = function.name()

    def parts() -> list[casadi.Function]:
        adjoint = function.reverse(1)
        return [function, function.jacobian(), adjoint, adjoint.jacobian()]

    library = compiled_library(name, parts, function.serialize(), "planner", COMPILER_FLAGS)
    if library is None:
        return None
    try:
        return casadi.external(name, str(library))
    except RuntimeError as error:
        warnings.warn(f"planner dynamics not loaded ({error}); using CasADi's virtual "
                      "machine, which is slower", RuntimeWarning, stacklevel=2)
        return None


def hover_state(
    vehicle: Vehicle | ArticulatedVehicle,
    position: np.ndarray,
    yaw: float = 0.0,
    forces: np.ndarray | None = None,
) -> np.ndarray:
    """State at rest, level, at ``position`` [m] with heading ``yaw`` [rad]; an arm at its
    rest angles (`ArticulatedVehicle.rest_angles`), not moving.

    Args:
        vehicle: The vehicle.
        position: World position [m], shape (3,).
        yaw: Heading [rad].
        forces: Rotor forces [N]; default ``multirotor.hover_forces`` of the vehicle (of
            the arm locked at rest), which makes the state an equilibrium (for an arm, with
            `articulated.hover_torques` at its joints).

    Returns:
        x, shape (layout.state_size,).
    """
    layout = vehicle.layout
    x = np.zeros(layout.state_size)
    x[POSITION] = position
    x[ATTITUDE] = (0.0, 0.0, yaw)
    rigid = vehicle if isinstance(vehicle, Vehicle) else vehicle.rest_vehicle()
    if not isinstance(vehicle, Vehicle):
        x[layout.joint_angles] = vehicle.rest_angles
    x[layout.rotor_forces] = _hover_forces(rigid) if forces is None else forces
    return x


@lru_cache(maxsize=16)
def _hover_forces(vehicle: Vehicle) -> np.ndarray:
    """`multirotor.hover_forces`, once per vehicle (a MILP guess asks it per sample)."""
    forces = hover_forces(vehicle)
    forces.flags.writeable = False
    return forces


def initial_state(mission: CompiledMission, vehicle: Vehicle | ArticulatedVehicle
                  ) -> np.ndarray:
    """x_0 of a mission (`stlmission.Mission`): its start, at rest, hover rotor forces
    (level: roll, pitch from the start are kept only for the attitude state)."""
    start = mission.start or ir.StartState((0.0, 0.0, 0.0))
    x0 = hover_state(vehicle, np.array(start.position, dtype=float), start.rpy[2])
    x0[3:5] = start.rpy[0:2]
    return x0


def newton_euler_dynamics(vehicle: Vehicle, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Reference x_dot written straight from the paper's eq. multirotorDynamics, in NumPy.

    ``p_dot = v``; ``eta_dot = T(eta) omega``; ``m v_dot = m g + R G_f xi``;
    ``J omega_dot = -omega x J omega + G_tau xi``; ``xi_dot = u``. Independent of
    Pinocchio and of the CasADi code above (rotation and rate matrices written again), so
    tests can compare the two.

    Args:
        vehicle: The vehicle.
        x: State, shape (12 + N_p,), ordering as in the module docstring.
        u: Rotor force rates [N/s], shape (N_p,).

    Returns:
        x_dot, shape (12 + N_p,).
    """
    x = np.asarray(x, dtype=float)
    roll, pitch, yaw = x[ATTITUDE]
    v, omega, xi = x[VELOCITY], x[ANGULAR_VELOCITY], x[rotor_force_slice(vehicle)]

    Rx = np.array([[1, 0, 0], [0, np.cos(roll), -np.sin(roll)], [0, np.sin(roll), np.cos(roll)]])
    Ry = np.array(
        [[np.cos(pitch), 0, np.sin(pitch)], [0, 1, 0], [-np.sin(pitch), 0, np.cos(pitch)]]
    )
    Rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    R = Rz @ Ry @ Rx
    # omega = W(eta) eta_dot with W's columns the roll, pitch and yaw axes seen in the body.
    W = np.column_stack([[1.0, 0.0, 0.0], Rx.T @ [0.0, 1.0, 0.0], Rx.T @ Ry.T @ [0.0, 0.0, 1.0]])

    G = allocation_matrix(vehicle)
    J = vehicle.inertia_matrix
    g = vehicle.gravity_vector
    v_dot = g + R @ G[:3] @ xi / vehicle.mass
    omega_dot = np.linalg.solve(J, -np.cross(omega, J @ omega) + G[3:] @ xi)
    eta_dot = np.linalg.solve(W, omega)
    return np.concatenate([v, eta_dot, v_dot, omega_dot, np.asarray(u, dtype=float)])
