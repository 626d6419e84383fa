"""The stages of a sweep cell: load -> plan (cached on disk by content) -> risk at every
level -> flights, one small method of `Stages` each, so the executor and the records never
see the planner, the risk analyser or the simulator. A config may name other stages
(``[sweep] stages = "module:attribute"``); the contract and the plan cache's layout are in
``docs/sweeps.md``.
"""

from __future__ import annotations

import fcntl
import hashlib
import importlib
import importlib.util
import io
import json
import os
import shutil
import sys
import tempfile
import threading
import tomllib
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

import stlmission
from stlmission.experiments.sweep.atomic_write import file_sha256, new_file_mode
from stlmission.experiments.sweep.cells import (
    DECLARED,
    PAPER,
    FlightSettings,
    FlightSpec,
    LevelSpec,
    RiskSettings,
)
from stlmission.mission import Mission, load_mission

__all__ = ["FlightOutcome", "PlanOutcome", "Stages", "flight_seed", "plan_key",
           "resolve_stages"]


@dataclass
class PlanOutcome:
    """A plan as the sweep keeps it: enough to rebuild every record from the cache."""

    key: str
    trajectory: pd.DataFrame
    summary: pd.DataFrame
    robustness: float
    status: str
    success: bool
    solve_time: float
    cached: bool = False
    recomputed: str = ""  # why a cached copy was not used (failed its content check)


@dataclass
class FlightOutcome:
    """One closed-loop flight: its sample table and its replanning events."""

    flight: pd.DataFrame
    replans: pd.DataFrame


