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
from stlmission.compiler.toml_schema import did_you_mean
from stlmission.experiments.sweep.axes import (
    check_plan_keys,
    param_axes,
    plan_axes,
)
from stlmission.experiments.sweep.cells import (
    MAX_CELLS,
    Cell,
    FlightSettings,
    FlightSpec,
    RiskSettings,
    SweepConfig,
    count_cells,
    expand_cells,
    iter_cells,
)
from stlmission.experiments.sweep.keys import KeyLocator, SweepConfigError, position_of
from stlmission.experiments.sweep.risk_config import risk_settings
from stlmission.experiments.sweep.table_checks import is_int, reject_unknown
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

    reject_unknown(data, _TOP_TABLES, "", where)
    sweep = where.table(data, "sweep")
    reject_unknown(sweep, _SWEEP_KEYS, "sweep", where)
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
    risk = risk_settings(data, where) if "risk" in data else None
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
        if not is_int(start) or not is_int(count) or count < 1 or start < 0:
            raise where.error("sweep.seeds", "start and count must be integers, start >= 0 "
                                             "and count >= 1")
        if count > MAX_CELLS:
            raise where.error("sweep.seeds", f"count = {count:,} seeds is more than the "
                                             f"limit of {MAX_CELLS:,} cells")
        return range(start, start + count)  # counted, not listed
    values = value if isinstance(value, list) else [value]
    if not values or not all(is_int(v) and v >= 0 for v in values):
        raise where.error("sweep.seeds", "must be a non-negative integer or a list of them")
    if len(set(values)) != len(values):
        raise where.error("sweep.seeds", "lists a seed twice")
    return tuple(values)


def _flights(data: Mapping[str, Any], where: KeyLocator, base: Path) -> FlightSettings:
    """The ``[flights]`` table. Every flight of a cell has its own name (the findings group
    a plan's flights by it): a scenario's flight is named after its file's stem (two
    scenario files with the same stem are an error naming both, as is one file listed
    twice); a family's flights are ``<kind>000``, ``<kind>001``, ... numbered on across the
    entries of the same kind (``[{kind = "gust", runs = 2}, {kind = "gust", runs = 1}]``:
    gust000, gust001, gust002); a scenario whose stem is such a name is an error."""
    table = where.table(data, "flights")
    reject_unknown(table, _FLIGHT_KEYS, "flights", where)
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
        if not is_int(runs) or runs < 1:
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
