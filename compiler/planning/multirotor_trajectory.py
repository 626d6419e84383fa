"""A multirotor plan's trajectory: its RK4 dynamics, re-simulation (what is verified),
energy, trajectory table and summary."""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING

import casadi
import numpy as np
import pandas as pd

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.semantics.signals import (
    ANGULAR_VELOCITY_COLUMNS,
    EULER_COLUMNS,
    POSITION_COLUMNS,
    VELOCITY_COLUMNS,
    TrajectoryError,
    joint_columns,
    rotor_columns,
)
from stlmission.compiler.vehicles.dynamics import (
    compiled_with_derivatives,
    continuous_dynamics,
    discrete_dynamics,
    hover_state,
    initial_state,
    rk4_step,
)
from stlmission.compiler.vehicles.multirotor import Vehicle
from stlmission.compiler.vehicles.state_layout import StateLayout
from stlmission.compiler.walk import signal_names

if TYPE_CHECKING:
    from stlmission.compiler.planning.options import PlannerOptions
    from stlmission.compiler.vehicles.articulated import ArticulatedVehicle

# the base's columns, in state order (p, eta, v, omega)
BASE_COLUMNS = (*POSITION_COLUMNS, *EULER_COLUMNS, *VELOCITY_COLUMNS,
                *ANGULAR_VELOCITY_COLUMNS)


@lru_cache(maxsize=8)
def rk4_dynamics(vehicle: Vehicle | ArticulatedVehicle, step: float,
                 substeps: int) -> casadi.Function:
    """The one-step RK4 dynamics (an SX function), built once per vehicle and clock."""
    return discrete_dynamics(vehicle, step, substeps)


@lru_cache(maxsize=8)
def nlp_dynamics(vehicle: Vehicle | ArticulatedVehicle, step: float, substeps: int,
                 compile: bool) -> casadi.Function:
    """The NLP's one-step dynamics: with ``compile``, generated C with its derivatives
    (`dynamics.compiled_with_derivatives`) when a C compiler works, else the SX function.
    An articulated vehicle compiles its continuous dynamics and steps them in MX: its RK4
    step with the step's Hessian is about 30 MB of C (gcc: over 15 min), f with f's 1 MB."""
    F = rk4_dynamics(vehicle, step, substeps)
    if not compile:
        return F
    if vehicle.layout.n_joints:
        f = compiled_with_derivatives(continuous_dynamics(vehicle))
        return F if f is None else stepped(f, vehicle.layout, step, substeps)
    return compiled_with_derivatives(F) or F


def stepped(f: casadi.Function, layout: StateLayout, step: float,
            substeps: int) -> casadi.Function:
    """``F(x, u)``: ``substeps`` RK4 steps of ``f`` over ``step`` [s], an MX function
    calling ``f`` (so its derivatives are ``f``'s own, e.g. compiled)."""
    x = casadi.MX.sym("x", layout.state_size)
    u = casadi.MX.sym("u", layout.input_size)
    x_next = x
    for _ in range(substeps):
        x_next = rk4_step(f, x_next, u, step / substeps)
    return casadi.Function("F", [x, u], [x_next], ["x", "u"], ["x_next"])


def final_rest(vehicle: Vehicle | ArticulatedVehicle, state, last_input):
    """CasADi rows that are 0 when the last rotor forces hold the final ``state`` and the
    arm's last commanded accelerations (those of ``last_input``, the input of step N-1)
    are zero: zero linear, angular and joint accelerations; 6 + n_j rows, so a controller
    can keep hovering after the plan ends."""
    layout = vehicle.layout
    u = casadi.vertcat(casadi.DM.zeros(layout.n_rotors),
                       last_input[layout.joint_accelerations])
    x_dot = continuous_dynamics(vehicle)(state, u)
    return casadi.vertcat(x_dot[6:12], x_dot[layout.joint_rates])  # x_dot's q_ddot rows


def stage_energy(states, vehicle: Vehicle | ArticulatedVehicle):
    """l_k = sum_i c_f Omega_i^{3/2} + 1/2 m |v|^2 + 1/2 omega^T J omega per column of a
    state matrix (CasADi or NumPy), Omega_i = xi_i / c_f [Hz^2] (paper units); an arm's
    m and J are those of the arm at rest (`joint_energy` adds its joints)."""
    lib = casadi if isinstance(states, casadi.MX | casadi.SX | casadi.DM) else np
    layout = vehicle.layout
    xi = states[layout.rotor_forces, :]
    v = states[layout.velocity, :]
    w = states[layout.omega, :]
    J = np.diag(vehicle.inertia_matrix)
    rotor = lib.sum1(vehicle.c_f * (lib.fmax(xi, 0) / vehicle.c_f) ** 1.5) \
        if lib is casadi else np.sum(vehicle.c_f * (np.maximum(xi, 0) / vehicle.c_f) ** 1.5,
                                     axis=0)
    kinetic_v = 0.5 * vehicle.mass * (lib.sum1(v**2) if lib is casadi else np.sum(v**2, 0))
    Jw = casadi.DM(J) * w**2 if lib is casadi else J[:, None] * w**2
    kinetic_w = 0.5 * (lib.sum1(Jw) if lib is casadi else np.sum(Jw, 0))
    return rotor + kinetic_v + kinetic_w


