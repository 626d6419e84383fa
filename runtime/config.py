"""The runtime configuration: monitor, replanner, plant, controller, random families.

The defaults ship inside the package (``runtime/runtime.toml``; ``specs/runtime.toml`` in a
checkout is a link to it); code never hard-codes those numbers. Errors are
`RuntimeConfigError` with ``file: key: plain sentence``; the checks across keys, the bounds
a flight needs and the blame of ``--runtime`` overrides are `runtime.config_checks`.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stlmission.compiler.toml_schema import (
    POSITIVE,
    Rule,
    Sentences,
    did_you_mean,
    from_table,
    read_toml,
    rules,
)
from stlmission.runtime.config_checks import (
    RuntimeConfigError,
    blame_overrides,
    check_sections,
    random_ranges,
)
from stlmission.runtime.disturbance_families import FAMILIES
from stlmission.runtime.envelope import EnvelopeConfig

__all__ = [
    "DEFAULT_CONFIG_PATH",
    "ArmConfig",
    "ControllerConfig",
    "DeviationWeights",
    "EnvelopeConfig",
    "MonitorConfig",
    "BUDGET_CLOCKS",
    "PLANT_BACKENDS",
    "PlantConfig",
    "ReplannerConfig",
    "RuntimeConfig",
    "RuntimeConfigError",
    "SimulationConfig",
    "WorkerConfig",
    "load_runtime_config",
    "runtime_config_from_table",
]

# package data, so an installed wheel finds its defaults too
DEFAULT_CONFIG_PATH = Path(__file__).resolve().parent / "runtime.toml"


@dataclass(frozen=True)
class MonitorConfig:
    """Event monitor: zeta [m], T_e [s], kappa_crit [m] (paper Table tableParamters) and the
    lookahead [s] of the predicted-margin check (0: the paper's check only)."""

    zeta: float = field(metadata=POSITIVE)
    T_e: float = field(metadata=POSITIVE)
    kappa_crit: float
    lookahead: float


@dataclass(frozen=True)
class DeviationWeights:
    """Relative weights of the state groups in ``w_r ||x - x*||^2`` (units: 1/unit^2)."""

    position: float
    attitude: float
    velocity: float
    angular_velocity: float
    rotor_force: float
    terminal: float


BUDGET_CLOCKS = ("wall", "cpu")


@dataclass(frozen=True)
class ReplannerConfig:
    """Recovery problem (paper eq. eventDrivenProblem); see ``specs/runtime.toml``."""

    T_g: float = field(metadata=POSITIVE)
    t_c: float = field(metadata=POSITIVE)
    w_r: float
    w_u: float
    N_r: int = field(metadata=rules(Rule(lambda value: 1 <= value <= 10_000,
                                         "must be between 1 and 10000, got {raw}")))
    min_recovery_time: float = field(metadata=POSITIVE)
    margin_ramp_time: float = field(metadata=POSITIVE)
    slack_weight: float
    input_scale: float = field(metadata=POSITIVE)
    tilt_limit: float = field(metadata=rules(Rule(lambda value: 0.0 < value < math.pi / 2,
                                                  "must be in (0, pi/2) rad, got {raw}")))
    max_iter: int = field(metadata=rules(Rule(lambda value: 1 <= value <= 1_000_000,
                                              "must be between 1 and 1000000, got {raw}")))
    solver: str
    qpsol: str
    compiled_dynamics: bool
    predict_step: float = field(metadata=POSITIVE)
    deviation_weights: DeviationWeights
    # which clock judges a solve against t_c: the wall clock (a real flight), or the
    # process's CPU time (a loaded machine then flies as an idle one would)
    budget_clock: str = field(default="wall", metadata=rules(Rule(
        lambda value: value in BUDGET_CLOCKS,
        f"expected one of {list(BUDGET_CLOCKS)}, got {{raw!r}}")))
    # extra options of each solver plugin; an absent table means none
    ipopt: Mapping[str, Any] = field(default_factory=dict)
    sqpmethod: Mapping[str, Any] = field(default_factory=dict)
    hpipm: Mapping[str, Any] = field(default_factory=dict)
    fatrop: Mapping[str, Any] = field(default_factory=dict)


PLANT_BACKENDS = ("compiled", "python")
ARM_FEEDFORWARDS = ("motion", "inputs")


@dataclass(frozen=True)
class PlantConfig:
    """Plant: integration step [s], rotor time constant [s] and the flight loop's backend:
    "compiled" (controller and plant as generated C, `runtime.flight_step`) or "python"
    (`Plant.step` and `TrackingController.command` period by period, the reference)."""

    step: float = field(metadata=POSITIVE)
    rotor_time_constant: float = field(metadata=POSITIVE)
    backend: str = field(default="compiled", metadata=rules(Rule(
        lambda value: value in PLANT_BACKENDS,
        f"expected one of {list(PLANT_BACKENDS)}, got {{raw!r}}")))


@dataclass(frozen=True)
class ControllerConfig:
    """Tracking controller gains and period (units per field in ``specs/runtime.toml``)."""

    period: float = field(metadata=POSITIVE)
    position_gain: float
    velocity_gain: float
    integral_gain: float
    integral_limit: float
    attitude_gain: float
    rate_gain: float
    observer_gain: float


@dataclass(frozen=True)
class ArmConfig:
    """Joint tracking of an articulated vehicle's arm (`runtime.arm_controller`): the
    natural frequency [rad/s] and damping ratio [-] of each joint's error dynamics, and
    where the reference's accelerations come from: "motion" (its velocities) or "inputs"
    (the plan's rotor forces and joint torques through the tree's ABA)."""

    joint_frequency: float = field(metadata=POSITIVE)
    joint_damping: float = field(metadata=POSITIVE)
    feedforward: str = field(default="motion", metadata=rules(Rule(
        lambda value: value in ARM_FEEDFORWARDS,
        f"expected one of {list(ARM_FEEDFORWARDS)}, got {{raw!r}}")))


@dataclass(frozen=True)
class SimulationConfig:
    """Recording period [s] of the flight table and the time [s] flown past the plan."""

    record_step: float = field(metadata=POSITIVE)
    tail: float


@dataclass(frozen=True)
class WorkerConfig:
    """The third trigger, "the worker moved" (``docs/runtime.md``): a mission re-plan when
    the observed pose of a moving frame differs from the active plan's by more than
    ``position_threshold`` [m] or ``angle_threshold`` [rad]; the observation carries
    Gaussian noise of ``position_noise`` [m] and ``angle_noise`` [rad] (standard
    deviations, per axis and on the yaw); ``replan = false`` only records the trigger.
    ``t_c`` [s] is a mission re-plan's budget: it plans from the first mission sample at
    or after t_l + t_c. Unlike the recovery's t_c it may exceed T_e: a move is re-planned
    once, and the checks go on meanwhile on the plan in force."""

    t_c: float = field(metadata=POSITIVE)
    position_threshold: float = field(metadata=POSITIVE)
    angle_threshold: float = field(metadata=POSITIVE)
    position_noise: float
    angle_noise: float
    replan: bool
    planner_max_iter: int = field(metadata=rules(Rule(lambda value: 1 <= value <= 100_000,
                                                      "must be between 1 and 100000, got {raw}")))
    planner_rounds: int = field(metadata=rules(Rule(lambda value: 1 <= value <= 10,
                                                    "must be between 1 and 10, got {raw}")))
    planner_max_wall_time: float = field(metadata=POSITIVE)


@dataclass(frozen=True)
class RuntimeConfig:
    """All runtime settings; ``random`` holds the seeded families' ranges by family name."""

    monitor: MonitorConfig
    replanner: ReplannerConfig
    plant: PlantConfig
    controller: ControllerConfig
    arm: ArmConfig
    simulation: SimulationConfig
    envelope: EnvelopeConfig
    worker: WorkerConfig
    random: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    source: str = ""

    def replace(self, **sections: Any) -> RuntimeConfig:
        """A copy with whole sections or fields replaced, e.g.
        ``config.replace(replanner={"t_c": 1e-4})``; checked across sections as a file is
        (`RuntimeConfigError`), so a what-if is one the CLI can also run."""
        changes: dict[str, Any] = {}
        for name, value in sections.items():
            current = getattr(self, name)
            if isinstance(value, Mapping) and dataclasses.is_dataclass(current):
                changes[name] = dataclasses.replace(current, **value)
            else:
                changes[name] = value
        config = dataclasses.replace(self, **changes)
        check_sections(vars(config), f"{self.source} (replaced)")
        return config


SECTIONS: dict[str, type] = {
    "monitor": MonitorConfig,
    "replanner": ReplannerConfig,
    "plant": PlantConfig,
    "controller": ControllerConfig,
    "arm": ArmConfig,
    "simulation": SimulationConfig,
    "envelope": EnvelopeConfig,
    "worker": WorkerConfig,
}
# the random families' range tables, e.g. [random_gusts] (names from
# `disturbance_families.FAMILIES`)
RANDOM_TABLES = {f"random_{family.ranges}": family.ranges for family in FAMILIES.values()}
RANDOM_KEYS = {family.ranges: family.keys for family in FAMILIES.values()}
# every number of the runtime config is a duration, gain, weight or limit: none is negative,
# none is infinite or nan
SENTENCES = Sentences(
    finite=True,
    number="expected a finite number, got {raw!r}",
    every_float=(Rule(lambda value: not value < 0.0, "must be >= 0, got {raw}"),))


def load_runtime_config(
    path: str | Path | None = None, overrides: Mapping[str, str] | None = None,
    flag: str = "--runtime",
) -> RuntimeConfig:
    """Reads and checks a runtime config.

    Args:
        path: TOML file; default `DEFAULT_CONFIG_PATH` (the packaged defaults).
        overrides: ``{"replanner.t_c": "0.2", ...}``; values are parsed as TOML values.
        flag: The command-line flag the overrides came from, named in their errors.

    Returns:
        The configuration.

    Raises:
        RuntimeConfigError: The file cannot be read, a key is missing, unknown or of the
            wrong type, a value is out of range, or an override names no key.
    """
    source = str(path if path is not None else DEFAULT_CONFIG_PATH)
    table = read_toml(source, RuntimeConfigError, "runtime config")
    for key, text in (overrides or {}).items():
        _apply_override(table, key, text, source, flag)
    try:
        return runtime_config_from_table(table, source)
    except RuntimeConfigError as error:
        raise blame_overrides(error, source, overrides or {}, flag) from None


def _apply_override(table: dict[str, Any], key: str, text: str, source: str,
                    flag: str) -> None:
    parts = key.split(".")
    if len(parts) < 2:
        raise RuntimeConfigError(
            f"{flag} {key}: expected section.key=value, e.g. replanner.t_c=0.2")
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        value = text  # a bare word, e.g. solver=sqpmethod
    node = table
    for part in parts[:-1]:
        if part not in node or not isinstance(node[part], dict):
            raise RuntimeConfigError(f"{flag} {key}: {source} has no section '{part}'"
                                     f"{did_you_mean(part, node)}")
        node = node[part]
    if parts[-1] not in node:
        raise RuntimeConfigError(
            f"{flag} {key}: no such key in {source}{did_you_mean(parts[-1], node)}")
    node[parts[-1]] = value


# sections that only some vehicles use: when a config leaves one out, the packaged
# defaults (`DEFAULT_CONFIG_PATH`) fill it in
OPTIONAL_SECTIONS = ("arm",)
# keys added after their section: a config written before them takes the packaged default
ADDED_KEYS = {"worker": ("t_c",)}


def runtime_config_from_table(table: Mapping[str, Any], source: str) -> RuntimeConfig:
    """The runtime config from a parsed TOML table; ``source`` names it in errors.

    Raises:
        RuntimeConfigError: As `load_runtime_config`.
    """
    known = sorted({*SECTIONS, *RANDOM_TABLES})
    for key in table:
        if key not in known:
            raise RuntimeConfigError(
                f"{source}: {key}: unknown section{did_you_mean(key, known)}")
    sections: dict[str, Any] = {}
    for name, cls in SECTIONS.items():
        if name in OPTIONAL_SECTIONS and name not in table:
            # a config written before the section existed keeps working: its defaults
            table = {**table, name: read_toml(str(DEFAULT_CONFIG_PATH), RuntimeConfigError,
                                              "runtime config")[name]}
        if name not in table or not isinstance(table[name], Mapping):
            raise RuntimeConfigError(f"{source}: {name}: missing section [{name}]")
        sections[name] = from_table(cls, table[name], source, name, RuntimeConfigError,
                                    SENTENCES, _added_defaults(name))
    check_sections(sections, source)
    random: dict[str, dict[str, float]] = {}
    for key, value in table.items():
        if key in RANDOM_TABLES:
            family = RANDOM_TABLES[key]
            random[family] = random_ranges(value, RANDOM_KEYS[family], f"{source}: {key}")
    return RuntimeConfig(**sections, random=random, source=source)


def _added_defaults(section: str) -> dict[str, Any]:
    """The packaged values of ``section``'s `ADDED_KEYS`."""
    if section not in ADDED_KEYS:
        return {}
    packaged = read_toml(str(DEFAULT_CONFIG_PATH), RuntimeConfigError, "runtime config")
    return {key: packaged[section][key] for key in ADDED_KEYS[section]}
