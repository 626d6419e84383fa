"""Sweep configs: a TOML file (``specs/sweeps/*.toml``) that names the mission files, a
parameter grid, the planner options, the risk settings, the flights and the output folder;
`load_sweep_config` checks it and `cells.expand_cells` expands it. The file's format is in
``docs/sweeps.md``. Errors are `SweepConfigError` at the line and column of the key.
"""

from __future__ import annotations

import datetime
import hashlib
import importlib.util
import json
import math
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from stlmission.compiler.language.errors import SourceSpan
from stlmission.compiler.toml_schema import Rule, did_you_mean, first_unknown, is_number
from stlmission.experiments.risk.attitude import ATTITUDES
from stlmission.experiments.sweep.axes import (
    check_plan_keys,
    param_axes,
    plan_axes,
    reject_repeats,
)
from stlmission.experiments.sweep.cells import (
    DECLARED,
    MAX_CELLS,
    PAPER,
    Cell,
    FlightSettings,
    FlightSpec,
    LevelSpec,
    RiskSettings,
    SweepConfig,
    count_cells,
    expand_cells,
    iter_cells,
)
from stlmission.experiments.sweep.keys import KeyLocator, SweepConfigError, position_of
from stlmission.runtime.disturbance_families import FAMILIES

__all__ = [
    "Cell",
    "FlightSettings",
    "RiskSettings",
    "SweepConfig",
    "SweepConfigError",
    "count_cells",
    "expand_cells",
    "iter_cells",
    "load_sweep_config",
]

_TOP_TABLES = {"sweep", "params", "zip", "plan", "risk", "flights"}
_SWEEP_KEYS = {"name", "missions", "mission", "output", "seeds", "plan_cache", "stages",
               "granularity"}
GRANULARITIES = ("plan", "task")
_RISK_KEYS = {"samples", "betas", "delta", "levels", "position_variances", "frame",
              "target", "smooth", "attitude", "adaptive", "observe_at"}
_LEVEL_KEYS = {"name", "frame", "position_mean", "position_variance", "rpy_mean",
               "rpy_variance"}
_FLIGHT_KEYS = {"scenarios", "families", "options", "runtime_config"}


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
        line, column = position_of(str(error), text)
        message = str(error).split(" (at line")[0]
        raise SweepConfigError(SourceSpan(str(path), line, column, line, column + 1),
                               f"this is not valid TOML: {message}") from None
    where = KeyLocator(path, text)
    base = path.resolve().parent
    _reject_non_finite(data, "", where)

    _reject_unknown(data, _TOP_TABLES, "", where)
    sweep = where.table(data, "sweep")
    _reject_unknown(sweep, _SWEEP_KEYS, "sweep", where)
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
        elif not _top_level_module_exists(location):
            raise where.error("sweep.stages", f"no module '{location}' can be imported")

    granularity = sweep.get("granularity", "plan")
    if granularity not in GRANULARITIES:
        raise where.error("sweep.granularity", f"must be one of {', '.join(GRANULARITIES)}, "
                                               f"got {granularity!r}")
    params = param_axes(data, where)
    plan = plan_axes(data, where)
    risk = _risk(data, where) if "risk" in data else None
    flights = _flights(data, where, base) if "flights" in data else None
    canonical = json.dumps(data, sort_keys=True, default=str)
    config = SweepConfig(
        path=path, name=name,
        config_hash=hashlib.sha256(canonical.encode()).hexdigest()[:16],
        missions=missions, output=output, plan_cache=plan_cache, seeds=seeds,
        param_axes=params, plan_axes=plan, risk=risk, flights=flights,
        stages=stages, granularity=granularity,
    )
    _check_size(config, where)
    if stages is None:  # a config's own stages read [plan] keys and params of their own
        check_plan_keys(data, where)
        _check_param_names(data, config.missions, where)
    return config


def _check_param_names(data: Mapping[str, Any], missions: Sequence[Path],
                       where: KeyLocator) -> None:
    """Every ``[params]`` (and ``[[zip]]``) name is a param of every mission, so a typo is
    an error when the config is read, not a failure of every cell. A mission that does not
    parse is left to its cells (they fail and say why)."""
    from stlmission.compiler.language.declarations import declared_params, load_declarations
    from stlmission.compiler.language.errors import MissionError

    keys = [(f"params.{name}", name) for name in where.table(data, "params")]
    for index, table in enumerate(data.get("zip", [])):
        keys += [(f"zip.{index}.{name}", name) for name in table]
    for mission in missions:
        try:
            declared = declared_params(load_declarations(mission))
        except (MissionError, ValueError, OSError):
            continue
        for key, name in keys:
            if name not in declared:
                known = ", ".join(sorted(declared)) or "none"
                raise where.error(key, f"the mission {mission.name} has no param "
                                       f"'{name}'{did_you_mean(name, declared)}; its "
                                       f"params: {known}")


