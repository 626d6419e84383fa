"""Vehicles without rotors: single and double integrators in 2-D or 3-D, and the unicycle.

Discrete-time models at the mission's step h [s], stlpy's conventions (forward Euler; with
h = 1 s they are stlpy's `DoubleIntegrator(d)` matrices and `Unicycle(dt)` exactly)::

    single_integrator  state p (d)              input v (d)      p+ = p + h v
    double_integrator  state (p, v) (2d)        input a (d)      p+ = p + h v,  v+ = v + h a
    unicycle           state (p_x, p_y, heading) input (speed, turn_rate)
                       p+ = p + h speed (cos heading, sin heading)
                       heading+ = heading + h turn_rate

The model *is* the discrete-time system (as in stlpy), so re-simulating the inputs
reproduces the planned states exactly and verification scores that re-simulation.

Vehicle file (TOML), units SI::

    name = "..."
    kind = "double_integrator"          # or single_integrator, unicycle
    dimension = 2                       # 2 or 3 (a unicycle is planar)
    position_bounds = [0.0, 10.0]       # [m], every axis; or one [lo, hi] per axis
    velocity_bounds = [-1.0, 1.0]       # [m/s]: state (double) or input (single integrator)
    input_bounds = [-0.5, 0.5]          # [m/s^2] per axis (double integrator)
    heading_bounds / speed_bounds / turn_rate_bounds   # [rad], [m/s], [rad/s] (unicycle)
    state_cost = [...]                  # diagonal of Q, one entry per state
    input_cost = [...]                  # diagonal of R, one entry per input

Absent bounds are unbounded. The mission's ``energy`` (``minimize w * energy -
robustness``) is then stlpy's quadratic running cost ``sum_k x_k' Q x_k + u_k' R u_k``
over the N+1 samples (u_N = 0), not normalised, so that ``w = 1`` is stlpy's objective
``-rho + sum cost``.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import casadi
import numpy as np

from stlmission.compiler.semantics.casadi_margins import SPEED_EPSILON
from stlmission.compiler.semantics.signals import PLANNED_KINDS
from stlmission.compiler.toml_schema import reject_unknown_keys
from stlmission.compiler.vehicles.multirotor import VehicleError

__all__ = ["KinematicVehicle", "load_kinematic_vehicle"]

KEYS = ("name", "kind", "dimension", "position_bounds", "velocity_bounds", "input_bounds",
        "heading_bounds", "speed_bounds", "turn_rate_bounds", "state_cost", "input_cost")
AXES = "xyz"


@dataclass(frozen=True)
class KinematicVehicle:
    """A vehicle of one of `signals.PLANNED_KINDS`, as read from its file.

    Bounds are arrays over the state (``nx``) and input (``nu``) components, +-inf where
    the file gives none; costs are the diagonals of Q and R.
    """

    name: str
    kind: str
    dimension: int
    state_lower: np.ndarray
    state_upper: np.ndarray
    input_lower: np.ndarray
    input_upper: np.ndarray
    state_cost: np.ndarray
    input_cost: np.ndarray

    @property
    def nx(self) -> int:
        return self.state_lower.size

    @property
    def nu(self) -> int:
        return self.input_lower.size

    @property
    def linear(self) -> bool:
        """Whether x+ = A x + B u (the integrators)."""
        return self.kind != "unicycle"

    @property
    def state_columns(self) -> tuple[str, ...]:
        """Trajectory-table columns of the state (README "Trajectory tables")."""
        p = tuple(f"p_{a}" for a in AXES[: self.dimension])
        if self.kind == "unicycle":
            return ("p_x", "p_y", "heading")
        if self.kind == "double_integrator":
            return p + tuple(f"v_{a}" for a in AXES[: self.dimension])
        return p

    @property
    def input_columns(self) -> tuple[str, ...]:
        if self.kind == "unicycle":
            return ("speed", "turn_rate")
        if self.kind == "double_integrator":
            return tuple(f"a_{a}" for a in AXES[: self.dimension])
        return tuple(f"v_{a}" for a in AXES[: self.dimension])

    def step(self, x, u, h: float):
        """x+ for states x (nx, n) and inputs u (nu, n), NumPy or CasADi, step h [s]."""
        d = self.dimension
        if self.kind == "single_integrator":
            return x + h * u
        if self.kind == "double_integrator":
            return _vertcat(x[:d, :] + h * x[d:, :], x[d:, :] + h * u)
        lib = casadi if isinstance(x, casadi.SX | casadi.MX) else np
        speed, heading = u[0:1, :], x[2:3, :]
        return _vertcat(x[0:1, :] + h * speed * lib.cos(heading),
                        x[1:2, :] + h * speed * lib.sin(heading), heading + h * u[1:2, :])

    def linear_model(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) of x+ = A x + B u; only for the integrators."""
        if not self.linear:
            raise ValueError("a unicycle has no linear model")
        eye = np.eye(self.nx)
        A = np.column_stack([self.step(eye[:, [i]], np.zeros((self.nu, 1)), h)
                             for i in range(self.nx)])
        B = np.column_stack([self.step(np.zeros((self.nx, 1)), np.eye(self.nu)[:, [i]], h)
                             for i in range(self.nu)])
        return A, B

    def rollout(self, x0: np.ndarray, inputs: np.ndarray, h: float) -> np.ndarray:
        """States (nx, N+1) of inputs (nu, N) from x0."""
        states = np.empty((self.nx, inputs.shape[1] + 1))
        states[:, 0] = x0
        for k in range(inputs.shape[1]):
            states[:, k + 1] = self.step(states[:, k:k + 1], inputs[:, k:k + 1], h)[:, 0]
        return states

    def start_state(self, position, yaw: float) -> np.ndarray:
        """x_0 at ``position`` [m], at rest; a unicycle's heading is the start's yaw [rad]."""
        d = self.dimension
        x0 = np.zeros(self.nx)
        x0[:d] = np.asarray(position, dtype=float)[:d]
        if self.kind == "unicycle":
            x0[2] = yaw
        return x0

    def signals(self, states, inputs) -> dict:
        """Vehicle signals (width, N+1) of states (nx, N+1) and inputs (nu, N), CasADi or
        NumPy; inputs are signals at the samples they act from, u_N = 0."""
        lib = casadi if isinstance(states, casadi.SX | casadi.MX | casadi.DM) else np
        last = lib.DM.zeros(self.nu, 1) if lib is casadi else np.zeros((self.nu, 1))
        u = casadi.horzcat(inputs, last) if lib is casadi else np.hstack([inputs, last])
        d = self.dimension
        if self.kind == "unicycle":
            return {"position": states[0:2, :], "heading": states[2:3, :],
                    "speed": u[0:1, :], "turn_rate": u[1:2, :]}
        velocity = states[d:, :] if self.kind == "double_integrator" else u
        out = {"position": states[:d, :], "velocity": velocity}
        if self.kind == "double_integrator":
            out["acceleration"] = u
            squares = casadi.sum1(velocity**2) if lib is casadi else np.sum(velocity**2, 0)
            out["speed"] = lib.sqrt(squares + SPEED_EPSILON)
        return out

    def energy(self, states, inputs):
        """sum_k x_k' Q x_k + u_k' R u_k (module docstring), CasADi or NumPy."""
        if isinstance(states, casadi.SX | casadi.MX):
            return (casadi.sum2(casadi.DM(self.state_cost).T @ states**2)
                    + casadi.sum2(casadi.DM(self.input_cost).T @ inputs**2))
        return float(self.state_cost @ np.sum(states**2, axis=1)
                     + self.input_cost @ np.sum(inputs**2, axis=1))

    def speeds(self, states: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """|velocity| [m/s] per sample (N+1)."""
        signals = self.signals(states, inputs)
        if "velocity" in signals:
            return np.linalg.norm(signals["velocity"], axis=0)
        return np.abs(signals["speed"][0])


def _vertcat(*parts):
    if isinstance(parts[0], casadi.SX | casadi.MX | casadi.DM):
        return casadi.vertcat(*parts)
    return np.vstack(parts)


def load_kinematic_vehicle(path: str | Path) -> KinematicVehicle:
    """Read a vehicle file of kind single_integrator, double_integrator or unicycle.

    Raises `VehicleError` naming the file and the key for unknown keys, wrong lengths or
    empty bounds.
    """
    with Path(path).open("rb") as handle:
        document = tomllib.load(handle)
    return kinematic_from_table(document, str(path))


def kinematic_from_table(document: dict, source: str) -> KinematicVehicle:
    """A kinematic vehicle from a vehicle file's table (``source`` names it in errors)."""
    reject_unknown_keys(document, KEYS, f"{source}:", VehicleError, separator=" ",
                        hint="; did you mean '{}'?")
    kind = document.get("kind")
    if kind not in PLANNED_KINDS:
        raise VehicleError(f"{source}: kind: expected one of {list(PLANNED_KINDS)}, got {kind!r}")
    d = 2 if kind == "unicycle" else document.get("dimension")
    if isinstance(d, bool) or not isinstance(d, int) or d not in (2, 3):
        raise VehicleError(f"{source}: dimension: a {kind} moves in 2 or 3 dimensions")

    def bounds(key: str, count: int) -> tuple[np.ndarray, np.ndarray]:
        value = document.get(key)
        if value is None:
            return np.full(count, -np.inf), np.full(count, np.inf)
        array = _numbers(value, key, source)
        if np.any(np.isnan(array)):
            raise VehicleError(f"{source}: {key}: a bound is nan")
        if array.shape == (2,):
            array = np.tile(array, (count, 1))
        if array.shape != (count, 2):
            raise VehicleError(f"{source}: {key}: expected [lo, hi] or {count} of them")
        if np.any(array[:, 0] > array[:, 1]):
            raise VehicleError(f"{source}: {key}: a lower bound exceeds its upper bound")
        return array[:, 0], array[:, 1]

    if kind == "unicycle":
        state = [bounds("position_bounds", 2), bounds("heading_bounds", 1)]
        control = [bounds("speed_bounds", 1), bounds("turn_rate_bounds", 1)]
    elif kind == "double_integrator":
        state = [bounds("position_bounds", d), bounds("velocity_bounds", d)]
        control = [bounds("input_bounds", d)]
    else:
        state = [bounds("position_bounds", d)]
        control = [bounds("velocity_bounds", d)]
    lower, upper = (np.concatenate([b[i] for b in state]) for i in (0, 1))
    input_lower, input_upper = (np.concatenate([b[i] for b in control]) for i in (0, 1))

    def cost(key: str, count: int) -> np.ndarray:
        array = _numbers(document.get(key, [0.0] * count), key, source)
        if array.shape != (count,) or not np.all((array >= 0) & np.isfinite(array)):
            raise VehicleError(f"{source}: {key}: expected {count} numbers >= 0")
        return array

    return KinematicVehicle(
        name=str(document.get("name", Path(source).stem)), kind=kind, dimension=d,
        state_lower=lower, state_upper=upper, input_lower=input_lower,
        input_upper=input_upper, state_cost=cost("state_cost", lower.size),
        input_cost=cost("input_cost", input_lower.size))


def _numbers(value: object, key: str, source: str) -> np.ndarray:
    """A (nested) list of TOML numbers as floats; anything else is a `VehicleError`."""
    def numeric(item: object) -> bool:
        if isinstance(item, list):
            return all(numeric(each) for each in item)
        return isinstance(item, int | float) and not isinstance(item, bool)

    if not isinstance(value, list) or not numeric(value):
        raise VehicleError(f"{source}: {key}: expected a list of numbers, got {value!r}")
    try:
        return np.asarray(value, dtype=float)
    except ValueError:  # ragged lists
        raise VehicleError(f"{source}: {key}: the lists have different lengths") from None
