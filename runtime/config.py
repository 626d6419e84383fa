"""The runtime configuration (``specs/runtime.toml``): monitor, replanner, plant, controller.

Every number a user may change lives in that file (the paper's Table "tableParamters"
values are its defaults); code never hard-codes them. ``load_runtime_config(path,
overrides)`` reads it, checks every key and type, and applies ``section.key=value``
overrides (the CLI's ``--set``). Errors are `RuntimeConfigError` with ``file: key: plain
sentence``.
"""

from __future__ import annotations

import dataclasses
import difflib
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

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

DEFAULT_CONFIG_PATH = Path(__file__).resolve().parents[1] / "specs" / "runtime.toml"


class RuntimeConfigError(ValueError):
    """A runtime config file or override is malformed: ``file: key: sentence``."""


@dataclass(frozen=True)
class MonitorConfig:
    """Event monitor: zeta [m], T_e [s], kappa_crit [m] (paper Table tableParamters) and the
    lookahead [s] of the predicted-margin check (0: the paper's check only)."""

    zeta: float
    T_e: float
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

    T_g: float
    t_c: float
    w_r: float
    w_u: float
    N_r: int
    min_recovery_time: float
    margin_ramp_time: float
    slack_weight: float
    input_scale: float
    tilt_limit: float
    max_iter: int
    solver: str
    qpsol: str
    compiled_dynamics: bool
    predict_step: float
    deviation_weights: DeviationWeights
    # extra options of each solver plugin; an absent table means none
    ipopt: Mapping[str, Any] = field(default_factory=dict)
    sqpmethod: Mapping[str, Any] = field(default_factory=dict)
    hpipm: Mapping[str, Any] = field(default_factory=dict)
    fatrop: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class PlantConfig:
    """Plant: integration step [s] and rotor time constant [s]."""

    step: float
    rotor_time_constant: float


@dataclass(frozen=True)
class ControllerConfig:
    """Tracking controller gains and period (units per field in ``specs/runtime.toml``)."""

    period: float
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

    record_step: float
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
RANDOM_PREFIX = "random_"
POSITIVE = {
    "monitor": ("zeta", "T_e"),
    "replanner": ("T_g", "t_c", "N_r", "min_recovery_time", "margin_ramp_time", "input_scale",
                  "tilt_limit", "max_iter", "predict_step"),
    "plant": ("step", "rotor_time_constant"),
    "controller": ("period",),
    "simulation": ("record_step",),
}
SOLVERS = ("sqpmethod", "fatrop", "ipopt")


def load_runtime_config(
    path: str | Path | None = None, overrides: Mapping[str, str] | None = None
) -> RuntimeConfig:
    """Reads and checks a runtime config.

    Args:
        path: TOML file; default ``specs/runtime.toml``.
        overrides: ``{"replanner.t_c": "0.2", ...}``; values are parsed as TOML values.

    Returns:
        The configuration.

    Raises:
        RuntimeConfigError: The file cannot be read, a key is missing, unknown or of the
            wrong type, a value is out of range, or an override names no key.
    """
    source = str(path if path is not None else DEFAULT_CONFIG_PATH)
    try:
        with open(source, "rb") as stream:
            table = tomllib.load(stream)
    except OSError as error:
        raise RuntimeConfigError(
            f"{source}: cannot read runtime config: {error.strerror}") from None
    except tomllib.TOMLDecodeError as error:
        raise RuntimeConfigError(f"{source}: invalid TOML: {error}") from None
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
        close = difflib.get_close_matches(parts[-1], list(node), n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise RuntimeConfigError(f"--set {key}: no such key in {source}{hint}")
    node[parts[-1]] = value


def _config_from_table(table: Mapping[str, Any], source: str) -> RuntimeConfig:
    known = set(SECTIONS)
    for key in table:
        if key not in known and not key.startswith(RANDOM_PREFIX):
            close = difflib.get_close_matches(key, sorted(known), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise RuntimeConfigError(f"{source}: {key}: unknown section{hint}")
    sections: dict[str, Any] = {}
    for name, cls in SECTIONS.items():
        if name not in table or not isinstance(table[name], Mapping):
            raise RuntimeConfigError(f"{source}: {name}: missing section [{name}]")
        sections[name] = _dataclass_from(cls, table[name], source, name)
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
        if key.startswith(RANDOM_PREFIX):
            if not isinstance(value, Mapping):
                raise RuntimeConfigError(f"{source}: {key}: expected a table")
            random[key[len(RANDOM_PREFIX):]] = {
                k: _number(v, f"{key}.{k}", source) for k, v in value.items()}
    return RuntimeConfig(**sections, random=random, source=source)


def reject_unknown_keys(table: Mapping[str, Any], known, where: str,
                        error: type[Exception]) -> None:
    """Raise ``error("where.key: unknown key (did you mean ...?)")`` for a key not known."""
    for key in table:
        if key not in known:
            close = difflib.get_close_matches(key, list(known), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise error(f"{where}.{key}: unknown key{hint}")


def _dataclass_from(cls: type, table: Mapping[str, Any], source: str, prefix: str) -> Any:
    fields = {f.name: f for f in dataclasses.fields(cls)}
    reject_unknown_keys(table, fields, f"{source}: {prefix}", RuntimeConfigError)
    values: dict[str, Any] = {}
    for name, spec in fields.items():
        where = f"{prefix}.{name}"
        if name not in table and spec.default_factory is not dataclasses.MISSING:
            continue  # an optional table (solver options)
        if name not in table:
            raise RuntimeConfigError(f"{source}: {where}: missing key")
        raw = table[name]
        kind = spec.type if isinstance(spec.type, str) else getattr(spec.type, "__name__", "")
        if kind == "DeviationWeights":
            if not isinstance(raw, Mapping):
                raise RuntimeConfigError(f"{source}: {where}: expected a table")
            values[name] = _dataclass_from(DeviationWeights, raw, source, where)
        elif kind == "int":
            if isinstance(raw, bool) or not isinstance(raw, int):
                raise RuntimeConfigError(f"{source}: {where}: expected an integer, got {raw!r}")
            values[name] = raw
        elif kind.startswith("Mapping"):
            if not isinstance(raw, Mapping):
                raise RuntimeConfigError(f"{source}: {where}: expected a table")
            values[name] = dict(raw)
        elif kind == "bool":
            if not isinstance(raw, bool):
                raise RuntimeConfigError(f"{source}: {where}: expected true or false, got {raw!r}")
            values[name] = raw
        elif kind == "str":
            if not isinstance(raw, str):
                raise RuntimeConfigError(f"{source}: {where}: expected a string, got {raw!r}")
            values[name] = raw
        else:
            values[name] = _number(raw, where, source)
            if values[name] < 0.0:
                raise RuntimeConfigError(f"{source}: {where}: must be >= 0, got {raw}")
        if name in POSITIVE.get(prefix, ()) and values[name] <= 0:
            raise RuntimeConfigError(f"{source}: {where}: must be positive, got {raw}")
    return cls(**values)


def _number(value: Any, key: str, source: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise RuntimeConfigError(f"{source}: {key}: expected a number, got {value!r}")
    return float(value)
