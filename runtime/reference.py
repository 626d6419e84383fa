"""References for the tracking controller: a plan's trajectory table, and the spliced
reference (nominal plan + recovery segments + fallback holds) that the flight follows.

A `Trajectory` holds samples of the paper state x (``compiler.vehicles.dynamics``: p [m], eta [rad],
v world [m/s], omega body [rad/s], xi [N]) and input u = d xi/dt [N/s] and interpolates them
linearly in time (yaw unwrapped first). Past its last sample it holds the last pose at rest
(zero velocity, zero angular velocity, zero u, the last rotor forces); before its first
sample it holds the first.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from stlmission.compiler.vehicles.dynamics import hover_state

__all__ = [
    "KINDS",
    "STATE_COLUMNS",
    "ReferenceSamples",
    "Reference",
    "Segment",
    "Trajectory",
    "hold_trajectory",
    "input_columns",
    "state_columns",
    "trajectory_table",
]

RIGID_COLUMNS = ("p_x", "p_y", "p_z", "roll", "pitch", "yaw", "v_x", "v_y", "v_z",
                 "omega_x", "omega_y", "omega_z")
STATE_COLUMNS = RIGID_COLUMNS


def state_columns(n_rotors: int) -> list[str]:
    """Trajectory-table columns of the paper state, in state order."""
    return [*RIGID_COLUMNS, *(f"xi_{i + 1}" for i in range(n_rotors))]


def input_columns(n_rotors: int) -> list[str]:
    """Trajectory-table columns of the input u [N/s]."""
    return [f"u_{i + 1}" for i in range(n_rotors)]


@dataclass
class Trajectory:
    """Samples ``times`` (K,) [s], ``states`` (K, 12 + N_p), ``inputs`` (K, N_p)."""

    times: np.ndarray
    states: np.ndarray
    inputs: np.ndarray

    def __post_init__(self) -> None:
        self.times = np.asarray(self.times, dtype=float)
        self.states = np.array(self.states, dtype=float)
        self.inputs = np.asarray(self.inputs, dtype=float)
        self.states[:, 5] = np.unwrap(self.states[:, 5])
        self._rest = self.states[-1].copy()
        self._rest[6:12] = 0.0

    @classmethod
    def from_table(cls, table: pd.DataFrame, n_rotors: int) -> Trajectory:
        """From a trajectory table (README "Trajectory tables"); missing ``u_i`` columns are
        the finite differences of ``xi_i``."""
        missing = [c for c in ["t", *state_columns(n_rotors)] if c not in table.columns]
        if missing:
            raise ValueError(f"trajectory table lacks columns {missing}")
        times = table["t"].to_numpy(dtype=float)
        states = table[state_columns(n_rotors)].to_numpy(dtype=float)
        if all(c in table.columns for c in input_columns(n_rotors)):
            inputs = table[input_columns(n_rotors)].to_numpy(dtype=float)
        else:
            inputs = np.zeros((times.size, n_rotors))
            inputs[:-1] = np.diff(states[:, 12:], axis=0) / np.diff(times)[:, None]
        return cls(times, states, inputs)

    @property
    def start(self) -> float:
        """First sample time [s]."""
        return float(self.times[0])

    @property
    def end(self) -> float:
        """Last sample time [s]."""
        return float(self.times[-1])

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(x, u) at time t [s] (see the module docstring for times outside the samples)."""
        times = self.times
        if t >= times[-1]:
            if t == times[-1]:
                return self.states[-1].copy(), self.inputs[-1].copy()
            return self._rest.copy(), np.zeros(self.inputs.shape[1])
        if t <= times[0]:
            return self.states[0].copy(), self.inputs[0].copy()
        k = int(np.searchsorted(times, t, side="right")) - 1
        s = (t - times[k]) / (times[k + 1] - times[k])
        x = self.states[k] + s * (self.states[k + 1] - self.states[k])
        u = self.inputs[k] + s * (self.inputs[k + 1] - self.inputs[k])
        return x, u

    def sample_many(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`sample` at each of ``times`` [s] (M,): x (M, nx) and u (M, N_p), the same
        numbers as M calls of `sample`."""
        t = np.asarray(times, dtype=float)
        knots = self.times
        x = np.empty((t.size, self.states.shape[1]))
        u = np.empty((t.size, self.inputs.shape[1]))
        last, after = t == knots[-1], t > knots[-1]
        first = (t <= knots[0]) & ~last & ~after
        inside = ~(last | after | first)
        x[last], u[last] = self.states[-1], self.inputs[-1]
        x[after], u[after] = self._rest, 0.0
        x[first], u[first] = self.states[0], self.inputs[0]
        ti = t[inside]
        k = np.searchsorted(knots, ti, side="right") - 1
        s = ((ti - knots[k]) / (knots[k + 1] - knots[k]))[:, None]
        x[inside] = self.states[k] + s * (self.states[k + 1] - self.states[k])
        u[inside] = self.inputs[k] + s * (self.inputs[k + 1] - self.inputs[k])
        return x, u


def hold_trajectory(vehicle, position: np.ndarray, yaw: float, time: float) -> Trajectory:
    """A single hover sample at ``position`` [m] with heading ``yaw`` [rad] from ``time`` [s]
    on: level, at rest, hover rotor forces (the replanner's safe fallback)."""
    x = hover_state(vehicle, np.asarray(position, dtype=float), yaw)
    return Trajectory(np.array([time]), x[None, :], np.zeros((1, vehicle.n_rotors)))


@dataclass
class Segment:
    """``trajectory`` replaces the reference on [start, end) [s]; ``kind`` is "recovery"
    or "fallback"; ``event`` indexes the event that made it; ``force`` [N, world] is the
    external force the segment was planned against (its rotor forces already push
    against it, so the controller must not cancel it a second time)."""

    start: float
    end: float
    trajectory: Trajectory
    kind: str
    event: int
    force: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass
class Reference:
    """The reference the flight follows: the nominal plan (switched by an adopted mission
    re-plan), overridden by the most recent segment that covers the time."""

    nominal: Trajectory
    segments: list[Segment] = field(default_factory=list)

    def add(self, segment: Segment) -> None:
        """Splice a segment in; it cuts any earlier segment short at its start."""
        for previous in self.segments:
            if previous.end > segment.start:
                previous.end = segment.start
        self.segments.append(segment)

    def switch_nominal(self, plan: Trajectory, t0: float) -> None:
        """From ``t0`` [s] on, follow ``plan`` (a mission re-plan) as the nominal plan: the
        old nominal is kept before t0 (its history), every segment is cut at t0."""
        for segment in self.segments:
            segment.end = min(segment.end, t0)
        old, new = self.nominal, plan
        before, after = old.times < t0 - 1e-9, new.times >= t0 - 1e-9
        self.nominal = Trajectory(np.concatenate([old.times[before], new.times[after]]),
                                  np.vstack([old.states[before], new.states[after]]),
                                  np.vstack([old.inputs[before], new.inputs[after]]))

    def active(self, t: float) -> Segment | None:
        """The segment in force at t [s], or None for the nominal plan."""
        for segment in reversed(self.segments):
            if segment.start <= t < segment.end:
                return segment
        return None

    def assumed_force(self, t: float) -> np.ndarray:
        """The external force [N, world] the reference in force at t [s] was planned
        against (zero for the nominal plan and fallback holds)."""
        segment = self.active(t)
        return np.zeros(3) if segment is None else segment.force

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, str]:
        """(x*, u*, kind) at t [s]; kind is "nominal", "recovery" or "fallback"."""
        segment = self.active(t)
        if segment is None:
            x, u = self.nominal.sample(t)
            return x, u, "nominal"
        x, u = segment.trajectory.sample(t)
        return x, u, segment.kind

    def sample_many(self, times: np.ndarray) -> ReferenceSamples:
        """`sample` and `assumed_force` at each of ``times`` [s] (M,)."""
        t = np.asarray(times, dtype=float)
        if not self.segments:  # the nominal plan throughout
            x, u = self.nominal.sample_many(t)
            return ReferenceSamples(x, u, np.zeros(t.size, dtype=int), np.zeros((t.size, 3)))
        which = np.full(t.size, -1)
        for i, segment in enumerate(self.segments):  # a later segment wins, as in `active`
            which[(segment.start <= t) & (t < segment.end)] = i
        x = np.empty((t.size, self.nominal.states.shape[1]))
        u = np.empty((t.size, self.nominal.inputs.shape[1]))
        kind = np.zeros(t.size, dtype=int)
        force = np.zeros((t.size, 3))
        for i in np.unique(which):
            rows = which == i
            if i < 0:
                x[rows], u[rows] = self.nominal.sample_many(t[rows])
                continue
            segment = self.segments[i]
            x[rows], u[rows] = segment.trajectory.sample_many(t[rows])
            kind[rows] = KINDS.index(segment.kind)
            force[rows] = segment.force
        return ReferenceSamples(x, u, kind, force)


KINDS = ("nominal", "recovery", "fallback")  # a reference sample's kind, by index


@dataclass(frozen=True)
class ReferenceSamples:
    """The reference at M times: x* (M, nx), u* (M, N_p), the kind's index in `KINDS` (M,)
    and the external force [N, world] it was planned against (M, 3)."""

    states: np.ndarray
    inputs: np.ndarray
    kind: np.ndarray
    force: np.ndarray

    def head(self, count: int) -> ReferenceSamples:
        """The first ``count`` samples."""
        return ReferenceSamples(self.states[:count], self.inputs[:count], self.kind[:count],
                                self.force[:count])


def trajectory_table(times: np.ndarray, states: np.ndarray, inputs: np.ndarray,
                     c_f: float) -> pd.DataFrame:
    """A trajectory table (columns t, p_x .. omega_z, xi_i, rotor_speed_i [Hz], u_i) from
    samples; c_f [N/Hz^2] gives rotor speeds sqrt(xi / c_f)."""
    n = states.shape[1] - 12
    table: dict[str, np.ndarray] = {"t": np.asarray(times, dtype=float)}
    for i, name in enumerate(state_columns(n)):
        table[name] = states[:, i]
    for i in range(n):
        table[f"rotor_speed_{i + 1}"] = np.sqrt(np.maximum(states[:, 12 + i], 0.0) / c_f)
    for i, name in enumerate(input_columns(n)):
        table[name] = inputs[:, i]
    return pd.DataFrame(table)
