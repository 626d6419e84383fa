"""A multirotor plan's trajectory: its RK4 dynamics, re-simulation (what is verified),
energy, trajectory table and summary."""

from __future__ import annotations

from functools import lru_cache

import casadi
import numpy as np
import pandas as pd

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.semantics.signals import rotor_columns
from stlmission.compiler.vehicles.dynamics import (
    compiled_with_derivatives,
    discrete_dynamics,
    hover_state,
    initial_state,
)
from stlmission.compiler.vehicles.multirotor import Vehicle


@lru_cache(maxsize=8)
def rk4_dynamics(vehicle: Vehicle, step: float, substeps: int) -> casadi.Function:
    """The one-step RK4 dynamics (an SX function), built once per vehicle and clock."""
    return discrete_dynamics(vehicle, step, substeps)


@lru_cache(maxsize=8)
def nlp_dynamics(vehicle: Vehicle, step: float, substeps: int,
                 compile: bool) -> casadi.Function:
    """The NLP's one-step dynamics: with ``compile``, generated C with its derivatives
    (`dynamics.compiled_with_derivatives`) when a C compiler works, else the SX function."""
    F = rk4_dynamics(vehicle, step, substeps)
    if not compile:
        return F
    return compiled_with_derivatives(F) or F


def stage_energy(states, vehicle: Vehicle):
    """l_k = sum_i c_f Omega_i^{3/2} + 1/2 m |v|^2 + 1/2 omega^T J omega per column of a
    state matrix (CasADi or NumPy), Omega_i = xi_i / c_f [Hz^2] (paper units)."""
    lib = casadi if isinstance(states, casadi.MX | casadi.SX | casadi.DM) else np
    xi = states[12:12 + vehicle.n_rotors, :]
    v = states[6:9, :]
    w = states[9:12, :]
    J = np.diag(vehicle.inertia_matrix)
    rotor = lib.sum1(vehicle.c_f * (lib.fmax(xi, 0) / vehicle.c_f) ** 1.5) \
        if lib is casadi else np.sum(vehicle.c_f * (np.maximum(xi, 0) / vehicle.c_f) ** 1.5,
                                     axis=0)
    kinetic_v = 0.5 * vehicle.mass * (lib.sum1(v**2) if lib is casadi else np.sum(v**2, 0))
    Jw = casadi.DM(J) * w**2 if lib is casadi else J[:, None] * w**2
    kinetic_w = 0.5 * (lib.sum1(Jw) if lib is casadi else np.sum(Jw, 0))
    return rotor + kinetic_v + kinetic_w


def hover_stage_energy(vehicle: Vehicle) -> float:
    """l_k of hovering at rest (the unit of the normalised energy)."""
    x = hover_state(vehicle, np.zeros(3))
    return float(stage_energy(x[:, None], vehicle)[0])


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
    """The trajectory columns (README "Trajectory tables") of a state/input sequence."""
    vehicle = mission.vehicle
    n = vehicle.n_rotors
    N = states.shape[1] - 1
    names = ["p_x", "p_y", "p_z", "roll", "pitch", "yaw", "v_x", "v_y", "v_z",
             "omega_x", "omega_y", "omega_z"]
    table = {"t": np.arange(N + 1) * mission.step}
    table.update({name: states[i] for i, name in enumerate(names)})
    xi = states[12:12 + n]
    for i, name in enumerate(rotor_columns("xi", n)):
        table[name] = xi[i]
    speeds = np.sqrt(np.maximum(xi, 0.0) / vehicle.c_f)
    for i, name in enumerate(rotor_columns("rotor_speed", n)):
        table[name] = speeds[i]
    u = np.column_stack([inputs, np.zeros((n, 1))])  # u_N is not used: 0
    for i, name in enumerate(rotor_columns("u", n)):
        table[name] = u[i]
    return pd.DataFrame(table)


def stage_summary(mission: CompiledMission, states: np.ndarray) -> dict[str, float]:
    """Energy (paper units and normalised), peak rotor speed [Hz], peak speed [m/s] and
    path length [m] of a state sequence."""
    vehicle = mission.vehicle
    energy = float(np.sum(stage_energy(states, vehicle)))
    xi = states[12:12 + vehicle.n_rotors]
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
    `trajectory_table`)."""
    n = mission.vehicle.n_rotors
    names = ["p_x", "p_y", "p_z", "roll", "pitch", "yaw", "v_x", "v_y", "v_z",
             "omega_x", "omega_y", "omega_z", *rotor_columns("xi", n)]
    states = np.vstack([table[name].to_numpy(dtype=float) for name in names])
    inputs = np.vstack([table[name].to_numpy(dtype=float)
                        for name in rotor_columns("u", n)])[:, :-1]
    return states, inputs