def plan_key(mission: Mission, options: Mapping[str, Any], planner: str = "") -> str:
    """Content hash of a plan: mission content hash + planner options + package version
    (+ the planner's name when it is not the real one, so stand-ins never share)."""
    text = json.dumps({"mission": mission.content_hash, "options": dict(options),
                       "version": stlmission.__version__, "planner": planner},
                      sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# The flight summary's outcome, repeated on every row of the flight's records: whether it
# completed or diverged (and when), and how the mission fared against where the worker was
FLIGHT_OUTCOME = ("status", "reason", "diverged_at", "mission_robustness", "mission_satisfied",
                  "mission_replans", "mission_replans_adopted", "mission_replan_time_max_s")


def flight_seed(cell_seed: int, index: int) -> int:
    """The seed of flight ``index`` of a cell: independent streams per flight."""
    return int(np.random.SeedSequence([int(cell_seed), int(index)]).generate_state(1)[0])


class Stages:
    """The real stages (module docstring); subclass or replace any method."""

    # -- load ---------------------------------------------------------------------------
    def load(self, path: str, params: Mapping[str, str]) -> Mission:
        """The mission with the cell's param overrides, compiled once per worker process
        for as long as its files are unchanged (`loaded_mission`)."""
        return loaded_mission(path, params)

    # -- plan ---------------------------------------------------------------------------
    def solve(self, mission: Mission, options: Mapping[str, Any]) -> Any:
        """One planner call; returns an object with the attributes of `PlanOutcome`."""
        return mission.plan(**dict(options))

    def plan(self, mission: Mission, options: Mapping[str, Any], cache: Path) -> PlanOutcome:
        """The plan of ``mission`` with ``options``, from ``cache`` when there."""
        planner = type(self).__qualname__
        key = plan_key(mission, options, "" if type(self) is Stages else planner)
        try:
            cached = read_cached_plan(cache, key)
        except DamagedCacheEntry:
            cached = None  # looked at again under the lock (another worker may be fixing it)
        if cached is not None:
            return cached
        with plan_lock(cache, key):  # one solver per plan; the others wait, then read it
            recomputed = ""
            try:
                cached = read_cached_plan(cache, key)
            except DamagedCacheEntry as damage:
                discard_cached_plan(cache, key)
                recomputed = f"{damage}; solved it again"
            if cached is not None:
                return cached
            outcome = self._solve_and_store(mission, options, cache, key)
            outcome.recomputed = recomputed
            return outcome

    def _solve_and_store(self, mission: Mission, options: Mapping[str, Any], cache: Path,
                         key: str) -> PlanOutcome:
        plan = self.solve(mission, options)
        summary = getattr(plan, "summary", None)
        outcome = PlanOutcome(
            key=key,
            trajectory=pd.DataFrame(plan.trajectory),
            summary=(pd.DataFrame(summary).reset_index(drop=True)
                     if summary is not None else pd.DataFrame(index=[0])),
            robustness=float(plan.robustness),
            status=str(plan.status),
            success=bool(plan.success),
            solve_time=float(getattr(plan, "solve_time", float("nan"))),
        )
        write_cached_plan(cache, outcome)  # failures too: a failed solve is deterministic
        return outcome

    # -- risk ---------------------------------------------------------------------------
    def risk(self, mission: Mission, trajectory: pd.DataFrame, settings: RiskSettings,
             seed: int, plan_key: str, summary: pd.DataFrame | None = None
             ) -> tuple[pd.DataFrame, pd.DataFrame]:
        """Risk table and samples of the plan at every level of ``settings``, the attitude
        read as ``settings.attitude`` (column ``attitude``); with ``settings.adaptive``
        also the closed loop, re-planned warm from the plan (``summary``: its one-row
        summary), on this worker (``loop`` = open|closed)."""
        from stlmission.experiments.risk.adaptive import analyse_adaptive_risk
        from stlmission.experiments.risk.analysis import RiskLevel, analyse_risk
        from stlmission.experiments.risk.attitude import attitude_levels, attitude_reading

        levels = risk_levels(mission, settings)
        if levels is None and mission.compiled.uncertainties:
            levels = [RiskLevel("declared", tuple(mission.compiled.uncertainties))]
        if levels is not None:
            levels = attitude_levels(levels, settings.attitude)
        if settings.adaptive:
            if levels is None:
                raise ValueError("the mission declares no uncertainty; give [risk] levels")
            if summary is None or summary.empty:
                raise ValueError("adaptive risk re-plans warm from the plan: its summary is "
                                 "missing")
            result, _ = analyse_adaptive_risk(
                mission, trajectory, summary.iloc[0], levels, settings.samples, seed=seed,
                betas=settings.betas, delta=settings.delta, target=settings.target,
                observe_at=settings.observe_at, plan_id=plan_key, workers=1)
        else:
            result = analyse_risk(
                mission.compiled, trajectory, samples=settings.samples, seed=seed,
                betas=settings.betas, delta=settings.delta, levels=levels,
                smooth=settings.smooth, target=settings.target, plan_id=plan_key,
                margins=True,  # margin_<predicate> per sample: the report's failing predicates
            )
        reading = attitude_reading(settings.attitude, levels) if levels else settings.attitude
        return result.table.assign(attitude=reading), result.samples

    # -- flights ------------------------------------------------------------------------
    def disturbances(self, mission: Mission, flight: FlightSpec, seed: int) -> Any:
        """The disturbances of one flight: a scenario file read by the runtime, or one
        draw (seeded by ``seed``) of a random family (`disturbance_families.FAMILIES`)."""
        from stlmission.runtime.disturbance_families import random_family
        from stlmission.runtime.disturbances import load_disturbances

        if flight.scenario is not None:
            return load_disturbances(Path(flight.scenario))
        return random_family(flight.family, seed, mission.ir.rotor_count)

    def runtime_config(self, settings: FlightSettings) -> Any:
        """The simulator's config: the settings' file (or the runtime's default) with
        their overrides."""
        from stlmission.runtime.config import load_runtime_config

        return load_runtime_config(settings.runtime_config, dict(settings.options))

    def fly(self, mission: Mission, trajectory: pd.DataFrame, flight: FlightSpec, seed: int,
            config: Any) -> FlightOutcome:
        """One closed-loop flight of the plan (``config``: from `runtime_config`)."""
        from stlmission.runtime.simulate import simulate

        result = simulate(mission.compiled, trajectory, self.disturbances(mission, flight, seed),
                          seed,
                          config)
        table = getattr(result, "table", None)
        if table is None:
            table = result.flight
        events = getattr(result, "events_table", None)
        replans = events() if callable(events) else getattr(result, "replans", None)
        summary = getattr(result, "summary", None) or {}
        outcome = {name: summary[name] for name in FLIGHT_OUTCOME if name in summary}
        return FlightOutcome(pd.DataFrame(table).assign(**outcome),
                             pd.DataFrame(replans) if replans is not None else pd.DataFrame())


# --------------------------------------------------------------------------- missions

# A worker runs hundreds of cells of the same few missions: each is compiled once per
# process (parsing is most of a flight cell's start-up) and used again while the files it
# was read from are unchanged.
_MISSIONS: dict[tuple[str, tuple[tuple[str, str], ...]], tuple[tuple, Mission]] = {}
_MISSIONS_LOCK = threading.Lock()


def _file_signature(path: Path | None) -> tuple:
    """(size, mtime [ns], inode) of a file, or None when it cannot be read."""
    if path is None:
        return ()
    try:
        status = os.stat(path)
    except OSError:
        return (None,)
    return (status.st_size, status.st_mtime_ns, status.st_ino)


def _vehicle_signature(vehicle: Path | None) -> tuple:
    """`_file_signature` of a vehicle file and of the URDF it names, if any (a long-lived
    worker must not keep a mission whose URDF was edited)."""
    if vehicle is None:
        return ()
    try:
        urdf = tomllib.loads(Path(vehicle).read_text()).get("urdf")
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        urdf = None
    named = (Path(vehicle).parent / urdf) if isinstance(urdf, str) and urdf else None
    return (_file_signature(vehicle), _file_signature(named))


def loaded_mission(path: str, params: Mapping[str, str]) -> Mission:
    """`load_mission` ``(path, params)``, from this process's memo while the mission file's
    bytes and its vehicle file's (and its URDF's) size and mtime are unchanged. A mission
    that includes other files is compiled every time (its includes are not tracked here)."""
    source = Path(path).resolve()
    text = source.read_bytes()
    key = (str(source), tuple(sorted((str(k), str(v)) for k, v in params.items())))
    with _MISSIONS_LOCK:
        held = _MISSIONS.get(key)
    if held is not None:
        (digest, vehicle, vehicle_signature), mission = held
        if digest == hashlib.sha256(text).digest() and vehicle_signature == _vehicle_signature(
                vehicle):
            return mission
    mission = load_mission(path, dict(params))
    if b"include" not in text:
        vehicle = mission.vehicle_path
        signature = (hashlib.sha256(text).digest(), vehicle, _vehicle_signature(vehicle))
        with _MISSIONS_LOCK:
            _MISSIONS[key] = (signature, mission)
    return mission


# -------------------------------------------------------------------------------- levels


def risk_levels(mission: Mission, settings: RiskSettings) -> Sequence[Any] | None:
    """`RiskLevel` s of ``settings`` for ``mission`` (None: the declared uncertainty)."""
    from stlmission.experiments.risk.analysis import RiskLevel, frame_uncertainty, paper_levels

    if settings.levels == DECLARED:
        return None
    if settings.levels == PAPER:
        return paper_levels(frame_uncertainty(mission.ir, settings.frame))
    levels = []
    for spec in settings.levels:
        assert isinstance(spec, LevelSpec)
        # what the level leaves out is the mission's: its declared uncertainty, else the
        # frame's nominal pose (zero variances)
        base = frame_uncertainty(mission.ir, spec.frame)
        given = {name: value for name, value in (
            ("position_mean", spec.position_mean), ("position_variance", spec.position_variance),
            ("rpy_mean", spec.rpy_mean), ("rpy_variance", spec.rpy_variance))
            if value is not None}
        levels.append(RiskLevel(spec.name, (replace(base, **given),)))
    return levels


# --------------------------------------------------------------------------- plan cache


@contextmanager
def plan_lock(cache: Path, key: str) -> Iterator[None]:
    """An exclusive lock on plan ``key`` (``fcntl.flock`` of ``<cache>/.<key>.lock``):
    cells that need the same plan at the same time solve it once. The lock dies with
    its holder, so a killed worker never blocks the others."""
    Path(cache).mkdir(parents=True, exist_ok=True)
    with open(Path(cache) / f".{key}.lock", "a+") as handle:
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)


