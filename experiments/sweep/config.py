"""Sweep configs: a TOML file that expands to a list of independent cells.

A config (``specs/sweeps/*.toml``) names the mission file(s), a parameter grid, the planner
options, the risk settings, the flights and the output folder. Relative paths are relative
to the config file. Every table but ``[sweep]`` is optional::

    [sweep]
    name     = "paper"                  # default: the file's stem
    missions = ["../handover.stl"]      # one or more mission files (or `mission = "..."`)
    output   = "../../out/paper"        # the output folder (CLI --out overrides)
    seeds    = [0]                      # or {start = 0, count = 5}; one cell per seed
    plan_cache = "../../out/plan_cache" # default: <output>/plan_cache
    stages   = "pkg.module:STAGES"      # default: the real planner, risk, simulation
    granularity = "plan"                # "plan": a cell is a plan with its risk analysis
                                        # and all its flights; "task": the plan + risk is
                                        # one cell and every flight another (many cells
                                        # for a cluster; they share the plan's cache)

    [params]                            # mission params: cartesian product of the lists
    approach = ["left", "front", "above"]
    v_max    = "0.4 m/s"                # a scalar is a one-value list

    [[zip]]                             # lists whose i-th values go together (one axis)
    T_vr = ["5 s", "4 s"]
    T_ap = ["4 s", "5 s"]

    [plan]                              # planner options; lists multiply out too
    method        = "exact"
    energy_weight = [0.0, 0.5]

    [risk]                              # omitted: no risk stage
    samples  = 15000                    # K realisations per level
    betas    = [0.7, 0.8, 0.9]
    delta    = 0.01
    levels   = "paper"                  # "paper" | "declared" | a list of level tables:
    # levels = [{name = "low", frame = "operator", position_variance = [0.1, 0.1, 0]}]
    # position_variances = [0.125, 0.75]  # or: the declared uncertainty at these x, y vars

    [flights]                           # omitted: no flight stage
    scenarios = ["../disturbances/gust.toml"]   # disturbance files, one flight each
    families  = [{kind = "gust", runs = 50}]    # seeded random families, `runs` each
    runtime_config = "../runtime.toml"  # the simulator's config (default: the runtime's)
    options = {"replanner.t_c" = 0.2}   # overrides of that config (also as sub-tables)

Expansion: every combination of the ``[params]`` lists, the ``[[zip]]`` groups (each
group is one axis), the ``[plan]`` lists, the missions and the seeds is one `Cell`. A cell
runs its stages in order (plan -> risk at every level -> every flight) and the plan is
shared through the on-disk plan cache by every cell that needs the same one.

Errors are `SweepConfigError` (a `MissionError`): file, line and column of the offending
key (tomllib gives no positions, so the key's line is found in the text) and one sentence.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import re
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from stlmission.compiler.language.errors import MissionError, SourceSpan

__all__ = [
    "Cell",
    "FlightSettings",
    "RiskSettings",
    "SweepConfig",
    "SweepConfigError",
    "expand_cells",
    "load_sweep_config",
]

PAPER = "paper"
DECLARED = "declared"
_TOP_TABLES = {"sweep", "params", "zip", "plan", "risk", "flights"}
_SWEEP_KEYS = {"name", "missions", "mission", "output", "seeds", "plan_cache", "stages",
               "granularity"}
GRANULARITIES = ("plan", "task")
_RISK_KEYS = {"samples", "betas", "delta", "levels", "position_variances", "frame",
              "target", "smooth"}
_LEVEL_KEYS = {"name", "frame", "position_mean", "position_variance", "rpy_mean",
               "rpy_variance"}
_FLIGHT_KEYS = {"scenarios", "families", "options", "runtime_config"}
# Seeded random disturbance families of the runtime (`stlmission.runtime.disturbances`).
FAMILIES = ("gust", "impulse", "wind", "rotor_loss", "worker")


class SweepConfigError(MissionError):
    """A problem in a sweep config, at the line of the key it is about."""


# ---------------------------------------------------------------------------- settings


@dataclass(frozen=True)
class LevelSpec:
    """One uncertainty level as written in the config; unset parts come from the mission's
    declared uncertainty of ``frame`` at run time."""

    name: str
    frame: str
    position_variance: tuple[float, float, float] | None = None
    position_mean: tuple[float, float, float] | None = None
    rpy_mean: tuple[float, float, float] | None = None
    rpy_variance: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class RiskSettings:
    """The risk stage: K, betas, delta and the levels (``"paper"``, ``"declared"`` or
    explicit `LevelSpec` s)."""

    samples: int = 15000
    betas: tuple[float, ...] = (0.7, 0.8, 0.9)
    delta: float = 0.01
    levels: str | tuple[LevelSpec, ...] = DECLARED
    frame: str = "operator"
    target: float = 0.8
    smooth: bool = False


@dataclass(frozen=True)
class FlightSpec:
    """One flight of a cell: a disturbance file, or member ``index`` of a seeded family."""

    name: str
    scenario: str | None = None
    family: str | None = None
    index: int = 0
    ordinal: int = 0  # position in the cell's full list of flights (seeds the flight)


@dataclass(frozen=True)
class FlightSettings:
    """The flight stage: the flights of every cell, the runtime config file (None: the
    runtime's default) and its overrides as ``("section.key", TOML value text)``."""

    flights: tuple[FlightSpec, ...] = ()
    options: tuple[tuple[str, str], ...] = ()
    runtime_config: str | None = None


@dataclass(frozen=True)
class Cell:
    """One independent unit of work: a mission with param values, planner options and a
    seed, plus the risk and flight settings its later stages use.

    ``cell_id`` is a hash of everything that determines the cell's results (the mission
    file's bytes, params, options, seed, risk and flight settings, stages), not of the
    config as a whole: editing an unrelated part of a config keeps finished cells."""

    cell_id: str
    index: int
    sweep: str
    config_hash: str
    mission_path: str
    params: tuple[tuple[str, str], ...]
    plan_options: tuple[tuple[str, Any], ...]
    seed: int
    risk: RiskSettings | None
    flights: FlightSettings | None
    output: str
    plan_cache: str
    stages: str | None
    param_names: tuple[str, ...] = field(default=())
    part: str = "all"

    @property
    def params_dict(self) -> dict[str, str]:
        return dict(self.params)

    @property
    def plan_options_dict(self) -> dict[str, Any]:
        return dict(self.plan_options)

    @property
    def mission_stem(self) -> str:
        return Path(self.mission_path).stem

    def describe(self) -> str:
        """One line for ``--dry-run``."""
        params = " ".join(f"{k}={v}" for k, v in self.params) or "-"
        options = " ".join(f"{k}={v}" for k, v in self.plan_options) or "-"
        risk = "-" if self.risk is None else (
            f"K={self.risk.samples} levels={_levels_text(self.risk.levels)}")
        flights = 0 if self.flights is None else len(self.flights.flights)
        if self.part.startswith("flight"):
            flights = self.flights.flights[0].name if self.flights else 0
        return (f"{self.index:4d}  {self.cell_id}  {self.part:<16} {self.mission_stem}  "
                f"params: {params}  plan: {options}  seed={self.seed}  risk: {risk}  "
                f"flights: {flights}")

    @property
    def writes_plan(self) -> bool:
        """Whether this cell writes the plans and trajectories records (flight-only cells
        of ``granularity = "task"`` do not: their plan cell does)."""
        return not self.part.startswith("flight")


def _levels_text(levels: str | tuple[LevelSpec, ...]) -> str:
    return levels if isinstance(levels, str) else ",".join(level.name for level in levels)


@dataclass(frozen=True)
class SweepConfig:
    """A parsed config; `expand_cells` turns it into cells."""

    path: Path
    name: str
    config_hash: str
    missions: tuple[Path, ...]
    output: Path
    plan_cache: Path
    seeds: tuple[int, ...]
    param_axes: tuple[tuple[tuple[str, ...], tuple[tuple[str, ...], ...]], ...]
    plan_axes: tuple[tuple[str, tuple[Any, ...]], ...]
    risk: RiskSettings | None
    flights: FlightSettings | None
    stages: str | None
    granularity: str = "plan"

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(name for names, _ in self.param_axes for name in names)


# ------------------------------------------------------------------------ key positions


class _KeyLocator:
    """Find the line and column of a dotted key in TOML text (tables, arrays of tables,
    dotted keys, inline tables' first level)."""

    _HEADER = re.compile(r"^\s*(\[\[?)\s*([^\]]+?)\s*\]\]?")
    _KEY = re.compile(r"^(\s*)([A-Za-z0-9_\-\"'.]+(?:\s*\.\s*[A-Za-z0-9_\-\"']+)*)\s*=")

    def __init__(self, path: Path, text: str):
        self.path = path
        self.lines = text.splitlines()
        self.positions: dict[str, tuple[int, int, int]] = {}
        table: list[str] = []
        counters: dict[str, int] = {}
        for number, line in enumerate(self.lines, start=1):
            stripped = line.split("#", 1)[0] if '"' not in line else line
            header = self._HEADER.match(stripped)
            if header:
                parts = _split_key(header.group(2))
                key = ".".join(parts)
                if header.group(1) == "[[":
                    index = counters.get(key, 0)
                    counters[key] = index + 1
                    table = [*parts, str(index)]
                    self._remember(key, number, line, header.group(2))
                else:
                    table = parts
                self._remember(".".join(table), number, line, header.group(2))
                continue
            match = self._KEY.match(stripped)
            if match:
                parts = _split_key(match.group(2))
                self._remember(".".join([*table, *parts]), number, line, match.group(2))
                rest = stripped[match.end():]
                for inner in re.finditer(r"([A-Za-z0-9_]+)\s*=", rest):
                    if rest.lstrip().startswith(("{", "[")):
                        self._remember(".".join([*table, *parts, inner.group(1)]), number,
                                       line, inner.group(1))

    def _remember(self, key: str, number: int, line: str, token: str) -> None:
        if key in self.positions:
            return
        column = line.find(token.strip()) + 1 or 1
        self.positions[key] = (number, column, column + len(token.strip()))

    def span(self, key: str) -> SourceSpan:
        """The span of ``key`` or of its nearest enclosing table that appears in the text."""
        parts = key.split(".")
        while parts:
            found = self.positions.get(".".join(parts))
            if found:
                line, column, end = found
                return SourceSpan(str(self.path), line, column, line, end)
            parts.pop()
        return SourceSpan(str(self.path), 1, 1, 1, 2)

    def error(self, key: str, sentence: str) -> SweepConfigError:
        return SweepConfigError(self.span(key), f"{key}: {sentence}")


def _split_key(text: str) -> list[str]:
    return [part.strip().strip("\"'") for part in text.split(".")]


# ----------------------------------------------------------------------------- parsing


def load_sweep_config(path: str | Path) -> SweepConfig:
    """Read and check a sweep config.

    Raises:
        SweepConfigError: unreadable file, invalid TOML, an unknown key, a wrong type or
            value, a missing mission file; the error names file, line, key and the problem.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as error:
        raise SweepConfigError(None, f"cannot read sweep config '{path}': "
                                     f"{error.strerror or error}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        line, column = _position_of(str(error), text)
        message = str(error).split(" (at line")[0]
        raise SweepConfigError(SourceSpan(str(path), line, column, line, column + 1),
                               f"this is not valid TOML: {message}") from None
    where = _KeyLocator(path, text)
    base = path.resolve().parent

    for key in data:
        if key not in _TOP_TABLES:
            raise where.error(key, f"unknown table or key; expected one of "
                                   f"{', '.join(sorted(_TOP_TABLES))}")
    sweep = _table(data, "sweep", where)
    for key in sweep:
        if key not in _SWEEP_KEYS:
            raise where.error(f"sweep.{key}", f"unknown key; expected one of "
                                              f"{', '.join(sorted(_SWEEP_KEYS))}")
    name = sweep.get("name", path.stem)
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_.\-]+", name):
        raise where.error("sweep.name", "must be a name of letters, digits, '_', '-' or '.'")

    missions = _missions(sweep, where, base)
    output = _path(sweep.get("output", f"out/{name}"), "sweep.output", where, base)
    plan_cache = (_path(sweep["plan_cache"], "sweep.plan_cache", where, base)
                  if "plan_cache" in sweep else output / "plan_cache")
    seeds = _seeds(sweep.get("seeds", [0]), where)
    stages = sweep.get("stages")
    if stages is not None and (not isinstance(stages, str) or ":" not in stages):
        raise where.error("sweep.stages", "must be 'module:attribute' or 'file.py:attribute'")
    if stages is not None:
        location, _, attribute = stages.rpartition(":")
        if location.endswith(".py"):
            module_file = _path(location, "sweep.stages", where, base)
            if not module_file.is_file():
                raise where.error("sweep.stages", f"'{location}' does not exist")
            stages = f"{module_file}:{attribute}"

    granularity = sweep.get("granularity", "plan")
    if granularity not in GRANULARITIES:
        raise where.error("sweep.granularity", f"must be one of {', '.join(GRANULARITIES)}, "
                                               f"got {granularity!r}")
    param_axes = _param_axes(data, where)
    plan_axes = _plan_axes(data, where)
    risk = _risk(data, where) if "risk" in data else None
    flights = _flights(data, where, base) if "flights" in data else None
    canonical = json.dumps(data, sort_keys=True, default=str)
    return SweepConfig(
        path=path, name=name,
        config_hash=hashlib.sha256(canonical.encode()).hexdigest()[:16],
        missions=missions, output=output, plan_cache=plan_cache, seeds=seeds,
        param_axes=param_axes, plan_axes=plan_axes, risk=risk, flights=flights,
        stages=stages, granularity=granularity,
    )


def _position_of(message: str, text: str) -> tuple[int, int]:
    """Line and column of a tomllib error message ("at line L, column C", or "at end of
    document": the last line)."""
    match = re.search(r"line (\d+), column (\d+)", message)
    if match:
        return int(match.group(1)), int(match.group(2))
    lines = text.rstrip("\n").splitlines() or [""]
    return len(lines), len(lines[-1]) + 1


def _table(data: Mapping[str, Any], key: str, where: _KeyLocator) -> dict[str, Any]:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise where.error(key, "must be a table")
    return value


def _path(value: Any, key: str, where: _KeyLocator, base: Path) -> Path:
    if not isinstance(value, str) or not value:
        raise where.error(key, "must be a path (a non-empty string)")
    candidate = Path(value).expanduser()
    return candidate if candidate.is_absolute() else (base / candidate).resolve()


def _missions(sweep: Mapping[str, Any], where: _KeyLocator, base: Path) -> tuple[Path, ...]:
    if "mission" in sweep and "missions" in sweep:
        raise where.error("sweep.mission", "give either 'mission' or 'missions', not both")
    key = "sweep.missions" if "missions" in sweep else "sweep.mission"
    raw = sweep.get("missions", sweep.get("mission"))
    if raw is None:
        raise where.error("sweep", "names no mission; add missions = [\"path/to/file.stl\"]")
    values = raw if isinstance(raw, list) else [raw]
    if not values:
        raise where.error(key, "is empty; name at least one mission file")
    out = []
    for value in values:
        mission = _path(value, key, where, base)
        if not mission.is_file():
            raise where.error(key, f"mission file '{value}' does not exist "
                                   f"(paths are relative to the config file)")
        out.append(mission)
    return tuple(out)


def _seeds(value: Any, where: _KeyLocator) -> tuple[int, ...]:
    if isinstance(value, dict):
        unknown = set(value) - {"start", "count"}
        if unknown or "count" not in value:
            raise where.error("sweep.seeds", "a seed range is {start = S, count = N}")
        start, count = value.get("start", 0), value["count"]
        if not _is_int(start) or not _is_int(count) or count < 1:
            raise where.error("sweep.seeds", "start and count must be integers, count >= 1")
        return tuple(range(start, start + count))
    values = value if isinstance(value, list) else [value]
    if not values or not all(_is_int(v) and v >= 0 for v in values):
        raise where.error("sweep.seeds", "must be a non-negative integer or a list of them")
    if len(set(values)) != len(values):
        raise where.error("sweep.seeds", "lists a seed twice")
    return tuple(values)


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _param_value(value: Any, key: str, where: _KeyLocator) -> str:
    if isinstance(value, bool) or not isinstance(value, str | int | float):
        raise where.error(key, "a param value is a string like \"0.3 m/s\" or a number")
    return str(value)


def _param_axes(data: Mapping[str, Any], where: _KeyLocator
                ) -> tuple[tuple[tuple[str, ...], tuple[tuple[str, ...], ...]], ...]:
    axes: list[tuple[tuple[str, ...], tuple[tuple[str, ...], ...]]] = []
    seen: set[str] = set()
    for name, raw in _table(data, "params", where).items():
        key = f"params.{name}"
        values = raw if isinstance(raw, list) else [raw]
        if not values:
            raise where.error(key, "is an empty list; give at least one value")
        texts = tuple((_param_value(v, key, where),) for v in values)
        if len(set(texts)) != len(texts):
            raise where.error(key, "lists a value twice")
        axes.append(((name,), texts))
        seen.add(name)
    groups = data.get("zip", [])
    if isinstance(groups, dict):
        groups = [groups]
    if not isinstance(groups, list):
        raise where.error("zip", "must be an array of tables: [[zip]]")
    for index, group in enumerate(groups):
        if not isinstance(group, dict) or not group:
            raise where.error(f"zip.{index}", "a [[zip]] group is a table of equal-length lists")
        lengths = set()
        columns = []
        for name, raw in group.items():
            key = f"zip.{index}.{name}"
            if name in seen:
                raise where.error(key, f"param '{name}' is already swept elsewhere")
            if not isinstance(raw, list) or not raw:
                raise where.error(key, "must be a non-empty list")
            lengths.add(len(raw))
            if len(lengths) > 1:
                raise where.error(key, f"has {len(raw)} values but the other lists of this "
                                       f"[[zip]] group have {min(lengths - {len(raw)})}; "
                                       f"zipped lists must have equal lengths")
            columns.append(tuple(_param_value(v, key, where) for v in raw))
            seen.add(name)
        axes.append((tuple(group), tuple(zip(*columns, strict=True))))
    return tuple(axes)


def _plan_axes(data: Mapping[str, Any], where: _KeyLocator
               ) -> tuple[tuple[str, tuple[Any, ...]], ...]:
    axes = []
    for name, raw in _table(data, "plan", where).items():
        key = f"plan.{name}"
        values = raw if isinstance(raw, list) else [raw]
        if not values:
            raise where.error(key, "is an empty list; give at least one value")
        for value in values:
            if isinstance(value, dict | list):
                raise where.error(key, "a planner option is a number, string or boolean")
        if name == "energy_weight" and not all(
                isinstance(v, int | float) and not isinstance(v, bool) and v >= 0
                for v in values):
            raise where.error(key, "the energy weight w must be a non-negative number")
        if name == "method" and not all(isinstance(v, str) for v in values):
            raise where.error(key, "the method is a string such as \"exact\" or \"smooth\"")
        axes.append((name, tuple(values)))
    return tuple(axes)


def _number_triple(value: Any, key: str, where: _KeyLocator) -> tuple[float, float, float]:
    if (not isinstance(value, list) or len(value) != 3
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)):
        raise where.error(key, "must be a list of three numbers (x, y, z or roll, pitch, yaw)")
    return (float(value[0]), float(value[1]), float(value[2]))


def _risk(data: Mapping[str, Any], where: _KeyLocator) -> RiskSettings:
    risk = _table(data, "risk", where)
    for key in risk:
        if key not in _RISK_KEYS:
            raise where.error(f"risk.{key}", f"unknown key; expected one of "
                                             f"{', '.join(sorted(_RISK_KEYS))}")
    samples = risk.get("samples", 15000)
    if not _is_int(samples) or samples < 1:
        raise where.error("risk.samples", f"K must be a positive integer, got {samples!r}")
    betas = risk.get("betas", [0.7, 0.8, 0.9])
    betas = betas if isinstance(betas, list) else [betas]
    if not betas or not all(isinstance(b, int | float) and not isinstance(b, bool)
                            and 0 < b < 1 for b in betas):
        raise where.error("risk.betas", "every beta must be a number strictly between 0 and 1")
    delta = risk.get("delta", 0.01)
    if not isinstance(delta, int | float) or isinstance(delta, bool) or not 0 < delta < 1:
        raise where.error("risk.delta", "delta must be a number strictly between 0 and 1")
    target = risk.get("target", 0.8)
    if not isinstance(target, int | float) or isinstance(target, bool) or not 0 <= target <= 1:
        raise where.error("risk.target", "the target success rate must be in [0, 1]")
    smooth = risk.get("smooth", False)
    if not isinstance(smooth, bool):
        raise where.error("risk.smooth", "must be true or false")
    frame = risk.get("frame", "operator")
    if not isinstance(frame, str) or not frame:
        raise where.error("risk.frame", "must be a frame name")
    if "levels" in risk and "position_variances" in risk:
        raise where.error("risk.position_variances",
                          "give either 'levels' or 'position_variances', not both")
    levels: str | tuple[LevelSpec, ...] = DECLARED
    if "position_variances" in risk:
        raw = risk["position_variances"]
        if not isinstance(raw, list) or not raw or not all(
                isinstance(v, int | float) and not isinstance(v, bool) and v >= 0 for v in raw):
            raise where.error("risk.position_variances",
                              "must be a non-empty list of non-negative x, y variances [m^2]")
        levels = tuple(LevelSpec(f"var{float(v):g}", frame, (float(v), float(v), 0.0))
                       for v in raw)
    elif "levels" in risk:
        raw = risk["levels"]
        if isinstance(raw, str):
            if raw not in (PAPER, DECLARED):
                raise where.error("risk.levels", f"'{raw}' is not a level set; use "
                                                 f"\"paper\", \"declared\" or a list of tables")
            levels = raw
        elif isinstance(raw, list) and raw:
            specs = []
            for index, level in enumerate(raw):
                key = f"risk.levels.{index}"
                if not isinstance(level, dict):
                    raise where.error("risk.levels", "a level is a table {name = ..., ...}")
                for name in level:
                    if name not in _LEVEL_KEYS:
                        raise where.error(f"{key}.{name}", f"unknown key; expected one of "
                                                           f"{', '.join(sorted(_LEVEL_KEYS))}")
                level_name = level.get("name", f"level{index + 1}")
                if not isinstance(level_name, str):
                    raise where.error(f"{key}.name", "must be a string")
                triples = {k: _number_triple(level[k], f"{key}.{k}", where)
                           for k in ("position_mean", "position_variance", "rpy_mean",
                                     "rpy_variance") if k in level}
                specs.append(LevelSpec(level_name, str(level.get("frame", frame)), **triples))
            names = [s.name for s in specs]
            if len(set(names)) != len(names):
                raise where.error("risk.levels", "two levels have the same name")
            levels = tuple(specs)
        else:
            raise where.error("risk.levels", "must be \"paper\", \"declared\" or a non-empty "
                                             "list of level tables")
    return RiskSettings(samples=samples, betas=tuple(float(b) for b in betas),
                        delta=float(delta), levels=levels, frame=frame,
                        target=float(target), smooth=smooth)


def _flights(data: Mapping[str, Any], where: _KeyLocator, base: Path) -> FlightSettings:
    table = _table(data, "flights", where)
    for key in table:
        if key not in _FLIGHT_KEYS:
            raise where.error(f"flights.{key}", f"unknown key; expected one of "
                                                f"{', '.join(sorted(_FLIGHT_KEYS))}")
    flights: list[FlightSpec] = []
    scenarios = table.get("scenarios", [])
    if not isinstance(scenarios, list):
        raise where.error("flights.scenarios", "must be a list of disturbance files")
    for value in scenarios:
        scenario = _path(value, "flights.scenarios", where, base)
        if not scenario.is_file():
            raise where.error("flights.scenarios", f"disturbance file '{value}' does not exist")
        flights.append(FlightSpec(scenario.stem, scenario=str(scenario)))
    families = table.get("families", [])
    if not isinstance(families, list):
        raise where.error("flights.families", "must be a list of {kind = ..., runs = N}")
    for index, family in enumerate(families):
        key = f"flights.families.{index}"
        if not isinstance(family, dict) or set(family) - {"kind", "runs"}:
            raise where.error("flights.families", "a family is {kind = \"gust\", runs = N}")
        kind, runs = family.get("kind"), family.get("runs", 1)
        if kind not in FAMILIES:
            raise where.error(f"{key}.kind", f"{kind!r} is not a disturbance family; "
                                             f"families are {', '.join(FAMILIES)}")
        if not _is_int(runs) or runs < 1:
            raise where.error(f"{key}.runs", "must be a positive integer")
        flights += [FlightSpec(f"{kind}{i:03d}", family=kind, index=i) for i in range(runs)]
    options = table.get("options", {})
    if not isinstance(options, dict):
        raise where.error("flights.options", "must be a table of simulator settings")
    runtime_config = None
    if "runtime_config" in table:
        runtime_path = _path(table["runtime_config"], "flights.runtime_config", where, base)
        if not runtime_path.is_file():
            raise where.error("flights.runtime_config",
                              f"runtime config '{table['runtime_config']}' does not exist")
        runtime_config = str(runtime_path)
    if not flights:
        raise where.error("flights", "has no scenarios and no families; remove the table "
                                     "or add flights")
    flights = [replace(f, ordinal=i) for i, f in enumerate(flights)]
    return FlightSettings(tuple(flights), tuple(sorted(_flatten(options).items())),
                          runtime_config)


def _flatten(table: Mapping[str, Any], prefix: str = "") -> dict[str, str]:
    """``{"replanner": {"t_c": 0.2}}`` -> ``{"replanner.t_c": "0.2"}`` (TOML value text)."""
    out: dict[str, str] = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten(value, f"{name}."))
        elif isinstance(value, bool):
            out[name] = "true" if value else "false"
        elif isinstance(value, str):
            out[name] = json.dumps(value)
        else:
            out[name] = json.dumps(value)
    return out


