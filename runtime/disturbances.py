"""Disturbances of a flight: gusts, impulses, wind, rotor faults, the worker moving.

A disturbance file is TOML with one array of tables per kind (``[[gust]]``, ...; the keys
and units of each kind are in ``docs/runtime.md``). Errors are `DisturbanceError`:
``file: key: plain sentence``. The seeded random families of sweeps are in
`runtime.disturbance_families`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from stlmission.compiler.semantics.geometry import FramePose, rotation_matrix
from stlmission.compiler.toml_schema import (
    POSITIVE,
    Rule,
    Sentences,
    did_you_mean,
    from_table,
    read_toml,
    rules,
)
from stlmission.compiler.vehicles.multirotor import Vehicle

if TYPE_CHECKING:  # the runtime config imports the families, which import this module
    from stlmission.runtime.config import RuntimeConfig

__all__ = [
    "DisturbanceError",
    "DisturbanceWarning",
    "Disturbances",
    "FlightSpan",
    "Gust",
    "Impulse",
    "PhysicalRange",
    "RotorLoss",
    "Wind",
    "WorkerMove",
    "load_disturbances",
]


class DisturbanceError(ValueError):
    """A disturbance file or description is malformed: ``file: key: sentence``."""


class DisturbanceWarning(UserWarning):
    """A disturbance drawn from a random family that cannot act on this flight (it starts
    after the flight ends): the flight is flown without it (``file: key: sentence``)."""


# the checks of a disturbance file's values (`toml_schema.from_table` reads the fields)
_NON_NEGATIVE = rules(Rule(lambda value: value >= 0.0, "must not be negative, got {raw}"))
_FRACTION = rules(Rule(lambda value: 0.0 <= value <= 1.0, "must be between 0 and 1, got {raw}"))
_SHAPES = ("step", "smooth")
_SHAPE = rules(Rule(lambda value: value in _SHAPES,
                    f"expected one of {list(_SHAPES)}, got {{raw!r}}"))
_ROTOR = "expected a rotor number 1, 2, ..., got {raw!r}"
_SENTENCES = Sentences(string="expected a non-empty string, got {raw!r}", integer=_ROTOR,
                       number="expected a finite number, got {raw!r}",
                       vector="expected 3 finite numbers, got {raw!r}",
                       finite=True, non_empty=True)


@dataclass(frozen=True)
class Gust:
    """Force [N, world] and torque [N m, body] on [start, start + duration) [s]."""

    force: tuple[float, float, float]
    start: float = field(metadata=_NON_NEGATIVE)
    duration: float = field(metadata=POSITIVE)
    torque: tuple[float, float, float] = (0.0, 0.0, 0.0)
    shape: str = field(default="step", metadata=_SHAPE)

    def factor(self, t: float) -> float:
        """The gust's strength at t [s], in [0, 1]."""
        s = (t - self.start) / self.duration
        if s < 0.0 or s >= 1.0:
            return 0.0
        return 1.0 if self.shape == "step" else 0.5 * (1.0 - math.cos(2.0 * math.pi * s))


@dataclass(frozen=True)
class Impulse:
    """Impulse [N s, world] and angular impulse [N m s, body] at ``time`` [s]."""

    impulse: tuple[float, float, float]
    time: float = field(metadata=_NON_NEGATIVE)
    angular: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Wind:
    """Air velocity [m/s] (mean + sinusoid) through linear drag [N s/m] on [start, end)."""

    velocity: tuple[float, float, float]
    drag: float = field(metadata=POSITIVE)
    amplitude: tuple[float, float, float] = (0.0, 0.0, 0.0)
    frequency: float = field(default=0.0, metadata=_NON_NEGATIVE)
    phase: float = 0.0
    start: float = field(default=0.0, metadata=_NON_NEGATIVE)
    duration: float = field(default=math.inf, metadata=POSITIVE)

    def force(self, t: float, vehicle_velocity: np.ndarray) -> np.ndarray:
        """Drag force [N, world] at t [s] on a vehicle moving at ``vehicle_velocity`` [m/s]."""
        if not self.start <= t < self.start + self.duration:
            return np.zeros(3)
        air = np.array(self.velocity) + np.array(self.amplitude) * math.sin(
            2.0 * math.pi * self.frequency * t + self.phase)
        return self.drag * (air - vehicle_velocity)