def joint_energy(torques):
    """sum over steps and joints of tau_j^2 [N^2 m^2] of a joint torque matrix (n_j, N)
    (`joint_torques`), CasADi or NumPy: the servos' copper losses up to their constants, so
    holding the arm against gravity costs too (|tau q_dot|, the mechanical power, would make
    it free)."""
    if isinstance(torques, casadi.MX | casadi.SX | casadi.DM):
        return casadi.sumsqr(torques)
    return float(np.sum(np.asarray(torques) ** 2))


def trajectory_energy(states, torques, vehicle: Vehicle | ArticulatedVehicle):
    """sum_k l_k (`stage_energy`) + `joint_energy` of the joint ``torques`` (n_j, N): the
    energy term before normalising."""
    stages = stage_energy(states, vehicle)
    total = casadi.sum2(stages) if isinstance(states, casadi.MX | casadi.SX | casadi.DM) \
        else float(np.sum(stages))
    return total + joint_energy(torques)


def normalised_energy(states, torques, vehicle: Vehicle | ArticulatedVehicle, steps: int):
    """`trajectory_energy` / ((steps + 1) l_hover): 1 for hovering the whole horizon of a
    plan of ``steps`` steps; a window's share of it for a window's columns."""
    return trajectory_energy(states, torques, vehicle) / ((steps + 1)
                                                         * hover_stage_energy(vehicle))


def regularisation(layout: StateLayout, states, inputs, options: PlannerOptions,
                   steps: int):
    """The objective's regularisation (CasADi) of a plan of ``steps`` samples, or a
    window's share of it (its own columns, the same normalisation):
    ``input_regularisation`` sum(u^2) / steps over the inputs (nu, <= steps) plus
    ``yaw_rate_regularisation`` sum(omega_z^2) / (steps + 1) over the states' body yaw
    rates [rad/s] (nx, <= steps + 1)."""
    yaw_rates = states[layout.omega.start + 2, :]
    return (options.input_regularisation * casadi.sumsqr(inputs) / steps
            + options.yaw_rate_regularisation * casadi.sumsqr(yaw_rates) / (steps + 1))


def joint_torques(vehicle: Vehicle | ArticulatedVehicle, states, inputs,
                  compile: bool = True):
    """The joint torques [N m] (n_j, N) that give each step's commanded joint
    accelerations in its starting state (`articulated.joint_torque_function`) of states
    (nx, >= N) and inputs (nu, N): CasADi for CasADi arguments (the mapped function,
    `torque_function`; ``compile``: its generated C, for an NLP's derivatives), else
    NumPy (from the SX function: as fast on a table, and nothing to compile); (0, N)
    without joints."""
    N = inputs.shape[1]
    symbolic = isinstance(inputs, casadi.MX | casadi.SX)
    if not vehicle.layout.n_joints or N == 0:  # CasADi maps over at least one step
        n_j = vehicle.layout.n_joints
        return type(inputs)(n_j, N) if symbolic else np.zeros((n_j, N))
    function = torque_function(vehicle, compile and symbolic)
    torques = function.map(N)(states[:, :N], inputs)
    return torques if symbolic else np.array(torques)


def reads_torques(mission: CompiledMission) -> bool:
    """Whether the mission's formula reads a joint torque (``joint.NAME.torque``)."""
    return any(name.endswith(".torque") for name in signal_names(mission.formula))


def effort_limits(vehicle: Vehicle | ArticulatedVehicle, steps: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) [N m] of ``casadi.vec`` of a (n_j, steps) joint torque matrix: the
    URDF's efforts; empty without joints."""
    upper = np.tile([joint.effort for joint in getattr(vehicle, "joints", ())], steps)
    return -upper, upper


@lru_cache(maxsize=8)
def torque_function(vehicle: ArticulatedVehicle, compile: bool = True) -> casadi.Function:
    """`articulated.joint_torque_function`, with ``compile`` as generated C with its
    derivatives when a C compiler works (`dynamics.compiled_with_derivatives`)."""
    from stlmission.compiler.vehicles.articulated import joint_torque_function

    function = joint_torque_function(vehicle)
    return (compiled_with_derivatives(function) if compile else None) or function


def hover_stage_energy(vehicle: Vehicle | ArticulatedVehicle) -> float:
    """l_k of hovering at rest (the unit of the normalised energy)."""
    x = hover_state(vehicle, np.zeros(3))
    return float(stage_energy(x[:, None], vehicle)[0])