def _check_size(config: SweepConfig, where: KeyLocator) -> None:
    """At most `MAX_CELLS` cells, counted before expanding; the error points at the key
    with the most values."""
    total = count_cells(config)
    if total <= MAX_CELLS:
        return
    sizes = {"sweep.seeds": len(config.seeds), "sweep.missions": len(config.missions)}
    for names, values in config.param_axes:
        key = f"params.{names[0]}" if len(names) == 1 else f"zip.{names[0]}"
        sizes[key] = len(values)
    sizes.update({f"plan.{name}": len(values) for name, values in config.plan_axes})
    if config.granularity == "task" and config.flights is not None:
        sizes["flights"] = len(config.flights.flights) + 1
    largest = max(sizes, key=lambda key: sizes[key])
    raise where.error(largest, f"the config expands to {total:,} cells, more than the "
                               f"limit of {MAX_CELLS:,} (this key gives {sizes[largest]:,} "
                               f"values); split it into several sweeps")


def _reject_non_finite(value: Any, key: str, where: KeyLocator) -> None:
    """No nan or inf, and no TOML dates or times, anywhere in the file."""
    if isinstance(value, dict):
        for name, inner in value.items():
            _reject_non_finite(inner, f"{key}.{name}" if key else str(name), where)
    elif isinstance(value, list):
        for index, inner in enumerate(value):
            # arrays of tables have positions per element ([[zip]] -> zip.0); values not
            inner_key = f"{key}.{index}" if isinstance(inner, dict) else key
            _reject_non_finite(inner, inner_key, where)
    elif isinstance(value, float) and not math.isfinite(value):
        raise where.error(key, f"{value} is not a finite number")
    elif isinstance(value, datetime.date | datetime.time):
        raise where.error(key, f"a date or time ({value}) is not a sweep setting")


def _top_level_module_exists(location: str) -> bool:
    """Whether the first package of a dotted module name can be found (without importing
    anything: a config is read before any of its code runs)."""
    top = location.split(".")[0]
    if not top.isidentifier():
        return False
    try:
        return importlib.util.find_spec(top) is not None
    except (ImportError, ValueError):
        return False



def _path(value: Any, key: str, where: KeyLocator, base: Path) -> Path:
    if not isinstance(value, str) or not value:
        raise where.error(key, "must be a path (a non-empty string)")
    candidate = Path(value).expanduser()
    return candidate if candidate.is_absolute() else (base / candidate).resolve()


def _missions(sweep: Mapping[str, Any], where: KeyLocator, base: Path) -> tuple[Path, ...]:
    if "mission" in sweep and "missions" in sweep:
        raise where.error("sweep.mission", "give either 'mission' or 'missions', not both")
    key = "sweep.missions" if "missions" in sweep else "sweep.mission"
    raw = sweep.get("missions", sweep.get("mission"))
    if raw is None:
        raise where.error("sweep", "names no mission; add missions = [\"path/to/file.stl\"]")
    values = raw if isinstance(raw, list) else [raw]
    if not values:
        raise where.error(key, "is empty; name at least one mission file")
    out: list[Path] = []
    given: dict[Path, Any] = {}  # the file (symlinks resolved) -> how the config names it
    for value in values:
        mission = _path(value, key, where, base)
        if not mission.is_file():
            raise where.error(key, f"mission file '{value}' does not exist "
                                   f"(paths are relative to the config file)")
        same = given.get(mission.resolve())
        if same is not None:
            raise where.error(key, f"lists the mission file '{value}' twice" + (
                "" if same == value else f" ('{same}' and '{value}' are the same file)"))
        given[mission.resolve()] = value
        out.append(mission)
    return tuple(out)


def _seeds(value: Any, where: KeyLocator) -> Sequence[int]:
    if isinstance(value, dict):
        unknown = set(value) - {"start", "count"}
        if unknown or "count" not in value:
            raise where.error("sweep.seeds", "a seed range is {start = S, count = N}")
        start, count = value.get("start", 0), value["count"]
        if not _is_int(start) or not _is_int(count) or count < 1 or start < 0:
            raise where.error("sweep.seeds", "start and count must be integers, start >= 0 "
                                             "and count >= 1")
        if count > MAX_CELLS:
            raise where.error("sweep.seeds", f"count = {count:,} seeds is more than the "
                                             f"limit of {MAX_CELLS:,} cells")
        return range(start, start + count)  # counted, not listed
    values = value if isinstance(value, list) else [value]
    if not values or not all(_is_int(v) and v >= 0 for v in values):
        raise where.error("sweep.seeds", "must be a non-negative integer or a list of them")
    if len(set(values)) != len(values):
        raise where.error("sweep.seeds", "lists a seed twice")
    return tuple(values)


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _number_triple(value: Any, key: str, where: KeyLocator) -> tuple[float, float, float]:
    if (not isinstance(value, list) or len(value) != 3
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)):
        raise where.error(key, "must be a list of three numbers (x, y, z or roll, pitch, yaw)")
    return (float(value[0]), float(value[1]), float(value[2]))


