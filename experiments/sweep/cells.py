"""The cells of a sweep: the parsed config (`SweepConfig`), its risk and flight settings,
and `expand_cells`, which turns a config into independent cells."""

from __future__ import annotations

import hashlib
import itertools
import json
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from stlmission.experiments.risk.defaults import BETAS, DELTA, SAMPLES

__all__ = [
    "DECLARED",
    "PAPER",
    "Cell",
    "FlightSettings",
    "FlightSpec",
    "LevelSpec",
    "RiskSettings",
    "MAX_CELLS",
    "SweepConfig",
    "count_cells",
    "expand_cells",
    "iter_cells",
]

PAPER = "paper"
DECLARED = "declared"
# the planner-options table of ``[plan] options``, kept in a cell as sorted (name, value) pairs
OPTIONS = "options"
# The most cells (and flights per plan) a config may expand to: a config is counted before
# it is expanded, so a typo such as ``count = 100000000`` is an error, not a hung machine.
MAX_CELLS = 1_000_000

@dataclass(frozen=True)
class LevelSpec:
    """One uncertainty level as written in the config; unset parts come from the mission's
    declared uncertainty of ``frame`` at run time, else from the frame's nominal pose (zero
    variances)."""

    name: str
    frame: str
    position_variance: tuple[float, float, float] | None = None
    position_mean: tuple[float, float, float] | None = None
    rpy_mean: tuple[float, float, float] | None = None
    rpy_variance: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class RiskSettings:
    """The risk stage: K, betas, delta and the levels (``"paper"``, ``"declared"`` or
    explicit `LevelSpec` s); ``attitude`` the reading of the frame's roll, pitch, yaw
    (`experiments.risk.attitude`); ``adaptive`` adds the closed loop, the pose known at
    ``observe_at`` [s]."""

    samples: int = SAMPLES
    betas: tuple[float, ...] = BETAS
    delta: float = DELTA
    levels: str | tuple[LevelSpec, ...] = DECLARED
    frame: str = "operator"
    target: float = 0.8
    smooth: bool = False
    attitude: str = "sampled"
    adaptive: bool = False
    observe_at: float = 0.0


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

    ``cell_id`` is a hash of everything that determines the cell's results, not of the
    config as a whole: the mission (`_mission_hash`), params, options, seed, risk and flight
    settings, the stages, the package version (``stlmission.__version__``) and the bytes of
    every other file the cell reads (`cell_inputs`: its scenario files, the runtime config
    file, the packaged default when none is named, and the stages' source file). Editing an
    unrelated part of a config keeps finished cells; editing an input, or a new release,
    makes ``--resume`` run the cell again."""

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
        """The keyword arguments of ``Mission.plan``; ``options`` (from ``[plan] options``)
        is a table name -> value."""
        return {name: dict(value) if name == OPTIONS else value
                for name, value in self.plan_options}

    @property
    def mission_stem(self) -> str:
        return Path(self.mission_path).stem

    def describe(self) -> str:
        """One line for ``--dry-run``."""
        params = " ".join(f"{k}={v}" for k, v in self.params) or "-"
        options = " ".join(f"{k}={_option_text(k, v)}" for k, v in self.plan_options) or "-"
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


def _option_text(name: str, value: Any) -> str:
    """A plan setting as ``--dry-run`` shows it; the options table as ``{a=1,b=2}``."""
    if name == OPTIONS:
        return "{" + ",".join(f"{k}={v}" for k, v in value) + "}"
    return str(value)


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
    seeds: Sequence[int]  # a tuple, or a range for {start, count}
    param_axes: tuple[tuple[tuple[str, ...], tuple[tuple[str, ...], ...]], ...]
    plan_axes: tuple[tuple[str, tuple[Any, ...]], ...]
    risk: RiskSettings | None
    flights: FlightSettings | None
    stages: str | None
    granularity: str = "plan"

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(name for names, _ in self.param_axes for name in names)


def _product(axes: Sequence[tuple[tuple[str, ...], Sequence[tuple[Any, ...]]]]
             ) -> Iterable[tuple[tuple[str, Any], ...]]:
    for combination in itertools.product(*(values for _, values in axes)):
        pairs: list[tuple[str, Any]] = []
        for (names, _), values in zip(axes, combination, strict=True):
            pairs += list(zip(names, values, strict=True))
        yield tuple(pairs)


def _mission_hash(path: Path, choices: Sequence[tuple[str, str]] = ()) -> str:
    """What a finished cell was made from: the mission file's bytes and the mission's
    content hash (its includes and its vehicle's physical description, the URDF's numbers
    included) as compiled with ``choices`` (the cell's values of the mission's choice params,
    which pick the `when` blocks and so possibly another vehicle file), so editing an
    included file or the vehicle file makes its cells run again. A mission that does not
    compile is hashed by its bytes alone (its cells fail and say why)."""
    from stlmission.compiler.language.errors import MissionError
    from stlmission.mission import load_mission

    text = path.read_bytes()
    try:
        compiled = load_mission(path, dict(choices)).content_hash
    except (MissionError, ValueError, OSError):
        compiled = ""
    return hashlib.sha256(text + compiled.encode()).hexdigest()[:16]


def _choice_params(path: Path) -> frozenset[str]:
    """The names of the mission's choice params (in `when` blocks too): the params that can
    change which files the mission reads. Empty when the file does not parse."""
    from stlmission.compiler.language.declarations import declared_params, load_declarations
    from stlmission.compiler.language.errors import MissionError

    try:
        declarations = load_declarations(path)
    except (MissionError, ValueError, OSError):
        return frozenset()
    return frozenset(name for name, choice in declared_params(declarations).items() if choice)


def file_digest(path: str | Path) -> str:
    """sha256 of a file's bytes; ``"unreadable"`` when it cannot be read (the cell that
    reads it fails and says why)."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return "unreadable"