def hold_inputs(vehicle: Vehicle | ArticulatedVehicle, steps: int) -> np.ndarray:
    """Inputs (nu, steps) that keep a hover state at rest: zero rotor-force rates and zero
    joint accelerations."""
    return np.zeros((vehicle.layout.input_size, steps))


def simulate(mission: CompiledMission, inputs: np.ndarray, substeps: int,
             prefix: np.ndarray | None = None) -> np.ndarray:
    """Re-simulate ``inputs`` (nu, N) from x_0 with RK4 at ``substeps`` per sample;
    states (nx, N+1). ``prefix``: states (nx, j+1) of samples 0..j that were flown; the
    inputs are then simulated from its last column on."""
    vehicle = mission.vehicle
    F = rk4_dynamics(vehicle, mission.step, substeps)
    flown = initial_state(mission, vehicle)[:, None] if prefix is None else prefix
    j = flown.shape[1] - 1
    if j == inputs.shape[1]:
        return flown.copy()
    rollout = F.mapaccum(inputs.shape[1] - j)
    states = np.array(rollout(flown[:, j], inputs[:, j:]))
    return np.column_stack([flown, states])


def trajectory_table(mission: CompiledMission, states: np.ndarray,
                     inputs: np.ndarray) -> pd.DataFrame:
    """The trajectory columns (README "Trajectory tables") of a state/input sequence: the
    base's, then an arm's ``q_NAME``, ``qd_NAME``, ``qdd_NAME`` (the commanded
    acceleration) and ``tau_NAME`` (`joint_torques`) per joint; the inputs' columns of
    the last sample are 0 (no step follows it)."""
    vehicle = mission.vehicle
    layout = vehicle.layout
    n = layout.n_rotors
    N = states.shape[1] - 1
    table = {"t": np.arange(N + 1) * mission.step}
    table.update({name: states[i] for i, name in enumerate(BASE_COLUMNS)})
    xi = states[layout.rotor_forces]
    for i, name in enumerate(rotor_columns("xi", n)):
        table[name] = xi[i]
    speeds = np.sqrt(np.maximum(xi, 0.0) / vehicle.c_f)
    for i, name in enumerate(rotor_columns("rotor_speed", n)):
        table[name] = speeds[i]
    u = np.column_stack([inputs, np.zeros((layout.input_size, 1))])  # u_N is not used: 0
    for i, name in enumerate(rotor_columns("u", n)):
        table[name] = u[layout.rotor_force_rates][i]
    torques = np.column_stack([joint_torques(vehicle, states, inputs),
                               np.zeros((layout.n_joints, 1))])
    for prefix, rows in (("q", states[layout.joint_angles]), ("qd", states[layout.joint_rates]),
                         ("qdd", u[layout.joint_accelerations]), ("tau", torques)):
        for i, name in enumerate(joint_columns(prefix, layout.joints)):
            table[name] = rows[i]
    return pd.DataFrame(table)


def stage_summary(mission: CompiledMission, states: np.ndarray,
                  inputs: np.ndarray | None = None) -> dict[str, float]:
    """Energy (paper units and normalised; `trajectory_energy` with ``inputs``), peak rotor
    speed [Hz], peak speed [m/s] and path length [m] of a state sequence."""
    vehicle = mission.vehicle
    energy = float(np.sum(stage_energy(states, vehicle)))
    if inputs is not None:
        energy += joint_energy(joint_torques(vehicle, states, inputs))
    xi = states[vehicle.layout.rotor_forces]
    speeds = np.sqrt(np.maximum(xi, 0.0) / vehicle.c_f)
    steps = np.diff(states[0:3], axis=1)
    return {
        "energy": energy,
        "energy_normalised": energy / (states.shape[1] * hover_stage_energy(vehicle)),
        "peak_rotor_speed": float(speeds.max()),
        "peak_speed": float(np.linalg.norm(states[6:9], axis=0).max()),
        "path_length": float(np.linalg.norm(steps, axis=0).sum()),
    }


def table_states(mission: CompiledMission, table: pd.DataFrame
                 ) -> tuple[np.ndarray, np.ndarray]:
    """States (nx, N+1) and inputs (nu, N) of a multirotor trajectory table (the inverse of
    `trajectory_table`), in the vehicle's `StateLayout`."""
    layout = mission.vehicle.layout
    names = [*BASE_COLUMNS, *joint_columns("q", layout.joints),
             *joint_columns("qd", layout.joints), *rotor_columns("xi", layout.n_rotors)]
    inputs = [*rotor_columns("u", layout.n_rotors), *joint_columns("qdd", layout.joints)]
    missing = [name for name in (*names, *inputs) if name not in table.columns]
    if missing:
        raise TrajectoryError(f"the trajectory has no column {missing[0]!r}")
    states = np.vstack([table[name].to_numpy(dtype=float) for name in names])
    controls = np.vstack([table[name].to_numpy(dtype=float) for name in inputs])[:, :-1]
    return states, controls