_DEFAULT = RiskSettings()
# the scalar keys of [risk] in the order they are checked: (default, check)
_RISK_RULES: dict[str, tuple[Any, Rule]] = {
    "samples": (_DEFAULT.samples, Rule(lambda v: _is_int(v) and v >= 1,
                                       "K must be a positive integer, got {raw!r}")),
    "betas": (list(_DEFAULT.betas), Rule(
        lambda v: bool(v if isinstance(v, list) else [v]) and all(
            is_number(b) and 0 < b < 1 for b in (v if isinstance(v, list) else [v])),
        "every beta must be a number strictly between 0 and 1")),
    "delta": (_DEFAULT.delta, Rule(lambda v: is_number(v) and 0 < v < 1,
                                   "delta must be a number strictly between 0 and 1")),
    "target": (_DEFAULT.target, Rule(lambda v: is_number(v) and 0 <= v <= 1,
                                     "the target success rate must be in [0, 1]")),
    "smooth": (_DEFAULT.smooth, Rule(lambda v: isinstance(v, bool), "must be true or false")),
    "frame": (_DEFAULT.frame, Rule(lambda v: isinstance(v, str) and bool(v),
                                   "must be a frame name")),
    "attitude": (_DEFAULT.attitude, Rule(lambda v: v in ATTITUDES,
                                         f"must be one of {', '.join(ATTITUDES)}")),
    "adaptive": (_DEFAULT.adaptive, Rule(lambda v: isinstance(v, bool), "must be true or false")),
    "observe_at": (_DEFAULT.observe_at, Rule(lambda v: is_number(v) and v >= 0,
                                             "must be a time >= 0 s, got {raw!r}")),
}


def _checked(table: Mapping[str, Any], name: str, default: Any, rule: Rule, prefix: str,
             where: KeyLocator) -> Any:
    """``table[name]`` (else ``default``) if it passes ``rule``, else the rule's error."""
    value = table.get(name, default)
    if not rule.test(value):
        raise where.error(f"{prefix}.{name}", rule.sentence.format(raw=value))
    return value


def _reject_unknown(table: Mapping[str, Any], known: set[str], prefix: str,
                    where: KeyLocator) -> None:
    key = first_unknown(table, known)
    if key is not None:
        raise where.error(f"{prefix}.{key}" if prefix else key,
                          f"unknown {'key' if prefix else 'table or key'}; expected one of "
                          f"{', '.join(sorted(known))}")


def _risk(data: Mapping[str, Any], where: KeyLocator) -> RiskSettings:
    risk = where.table(data, "risk")
    _reject_unknown(risk, _RISK_KEYS, "risk", where)
    values = {name: _checked(risk, name, default, rule, "risk", where)
              for name, (default, rule) in _RISK_RULES.items()}
    samples, betas, delta, target, smooth, frame, attitude, adaptive, observe_at = (
        values.values())
    betas = betas if isinstance(betas, list) else [betas]
    reject_repeats(betas, "risk.betas", where)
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
        reject_repeats(raw, "risk.position_variances", where)
        named: dict[str, Any] = {}
        for v in raw:  # a level is named after its variance, to 6 significant digits
            name = f"var{float(v):g}"
            if name in named:
                raise where.error("risk.position_variances",
                                  f"{named[name]} and {v} both give the level name '{name}'; "
                                  f"give variances that differ in their first 6 digits, or "
                                  f"name the levels with 'levels' tables")
            named[name] = v
        levels = tuple(LevelSpec(name, frame, (float(v), float(v), 0.0))
                       for name, v in named.items())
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
                _reject_unknown(level, _LEVEL_KEYS, key, where)
                level_name = level.get("name", f"level{index + 1}")
                if not isinstance(level_name, str):
                    raise where.error(f"{key}.name", "must be a string")
                triples = {k: _number_triple(level[k], f"{key}.{k}", where)
                           for k in ("position_mean", "position_variance", "rpy_mean",
                                     "rpy_variance") if k in level}
                specs.append(LevelSpec(level_name, str(level.get("frame", frame)), **triples))
            names = [s.name for s in specs]
            if len(set(names)) != len(names):
                twice = next(n for i, n in enumerate(names) if n in names[:i])
                raise where.error("risk.levels", f"two levels have the same name ('{twice}')")
            levels = tuple(specs)
        else:
            raise where.error("risk.levels", "must be \"paper\", \"declared\" or a non-empty "
                                             "list of level tables")
    return RiskSettings(samples=samples, betas=tuple(float(b) for b in betas),
                        delta=float(delta), levels=levels, frame=frame,
                        target=float(target), smooth=smooth, attitude=attitude,
                        adaptive=adaptive, observe_at=float(observe_at))


