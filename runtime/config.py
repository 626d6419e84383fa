"""The runtime configuration: monitor, replanner, plant, controller, random families.

The defaults ship inside the package (``runtime/runtime.toml``; ``specs/runtime.toml`` in a
checkout is a link to it); code never hard-codes those numbers. Errors are
`RuntimeConfigError` with ``file: key: plain sentence``.
"""

from __future__ import annotations

import dataclasses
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
    number,
    read_toml,
)
from stlmission.runtime.disturbances import FAMILIES

__all__ = [
    "DEFAULT_CONFIG_PATH",
    "ControllerConfig",
    "DeviationWeights",
    "MonitorConfig",
    "PlantConfig",
    "ReplannerConfig",
    "RuntimeConfig",
    "RuntimeConfigError",
    "SimulationConfig",
    "load_runtime_config",
]

# package data, so an installed wheel finds its defaults too
DEFAULT_CONFIG_PATH = Path(__file__).resolve().parent / "runtime.toml"


class RuntimeConfigError(ValueError):
    """A runtime config file or override is malformed: ``file: key: sentence``."""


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


@dataclass(frozen=True)
class ReplannerConfig:
    """Recovery problem (paper eq. eventDrivenProblem); see ``specs/runtime.toml``."""

    T_g: float = field(metadata=POSITIVE)
    t_c: float = field(metadata=POSITIVE)
    w_r: float
    w_u: float
    N_r: int = field(metadata=POSITIVE)
    min_recovery_time: float = field(metadata=POSITIVE)
    margin_ramp_time: float = field(metadata=POSITIVE)
    slack_weight: float
    input_scale: float = field(metadata=POSITIVE)
    tilt_limit: float = field(metadata=POSITIVE)
    max_iter: int = field(metadata=POSITIVE)
    solver: str
    qpsol: str
    compiled_dynamics: bool
    predict_step: float = field(metadata=POSITIVE)
    deviation_weights: DeviationWeights
    # extra options of each solver plugin; an absent table means none
    ipopt: Mapping[str, Any] = field(default_factory=dict)
    sqpmethod: Mapping[str, Any] = field(default_factory=dict)
    hpipm: Mapping[str, Any] = field(default_factory=dict)
    fatrop: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class PlantConfig:
    """Plant: integration step [s] and rotor time constant [s]."""

    step: float = field(metadata=POSITIVE)
    rotor_time_constant: float = field(metadata=POSITIVE)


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
class SimulationConfig:
    """Recording period [s] of the flight table and the time [s] flown past the plan."""

    record_step: float = field(metadata=POSITIVE)
    tail: float


@dataclass(frozen=True)
class RuntimeConfig:
    """All runtime settings; ``random`` holds the seeded families' ranges by family name."""

    monitor: MonitorConfig
    replanner: ReplannerConfig
    plant: PlantConfig
    controller: ControllerConfig
    simulation: SimulationConfig
    random: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    source: str = ""

    def replace(self, **sections: Any) -> RuntimeConfig:
        """A copy with whole sections or fields replaced, e.g.
        ``config.replace(replanner={"t_c": 1e-4})``."""
        changes: dict[str, Any] = {}
        for name, value in sections.items():
            current = getattr(self, name)
            if isinstance(value, Mapping) and dataclasses.is_dataclass(current):
                changes[name] = dataclasses.replace(current, **value)
            else:
                changes[name] = value
        return dataclasses.replace(self, **changes)


SECTIONS: dict[str, type] = {
    "monitor": MonitorConfig,
    "replanner": ReplannerConfig,
    "plant": PlantConfig,
    "controller": ControllerConfig,
    "simulation": SimulationConfig,
}
# the random families' range tables, e.g. [random_gusts] (names from `disturbances.FAMILIES`)
RANDOM_TABLES = {f"random_{family.ranges}": family.ranges for family in FAMILIES.values()}
SOLVERS = ("sqpmethod", "fatrop", "ipopt")
# every number of the runtime config is a duration, gain, weight or limit: none is negative
SENTENCES = Sentences(
    every_float=(Rule(lambda value: not value < 0.0, "must be >= 0, got {raw}"),))


def load_runtime_config(
    path: str | Path | None = None, overrides: Mapping[str, str] | None = None
) -> RuntimeConfig:
    """Reads and checks a runtime config.

    Args:
        path: TOML file; default `DEFAULT_CONFIG_PATH` (the packaged defaults).
        overrides: ``{"replanner.t_c": "0.2", ...}``; values are parsed as TOML values.

    Returns:
        The configuration.

    Raises:
        RuntimeConfigError: The file cannot be read, a key is missing, unknown or of the
            wrong type, a value is out of range, or an override names no key.
    """
    source = str(path if path is not None else DEFAULT_CONFIG_PATH)
    table = read_toml(source, RuntimeConfigError, "runtime config")
    for key, text in (overrides or {}).items():
        _apply_override(table, key, text, source)
    return _config_from_table(table, source)


def _apply_override(table: dict[str, Any], key: str, text: str, source: str) -> None:
    parts = key.split(".")
    if len(parts) < 2:
        raise RuntimeConfigError(f"--set {key}: expected section.key=value, e.g. replanner.t_c=0.2")
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        value = text  # a bare word, e.g. solver=sqpmethod
    node = table
    for part in parts[:-1]:
        if part not in node or not isinstance(node[part], dict):
            raise RuntimeConfigError(f"--set {key}: {source} has no section '{part}'")
        node = node[part]
    if parts[-1] not in node:
        raise RuntimeConfigError(
            f"--set {key}: no such key in {source}{did_you_mean(parts[-1], node)}")
    node[parts[-1]] = value


def _config_from_table(table: Mapping[str, Any], source: str) -> RuntimeConfig:
    known = sorted({*SECTIONS, *RANDOM_TABLES})
    for key in table:
        if key not in known:
            raise RuntimeConfigError(
                f"{source}: {key}: unknown section{did_you_mean(key, known)}")
    sections: dict[str, Any] = {}
    for name, cls in SECTIONS.items():
        if name not in table or not isinstance(table[name], Mapping):
            raise RuntimeConfigError(f"{source}: {name}: missing section [{name}]")
        sections[name] = from_table(cls, table[name], source, name, RuntimeConfigError,
                                    SENTENCES)
    replanner: ReplannerConfig = sections["replanner"]
    if replanner.solver not in SOLVERS:
        raise RuntimeConfigError(
            f"{source}: replanner.solver: expected one of {list(SOLVERS)}, "
            f"got {replanner.solver!r}")
    monitor: MonitorConfig = sections["monitor"]
    if replanner.t_c >= monitor.T_e:
        raise RuntimeConfigError(
            f"{source}: replanner.t_c: the budget t_c ({replanner.t_c} s) must be shorter than "
            f"the event period T_e ({monitor.T_e} s)")
    random: dict[str, dict[str, float]] = {}
    for key, value in table.items():
        if key in RANDOM_TABLES:
            if not isinstance(value, Mapping):
                raise RuntimeConfigError(f"{source}: {key}: expected a table")
            random[RANDOM_TABLES[key]] = {
                k: number(v, f"{source}: {key}.{k}", RuntimeConfigError)
                for k, v in value.items()}
    return RuntimeConfig(**sections, random=random, source=source)