@dataclass(frozen=True)
class RotorLoss:
    """Rotor ``rotor`` (1-based) at ``efficiency`` from ``start`` [s], ramped over ``ramp``."""

    rotor: int = field(metadata=rules(Rule(lambda value: value >= 1, _ROTOR)))
    efficiency: float = field(metadata=_FRACTION)
    start: float = field(metadata=_NON_NEGATIVE)
    ramp: float = field(default=0.0, metadata=_NON_NEGATIVE)

    def factor(self, t: float) -> float:
        """The rotor's efficiency at t [s]."""
        if t < self.start:
            return 1.0
        if self.ramp <= 0.0 or t >= self.start + self.ramp:
            return self.efficiency
        return 1.0 + (self.efficiency - 1.0) * (t - self.start) / self.ramp


@dataclass(frozen=True)
class WorkerMove:
    """Frame ``frame`` shifted by ``offset`` [m] and turned by ``yaw`` [rad] from ``start``
    [s], as a jump (duration 0) or a linear drift over ``duration`` [s]."""

    frame: str
    start: float = field(metadata=_NON_NEGATIVE)
    offset: tuple[float, float, float]
    yaw: float = 0.0
    duration: float = field(default=0.0, metadata=_NON_NEGATIVE)

    def fraction(self, t: float) -> float:
        """How much of the move has happened at t [s], in [0, 1]."""
        if t < self.start:
            return 0.0
        if self.duration <= 0.0:
            return 1.0
        return min(1.0, (t - self.start) / self.duration)