class DamagedCacheEntry(Exception):
    """A cached plan whose files are missing, unreadable or no longer match the content
    hashes written with them; the message is a sentence."""


_PLAN_FILES = ("trajectory.parquet", "plan.parquet")
_CACHE_MANIFEST = "manifest.json"  # {file name: sha256 of its bytes}


def read_cached_plan(cache: Path, key: str) -> PlanOutcome | None:
    """The cached plan ``key``, or None when there is none.

    Raises:
        DamagedCacheEntry: the entry exists but a file is missing, unreadable or does
            not match its recorded sha256 (edited, truncated, corrupt).
    """
    folder = Path(cache) / key
    if not folder.is_dir():
        return None
    try:
        recorded = json.loads((folder / _CACHE_MANIFEST).read_text())
        contents = {name: (folder / name).read_bytes() for name in _PLAN_FILES}
    except FileNotFoundError as missing:
        raise DamagedCacheEntry(f"the cached plan {folder} lacks "
                                f"{Path(missing.filename).name}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise DamagedCacheEntry(f"the cached plan {folder} cannot be read "
                                f"({type(error).__name__})") from None
    for name, content in contents.items():
        if not isinstance(recorded, dict) or recorded.get(name) != hashlib.sha256(
                content).hexdigest():
            raise DamagedCacheEntry(f"the cached plan {folder}: {name} does not match the "
                                    f"content hash written with it (edited or corrupt)")
    row = pd.read_parquet(io.BytesIO(contents["plan.parquet"]))
    trajectory = pd.read_parquet(io.BytesIO(contents["trajectory.parquet"]))
    meta = json.loads(str(row["_plan"].iloc[0]))
    summary = row.drop(columns=["_plan"])
    return PlanOutcome(key, trajectory, summary, float(meta["robustness"]), meta["status"],
                       bool(meta["success"]), float(meta["solve_time"]), cached=True)