# ---------------------------------------------------------------------------- expansion


def _product(axes: Sequence[tuple[tuple[str, ...], Sequence[tuple[Any, ...]]]]
             ) -> Iterable[tuple[tuple[str, Any], ...]]:
    for combination in itertools.product(*(values for _, values in axes)):
        pairs: list[tuple[str, Any]] = []
        for (names, _), values in zip(axes, combination, strict=True):
            pairs += list(zip(names, values, strict=True))
        yield tuple(pairs)


def _file_hash(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def expand_cells(config: SweepConfig, output: Path | None = None) -> list[Cell]:
    """All cells of ``config`` in a stable order: missions, then params (product of the
    axes in file order, last varying fastest), then plan options, then seeds (with
    ``granularity = "task"``: every plan cell first, then the flight cells)."""
    out_dir = Path(output).resolve() if output is not None else config.output
    plan_cache = config.plan_cache if output is None else (
        config.plan_cache if config.plan_cache != config.output / "plan_cache"
        else out_dir / "plan_cache")
    plan_axes = [((name,), [(v,) for v in values]) for name, values in config.plan_axes]
    cells = []
    for mission in config.missions:
        mission_hash = _file_hash(mission)
        for params in _product(config.param_axes):
            for options in _product(plan_axes):
                for seed in config.seeds:
                    for part, risk, flights in _parts(config):
                        identity = json.dumps({
                            "mission": mission_hash, "params": params, "plan": options,
                            "seed": seed, "risk": repr(risk), "flights": repr(flights),
                            "stages": config.stages, "part": part,
                        }, sort_keys=True, default=str)
                        cells.append(Cell(
                            cell_id=hashlib.sha256(identity.encode()).hexdigest()[:16],
                            index=len(cells), sweep=config.name,
                            config_hash=config.config_hash, mission_path=str(mission),
                            params=tuple((k, str(v)) for k, v in params),
                            plan_options=tuple(options), seed=seed, risk=risk,
                            flights=flights, output=str(out_dir),
                            plan_cache=str(plan_cache), stages=config.stages,
                            param_names=config.param_names, part=part,
                        ))
    if config.granularity == "task":  # plans first: workers solve different plans at once,
        cells.sort(key=lambda c: c.part != "plan")  # and flights find them in the cache
        cells = [replace(c, index=i) for i, c in enumerate(cells)]
    return cells


def _parts(config: SweepConfig
           ) -> list[tuple[str, RiskSettings | None, FlightSettings | None]]:
    """The cells of one plan point: everything in one cell (``granularity = "plan"``), or
    the plan with its risk analysis, then one cell per flight (``"task"``)."""
    if config.granularity == "plan" or config.flights is None:
        return [("all", config.risk, config.flights)]
    parts: list[tuple[str, RiskSettings | None, FlightSettings | None]] = [
        ("plan", config.risk, None)]
    for flight in config.flights.flights:
        parts.append((f"flight:{flight.name}", None,
                      replace(config.flights, flights=(flight,))))
    return parts