def _flights(data: Mapping[str, Any], where: KeyLocator, base: Path) -> FlightSettings:
    """The ``[flights]`` table. Every flight of a cell has its own name (the findings group
    a plan's flights by it): a scenario's flight is named after its file's stem (two
    scenario files with the same stem are an error naming both, as is one file listed
    twice); a family's flights are ``<kind>000``, ``<kind>001``, ... numbered on across the
    entries of the same kind (``[{kind = "gust", runs = 2}, {kind = "gust", runs = 1}]``:
    gust000, gust001, gust002); a scenario whose stem is such a name is an error."""
    table = where.table(data, "flights")
    _reject_unknown(table, _FLIGHT_KEYS, "flights", where)
    flights: list[FlightSpec] = []
    named: dict[str, str] = {}  # flight name -> where it comes from, for the errors
    scenarios = table.get("scenarios", [])
    if not isinstance(scenarios, list):
        raise where.error("flights.scenarios", "must be a list of disturbance files")
    files: dict[Path, Any] = {}
    for value in scenarios:
        scenario = _path(value, "flights.scenarios", where, base)
        if not scenario.is_file():
            raise where.error("flights.scenarios", f"disturbance file '{value}' does not exist")
        same = files.get(scenario.resolve())
        if same is not None:
            raise where.error("flights.scenarios", f"lists the disturbance file '{value}' "
                              f"twice" + ("" if same == value else
                                          f" ('{same}' and '{value}' are the same file)"))
        files[scenario.resolve()] = value
        if scenario.stem in named:
            raise where.error("flights.scenarios", f"'{named[scenario.stem]}' and '{value}' "
                              f"both give a flight named '{scenario.stem}' (a scenario's "
                              f"flight is named after its file); rename one of the files")
        named[scenario.stem] = value
        flights.append(FlightSpec(scenario.stem, scenario=str(scenario)))
    families = table.get("families", [])
    if not isinstance(families, list):
        raise where.error("flights.families", "must be a list of {kind = ..., runs = N}")
    numbered: dict[str, int] = {}  # kind -> flights of that kind so far
    for index, family in enumerate(families):
        key = f"flights.families.{index}"
        if not isinstance(family, dict) or set(family) - {"kind", "runs"}:
            raise where.error("flights.families", "a family is {kind = \"gust\", runs = N}")
        kind, runs = family.get("kind"), family.get("runs", 1)
        if not isinstance(kind, str) or kind not in FAMILIES:  # the runtime's seeded families
            raise where.error(f"{key}.kind", f"{kind!r} is not a disturbance family; "
                                             f"families are {', '.join(FAMILIES)}")
        if not _is_int(runs) or runs < 1:
            raise where.error(f"{key}.runs", "must be a positive integer")
        if len(flights) + runs > MAX_CELLS:
            raise where.error(f"{key}.runs", f"{len(flights) + runs:,} flights per plan is "
                                             f"more than the limit of {MAX_CELLS:,}")
        first = numbered.get(kind, 0)
        numbered[kind] = first + runs
        members = [FlightSpec(f"{kind}{i:03d}", family=kind, index=i)
                   for i in range(first, first + runs)]
        clash = next((m.name for m in members if m.name in named), None)
        if clash is not None:
            raise where.error(key, f"its flight '{clash}' has the name of the flight of the "
                                   f"scenario '{named[clash]}'; rename the file")
        flights += members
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
    _check_runtime_options(_flatten(options), runtime_config, where)
    flights = [replace(f, ordinal=i) for i, f in enumerate(flights)]
    return FlightSettings(tuple(flights), tuple(sorted(_flatten(options).items())),
                          runtime_config)


def _check_runtime_options(options: Mapping[str, str], runtime_config: str | None,
                           where: KeyLocator) -> None:
    """The simulator's config with these overrides must load (checked now, not in every
    cell of the run)."""
    from stlmission.runtime.config import RuntimeConfigError, load_runtime_config

    try:
        load_runtime_config(runtime_config, dict(options))
    except RuntimeConfigError as error:
        key = next((f"flights.options.{name}" for name in options if name in str(error)),
                   "flights.runtime_config" if runtime_config else "flights.options")
        raise where.error(key, str(error).replace("--runtime ", "")) from None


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