def discard_cached_plan(cache: Path, key: str) -> None:
    """Remove a damaged entry (renamed out of the way first, so no reader sees half)."""
    folder = Path(cache) / key
    graveyard = Path(tempfile.mkdtemp(dir=cache, prefix=f".{key}.damaged."))
    with suppress(FileNotFoundError):
        os.rename(folder, graveyard / key)
    shutil.rmtree(graveyard, ignore_errors=True)


def write_cached_plan(cache: Path, outcome: PlanOutcome) -> None:
    """Store ``outcome`` under its key with the sha256 of each file (atomic: built in a
    temporary folder, then renamed; files and folder get the umask's modes)."""
    folder = Path(cache) / outcome.key
    if folder.is_dir():
        return
    Path(cache).mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=cache, prefix=f".{outcome.key}."))
    try:
        outcome.trajectory.to_parquet(staging / "trajectory.parquet", index=False)
        row = outcome.summary.reset_index(drop=True).iloc[:1].copy()
        if row.empty:
            row = pd.DataFrame(index=[0])
        row["_plan"] = json.dumps({"robustness": outcome.robustness, "status": outcome.status,
                                   "success": outcome.success,
                                   "solve_time": outcome.solve_time})
        row.to_parquet(staging / "plan.parquet", index=False)
        hashes = {name: file_sha256(staging / name) for name in _PLAN_FILES}
        (staging / _CACHE_MANIFEST).write_text(json.dumps(hashes, indent=1))
        os.chmod(staging, new_file_mode() | ((new_file_mode() & 0o444) >> 2))  # +x = +r
        try:
            os.rename(staging, folder)
        except OSError:  # another worker stored the same plan first
            shutil.rmtree(staging, ignore_errors=True)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


# ------------------------------------------------------------------------------ resolve

_RESOLVING = threading.Lock()
_RESOLVED: dict[str | None, Stages] = {}


def resolve_stages(reference: str | None) -> Stages:
    """The stages named by a config (``module:attribute`` or ``file.py:attribute``), or
    the real ones. A class is instantiated."""
    # a Dask worker runs cells on several threads: without the lock a second thread could
    # find a file's module in sys.modules before the first has executed it
    with _RESOLVING:
        if reference not in _RESOLVED:
            _RESOLVED[reference] = _load_stages(reference)
        return _RESOLVED[reference]


def _load_stages(reference: str | None) -> Stages:
    if reference is None:
        return Stages()
    location, _, attribute = reference.rpartition(":")
    if location.endswith(".py"):
        name = "_sweep_stages_" + hashlib.sha256(location.encode()).hexdigest()[:8]
        module = sys.modules.get(name)
        if module is None:
            spec = importlib.util.spec_from_file_location(name, location)
            if spec is None or spec.loader is None:
                raise ImportError(f"cannot load stages from '{location}'")
            module = importlib.util.module_from_spec(spec)
            sys.modules[name] = module  # dataclasses in the file look themselves up there
            try:
                spec.loader.exec_module(module)
            except BaseException:
                del sys.modules[name]
                raise
    else:
        module = importlib.import_module(location)
    stages: Any = getattr(module, attribute)
    return stages() if isinstance(stages, type) else stages