@dataclass
class Disturbances:
    """All disturbances of a flight (any mix of the kinds)."""

    gusts: list[Gust] = field(default_factory=list)
    impulses: list[Impulse] = field(default_factory=list)
    winds: list[Wind] = field(default_factory=list)
    rotor_losses: list[RotorLoss] = field(default_factory=list)
    workers: list[WorkerMove] = field(default_factory=list)
    sources: list[str] = field(default_factory=list)
    # the entries drawn from a seeded random family (`disturbance_families` lists them):
    # one that cannot act is a warning, not an error
    drawn: list[Any] = field(default_factory=list, repr=False, compare=False)

    def __add__(self, other: Disturbances) -> Disturbances:
        return Disturbances(self.gusts + other.gusts, self.impulses + other.impulses,
                            self.winds + other.winds, self.rotor_losses + other.rotor_losses,
                            self.workers + other.workers, self.sources + other.sources,
                            self.drawn + other.drawn)

    def is_empty(self) -> bool:
        """True when nothing disturbs the flight."""
        return not (self.gusts or self.impulses or self.winds or self.rotor_losses
                    or self.workers)

    def wrench(self, t: float, vehicle_velocity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """External force [N, world] and torque [N m, body] at t [s]."""
        force = np.zeros(3)
        torque = np.zeros(3)
        for gust in self.gusts:
            factor = gust.factor(t)
            if factor:
                force += factor * np.array(gust.force)
                torque += factor * np.array(gust.torque)
        for wind in self.winds:
            force += wind.force(t, vehicle_velocity)
        return force, torque

    def impulses_in(self, t0: float, t1: float) -> list[Impulse]:
        """Impulses with ``t0 <= time < t1`` [s]."""
        return [i for i in self.impulses if t0 <= i.time < t1]

    def efficiency(self, t: float, n_rotors: int) -> np.ndarray:
        """Per-rotor efficiency at t [s], shape (N_p,)."""
        out = np.ones(n_rotors)
        for loss in self.rotor_losses:
            out[loss.rotor - 1] *= loss.factor(t)
        return out

    def frame_poses(self, t: float, nominal: Mapping[str, FramePose]) -> dict[str, FramePose]:
        """Frame poses at t [s]: the nominal ones moved by the worker disturbances."""
        poses = dict(nominal)
        for move in self.workers:
            s = move.fraction(t)
            if s == 0.0 or move.frame not in poses:
                continue
            pose = poses[move.frame]
            turn = rotation_matrix(0.0, 0.0, s * move.yaw)
            poses[move.frame] = FramePose(
                np.asarray(pose.position) + s * np.array(move.offset),
                turn @ np.asarray(pose.rotation))
        return poses

    def check_against(self, frame_names: Sequence[str], vehicle: Vehicle,
                      plan: Any = None, config: RuntimeConfig | None = None) -> None:
        """Raises DisturbanceError for a worker frame the mission lacks, a rotor index the
        vehicle lacks, a value that is not finite, or one beyond the physical range of
        `PhysicalRange` for this vehicle (the sentence names the limit and its figure).

        Given the plan (a trajectory table with its ``t`` column [s]) and the runtime
        ``config``, also one that can never act on the flight (`FlightSpan.check`): it
        starts at or after the flight's end (the plan's end plus ``[simulation] tail``) or
        ends before its start, or a gust or wind that lasts less than a control period.
        Such an entry drawn from a random family is a `DisturbanceWarning` instead: a
        sweep's draw is flown without it."""
        where = "; ".join(self.sources) or "disturbances"
        for i, move in enumerate(self.workers):
            if move.frame not in frame_names:
                raise DisturbanceError(
                    f"{where}: worker[{i}].frame: the mission has no frame '{move.frame}' "
                    f"(frames: {', '.join(frame_names) or 'none'})")
        n_rotors = vehicle.n_rotors
        for i, loss in enumerate(self.rotor_losses):
            if not 1 <= loss.rotor <= n_rotors:
                raise DisturbanceError(
                    f"{where}: rotor_loss[{i}].rotor: the vehicle has rotors 1..{n_rotors}, "
                    f"got {loss.rotor}")
        for kind, attribute in ((k, a) for k, (_, a) in _CLASSES.items()):
            for i, entry in enumerate(getattr(self, attribute)):
                _check_finite(entry, f"{where}: {kind}[{i}]")
        limits = PhysicalRange.of(vehicle)
        for i, gust in enumerate(self.gusts):
            limits.check(f"{where}: gust[{i}].force", _norm(gust.force), limits.force, "N",
                         "10 times the vehicle's weight")
            limits.check(f"{where}: gust[{i}].torque", _norm(gust.torque), limits.torque,
                         "N m", "10 times its weight on its longest rotor arm")
        for i, impulse in enumerate(self.impulses):
            limits.check(f"{where}: impulse[{i}].impulse", _norm(impulse.impulse),
                         limits.impulse, "N s", f"a change of speed of {SPEED_CHANGE_MAX:g} m/s")
            limits.check(f"{where}: impulse[{i}].angular", _norm(impulse.angular),
                         limits.angular_impulse, "N m s",
                         f"a change of rate of {RATE_CHANGE_MAX:g} rad/s")
        for i, wind in enumerate(self.winds):
            air = _norm(wind.velocity) + _norm(wind.amplitude)
            limits.check(f"{where}: wind[{i}].velocity", air, AIR_SPEED_MAX, "m/s",
                         "the strongest hurricane (|velocity| + |amplitude|)")
            limits.check(f"{where}: wind[{i}].drag", wind.drag * air, limits.force, "N",
                         "10 times the vehicle's weight (drag times the air speed)")
        span = FlightSpan.of(plan, config)
        if span is None:
            return
        for kind, attribute in ((k, a) for k, (_, a) in _CLASSES.items()):
            for i, entry in enumerate(getattr(self, attribute)):
                problem = span.check(entry, kind, f"{where}: {kind}[{i}]")
                if problem is None:
                    continue
                if any(entry is d for d in self.drawn):
                    warnings.warn(f"{problem}; this draw is flown without it",
                                  DisturbanceWarning, stacklevel=2)
                else:
                    raise DisturbanceError(problem)


@dataclass(frozen=True)
class FlightSpan:
    """When a flight applies disturbances: from ``start`` [s] (the plan's first sample) to
    ``end`` [s] (its last sample plus ``tail`` [s]), sampled once per control ``period``
    [s] (gusts and wind are read at each period's start, so a shorter one may be missed or
    stretched to a whole period)."""

    start: float
    end: float
    tail: float
    period: float

    @classmethod
    def of(cls, plan: Any, config: RuntimeConfig | None) -> FlightSpan | None:
        """The span of flying ``plan`` (a table with ``t`` [s]) with ``config``; None
        without either (or without a ``t`` column: the flight itself refuses that)."""
        if plan is None or config is None or "t" not in plan or not len(plan["t"]):
            return None
        times = np.asarray(plan["t"], dtype=float)
        tail = config.simulation.tail
        return cls(float(times[0]), float(times[-1]) + tail, tail, config.controller.period)

    def check(self, entry: Any, kind: str, where: str) -> str | None:
        """Why ``entry`` (of ``kind``: gust, impulse, wind, rotor_loss, worker) can never
        act on this flight (``where.key: sentence``), or None when it can."""
        name = kind.replace("_", " ")
        if isinstance(entry, Impulse):
            key, begins, ends = "time", entry.time, entry.time
        elif isinstance(entry, Gust | Wind):
            key, begins, ends = "start", entry.start, entry.start + entry.duration
        else:  # a rotor loss or a worker move stays from its start on
            key, begins, ends = "start", entry.start, math.inf
        if begins >= self.end:
            verb = "comes" if isinstance(entry, Impulse) else "starts"
            return (f"{where}.{key}: the {name} {verb} at {begins:g} s, but the flight ends "
                    f"at {self.end:g} s (the plan's last sample {self.end - self.tail:g} s "
                    f"+ [simulation] tail {self.tail:g} s): it never acts")
        if ends < self.start or (ends == self.start and not isinstance(entry, Impulse)):
            return (f"{where}.{key}: the {name} is over at {ends:g} s, before the flight "
                    f"starts at {self.start:g} s: it never acts")
        if isinstance(entry, Gust | Wind) and entry.duration < self.period:
            return (f"{where}.duration: the {name} lasts {entry.duration:g} s, less than one "
                    f"control period ({self.period:g} s, at which the flight reads "
                    "disturbances): it would be missed or stretched to a whole period"
                    + ("; a short push is an [[impulse]]" if isinstance(entry, Gust) else ""))
        return None


@dataclass(frozen=True)
class PhysicalRange:
    """The largest disturbance a flight accepts for one vehicle (``docs/runtime.md``):
    force [N] and torque [N m] of 10 times the weight (on the longest rotor arm), impulses
    that change the speed by `SPEED_CHANGE_MAX` [m/s] or the rate by `RATE_CHANGE_MAX`
    [rad/s]. Anything within it is flown; a flight it drives out of its envelope ends as
    diverged."""

    force: float
    torque: float
    impulse: float
    angular_impulse: float

    @classmethod
    def of(cls, vehicle: Vehicle) -> PhysicalRange:
        weight = vehicle.mass * vehicle.gravity
        arm = max((_norm(r.position) for r in vehicle.rotors), default=1.0)
        inertia = float(np.max(np.linalg.eigvalsh(vehicle.inertia_matrix)))
        return cls(WEIGHTS_MAX * weight, WEIGHTS_MAX * weight * arm,
                   vehicle.mass * SPEED_CHANGE_MAX, inertia * RATE_CHANGE_MAX)

    @staticmethod
    def check(where: str, value: float, limit: float, unit: str, meaning: str) -> None:
        """Raises DisturbanceError when ``value`` exceeds ``limit`` (both in ``unit``)."""
        if value > limit:
            raise DisturbanceError(
                f"{where}: {value:.4g} {unit} is beyond the physical range of this flight, "
                f"{limit:.4g} {unit} ({meaning})")


WEIGHTS_MAX = 10.0  # [-] gust force / vehicle weight
SPEED_CHANGE_MAX = 20.0  # [m/s] of one impulse
RATE_CHANGE_MAX = 50.0  # [rad/s] of one angular impulse
AIR_SPEED_MAX = 100.0  # [m/s] wind: beyond any hurricane gust


def _norm(vector: Sequence[float]) -> float:
    return math.hypot(*(float(v) for v in vector))  # no overflow warning near 1e308


def _check_finite(entry: Any, where: str) -> None:
    """Every number of a disturbance is finite (an infinite wind duration excepted)."""
    for name in entry.__dataclass_fields__:
        value = getattr(entry, name)
        if isinstance(value, str):
            continue
        values = np.asarray(value, dtype=float).ravel()
        allowed_inf = isinstance(entry, Wind) and name == "duration" and values[0] == math.inf
        if not allowed_inf and not np.all(np.isfinite(values)):
            raise DisturbanceError(f"{where}.{name}: expected finite numbers, got {value!r}")


# --- files ----------------------------------------------------------------------------

_CLASSES: dict[str, tuple[type, str]] = {  # kind -> (class, `Disturbances` list)
    "gust": (Gust, "gusts"), "impulse": (Impulse, "impulses"), "wind": (Wind, "winds"),
    "rotor_loss": (RotorLoss, "rotor_losses"), "worker": (WorkerMove, "workers"),
}
DEFAULT_WORKER_FRAME = "operator"
# how `disturbance_families` names a draw: "random_gusts(seed=3, count=1)"


def load_disturbances(path: str | Path) -> Disturbances:
    """Reads a disturbance file (see the module docstring).

    Raises:
        DisturbanceError: The file cannot be read or parsed, or a key is unknown, missing
            or has a wrong value; the message names the file and the key.
    """
    table = read_toml(path, DisturbanceError, "disturbance file")
    return disturbances_from_table(table, str(path))


def disturbances_from_table(table: Mapping[str, Any], source: str) -> Disturbances:
    """Disturbances from a parsed TOML table; ``source`` names it in errors. A table with
    no entry at all (empty, or only empty arrays such as ``gust = []``) is an error."""
    if not table or all(isinstance(v, list) and not v for v in table.values()):
        raise DisturbanceError(
            f"{source}: the file describes no disturbance; add e.g. a [[gust]] table")
    out = Disturbances(sources=[source])
    for kind, entries in table.items():
        if kind not in _CLASSES:
            raise DisturbanceError(f"{source}: {kind}: unknown disturbance kind"
                                   f"{did_you_mean(kind, _CLASSES)}; "
                                   f"known kinds are {', '.join(_CLASSES)}")
        if not isinstance(entries, list):
            raise DisturbanceError(f"{source}: {kind}: write it as an array of tables, "
                                   f"[[{kind}]]")
        cls, attribute = _CLASSES[kind]
        for index, entry in enumerate(entries):
            prefix = f"{kind}[{index}]"
            if not isinstance(entry, Mapping):
                raise DisturbanceError(f"{source}: {prefix}: expected a table")
            defaults = {"frame": DEFAULT_WORKER_FRAME} if kind == "worker" else None
            getattr(out, attribute).append(from_table(
                cls, entry, source, prefix, DisturbanceError, _SENTENCES, defaults))
    return out


# --- seeded random families -----------------------------------------------------------