def stages_source(stages: str | None) -> Path | None:
    """The source file of ``[sweep] stages``: the ``file.py`` of ``"file.py:attribute"``,
    the module's file of ``"module:attribute"`` when it is found on ``sys.path`` without
    importing anything (None otherwise, and for the real stages: the package version
    stands for them)."""
    if stages is None:
        return None
    location = stages.rpartition(":")[0]
    if location.endswith(".py"):
        return Path(location)
    from importlib.machinery import PathFinder

    search: list[str] | None = None
    spec = None
    for part in location.split("."):
        try:
            spec = PathFinder.find_spec(part, search)
        except (ImportError, ValueError):
            return None
        if spec is None:
            return None
        search = list(spec.submodule_search_locations or [])
    origin = getattr(spec, "origin", None)
    return Path(origin) if origin and Path(origin).is_file() else None


def cell_inputs(flights: FlightSettings | None, stages: str | None,
                digest: Any = file_digest) -> dict[str, Any]:
    """The sha256 of every file a cell reads besides its mission (``digest(path)``): the
    scenario file of each of its flights, the runtime config file (the packaged default
    when the config names none) when it flies, and the stages' source file."""
    inputs: dict[str, Any] = {}
    if flights is not None:
        from stlmission.runtime.config import DEFAULT_CONFIG_PATH

        inputs["runtime_config"] = digest(flights.runtime_config or DEFAULT_CONFIG_PATH)
        inputs["scenarios"] = [digest(flight.scenario) for flight in flights.flights
                               if flight.scenario is not None]
    source = stages_source(stages)
    if source is not None:
        inputs["stages"] = digest(source)
    return inputs


def count_cells(config: SweepConfig) -> int:
    """How many cells ``config`` expands to, without expanding it."""
    points = len(config.missions) * len(config.seeds)
    for _, values in (*config.param_axes, *config.plan_axes):
        points *= len(values)
    return points * len(_parts(config))


def expand_cells(config: SweepConfig, output: Path | None = None) -> list[Cell]:
    """All cells of ``config`` in a stable order (`iter_cells`)."""
    return list(iter_cells(config, output))


def iter_cells(config: SweepConfig, output: Path | None = None) -> Iterator[Cell]:
    """The cells of ``config`` one at a time, in a stable order: missions, then params
    (product of the axes in file order, last varying fastest), then plan options, then
    seeds (with ``granularity = "task"``: every plan cell first, then the flight cells,
    so workers solve different plans at once and flights find them in the cache). Only
    the cells taken are built (``--dry-run`` of a huge config prints the first ones)."""
    import stlmission

    out_dir = Path(output).resolve() if output is not None else config.output
    plan_cache = config.plan_cache if output is None else (
        config.plan_cache if config.plan_cache != config.output / "plan_cache"
        else out_dir / "plan_cache")
    plan_axes = [((name,), [(v,) for v in values]) for name, values in config.plan_axes]
    digests: dict[str, str] = {}  # path -> sha256, each file read once per expansion

    def digest(path: str | Path) -> str:
        key = str(path)
        if key not in digests:
            digests[key] = file_digest(key)
        return digests[key]

    parts = [(part, risk, flights, hashlib.sha256(json.dumps(
                 [repr(risk), repr(flights), cell_inputs(flights, config.stages, digest)],
                 sort_keys=True).encode()).hexdigest())
             for part, risk, flights in _parts(config)]
    passes = ([parts[:1], parts[1:]] if config.granularity == "task" and len(parts) > 1
              else [parts])
    version = stlmission.__version__  # a new release runs every cell again
    mission_hashes: dict[tuple[Path, tuple[tuple[str, str], ...]], str] = {}
    choices: dict[Path, frozenset[str]] = {}
    index = 0
    for chosen in passes:
        for mission in config.missions:
            if mission not in choices:
                choices[mission] = _choice_params(mission)
            for params in _product(config.param_axes):
                chosen_choices = tuple((k, str(v)) for k, v in params if k in choices[mission])
                if (mission, chosen_choices) not in mission_hashes:
                    mission_hashes[mission, chosen_choices] = _mission_hash(
                        mission, chosen_choices)
                mission_hash = mission_hashes[mission, chosen_choices]
                for options in _product(plan_axes):
                    for seed in config.seeds:
                        for part, risk, flights, settings in chosen:
                            identity = json.dumps({
                                "mission": mission_hash, "params": params, "plan": options,
                                "seed": seed, "settings": settings,
                                "stages": config.stages, "part": part, "version": version,
                            }, sort_keys=True, default=str)
                            yield Cell(
                                cell_id=hashlib.sha256(identity.encode()).hexdigest()[:16],
                                index=index, sweep=config.name,
                                config_hash=config.config_hash, mission_path=str(mission),
                                params=tuple((k, str(v)) for k, v in params),
                                plan_options=tuple(options), seed=seed, risk=risk,
                                flights=flights, output=str(out_dir),
                                plan_cache=str(plan_cache), stages=config.stages,
                                param_names=config.param_names, part=part,
                            )
                            index += 1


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
