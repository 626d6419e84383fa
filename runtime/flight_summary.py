"""The record of a flight: how it ended (`Outcome`), its table (flight.parquet) and its
summary numbers (summary.json).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pandas as pd

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.compiler.vehicles.multirotor import Vehicle
from stlmission.runtime.config import RuntimeConfig
from stlmission.runtime.flight_events import RESUME, Event
from stlmission.runtime.monitor import Check
from stlmission.runtime.reference import KINDS, Reference, state_columns

__all__ = ["Outcome", "fill_flown_metrics", "flight_columns", "flight_table", "pose_columns",
           "summarise", "summary_json"]


@dataclass(frozen=True)
class Outcome:
    """How a flight ended: ``status`` "completed" (flown to the plan's end and its tail) or
    "diverged" (the state left the `Envelope`: ``reason``, one sentence, at ``diverged_at``
    [s]; the flight table stops before that sample)."""

    status: str = "completed"
    reason: str = ""
    diverged_at: float = math.nan

    def summary(self) -> dict[str, float | str]:
        """The summary's first keys: status, reason, diverged_at [s] (nan when completed)."""
        return {"status": self.status, "reason": self.reason, "diverged_at": self.diverged_at}


def pose_columns(frames: Mapping[str, FramePose], mission: CompiledMission) -> np.ndarray:
    """Each mission frame's true position [m] and yaw [rad] (the flight table's
    ``frame_<name>_*`` columns)."""
    values = []
    for name in mission.frames:
        pose = frames[name]
        rotation = np.asarray(pose.rotation)
        values += [*np.asarray(pose.position, dtype=float),
                   math.atan2(rotation[1, 0], rotation[0, 0])]
    return np.array(values)


def flight_columns(n: int, frames: list[str]) -> list[str]:
    """flight.parquet's columns as the loop records them (`flight_rows`), in order."""
    states = state_columns(n)
    poses = [f"frame_{name}_{axis}" for name in frames for axis in ("x", "y", "z", "yaw")]
    return ["t", *states, *(f"ref_{c}" for c in states), "nom_p_x", "nom_p_y", "nom_p_z",
            "rho_hat", "deviation", "f_x", "f_y", "f_z", *poses, "segment"]


def flight_table(rows: np.ndarray, n: int, vehicle: Vehicle, frames: list[str]
                 ) -> pd.DataFrame:
    """flight.parquet from the recorded ``rows`` (R, `flight_columns`): the segment's kind
    by name, and the rotor speeds [Hz] from the rotor forces."""
    columns = flight_columns(n, frames)
    data = np.asarray(rows, dtype=float).reshape(len(rows), len(columns))
    table = pd.DataFrame(data, columns=columns)
    table["segment"] = [KINDS[int(k)] for k in data[:, -1]]
    for i in range(n):
        table[f"rotor_speed_{i + 1}"] = np.sqrt(np.maximum(table[f"xi_{i + 1}"], 0.0) / vehicle.c_f)
    return table


def fill_flown_metrics(events: list[Event], table: pd.DataFrame, reference: Reference,
                       config: RuntimeConfig) -> None:
    """Each successful recovery's flown reconnection error [m] and least rho_hat [m]
    after its margin ramp until it reconnects, from the flight's rows (``table``, every
    control period). A recovery cut short by a later segment or an adopted mission re-plan
    (its segment in ``reference`` ends before t_reconnect) gets ``t_superseded`` instead of
    a reconnection error, and its margin only while it was followed."""
    t = table["t"].to_numpy()
    positions = table[["p_x", "p_y", "p_z"]].to_numpy()
    rho = table["rho_hat"].to_numpy()
    if not t.size:
        return
    ends = {s.event: s.end for s in reference.segments if s.kind == "recovery"}
    for event in events:
        if event.fallback or not event.success or math.isnan(event.t_reconnect):
            continue
        end = ends.get(event.index, event.t_reconnect)
        superseded = end < event.t_reconnect - 1e-9
        if superseded:
            event.t_superseded = end
        elif event.t_reconnect <= t[-1] + 1e-9:
            flown = np.array([np.interp(event.t_reconnect, t, positions[:, i]) for i in range(3)])
            event.reconnection_error = float(np.linalg.norm(
                flown - reference.nominal.sample(event.t_reconnect)[0][0:3]))
        followed = t < end - 1e-9 if superseded else t <= end + 1e-9
        window = (t >= event.t_start + config.replanner.margin_ramp_time) & followed
        if window.any():
            event.rho_hat_flown_recovery = float(rho[window].min())


def summarise(events: list[Event], table: pd.DataFrame, checks: list[Check],
              config: RuntimeConfig) -> dict[str, float | int | str]:
    """The flight's summary numbers.

    Keys: triggers (of every kind; not the re-tries from a fallback's hold, which are
    ``resumes``), recoveries (successful solves within t_c), fallbacks,
    min_rho_hat [m]
    (whole flight), min_rho_hat_recovered [m] (flown, on each recovery after its margin
    ramp while it was followed), collisions (entries into rho_hat < 0, i.e. leaving the
    workspace or entering a forbidden region), max/median reconnection_error [m] (of the
    recoveries that reconnected), solve_time p50/p90/max [ms],
    max and median tracking error [m] (deviation from the active reference), mission re-plans
    (the worker moved) requested and adopted, their largest wall-clock solve time [s].
    ``table`` holds a row per control period, so the numbers do not depend on
    ``record_step``.
    """
    solved = [e for e in events if e.kind == "recovery" and e.status != "monitor only"]
    mission_replans = [e for e in events if e.kind == "mission"]
    replan_times = [e.solve_time for e in mission_replans if e.status != "monitor only"]
    times = np.array([e.solve_time for e in solved]) * 1e3
    errors = np.array([e.reconnection_error for e in events
                       if not math.isnan(e.reconnection_error)])
    recovered = np.array([e.rho_hat_flown_recovery for e in events
                          if not math.isnan(e.rho_hat_flown_recovery)])
    rho = table["rho_hat"].to_numpy()
    below = rho < 0.0
    collisions = int(below[:1].sum()) + int(np.sum(below[1:] & ~below[:-1]))
    nan = math.nan
    deviation = table["deviation"]
    return {
        "triggers": sum(1 for e in events if e.reason != RESUME),
        "resumes": sum(1 for e in events if e.reason == RESUME),
        "recoveries": sum(1 for e in solved if not e.fallback),
        "fallbacks": sum(1 for e in solved if e.fallback),
        "min_rho_hat": float(rho.min()) if rho.size else nan,
        "min_rho_hat_recovered": float(recovered.min()) if recovered.size else nan,
        "collisions": collisions,
        "reconnection_error_max": float(errors.max()) if errors.size else nan,
        "reconnection_error_median": float(np.median(errors)) if errors.size else nan,
        "solve_time_p50_ms": float(np.percentile(times, 50)) if times.size else nan,
        "solve_time_p90_ms": float(np.percentile(times, 90)) if times.size else nan,
        "solve_time_max_ms": float(times.max()) if times.size else nan,
        "tracking_error_max": float(deviation.max()) if len(deviation) else nan,
        "tracking_error_median": float(deviation.median()) if len(deviation) else nan,
        "mission_replans": len(mission_replans),
        "mission_replans_adopted": sum(e.status == "adopted" for e in mission_replans),
        "mission_replan_time_max_s": max(replan_times) if replan_times else nan,
        "kappa_crit": config.monitor.kappa_crit,
        "zeta": config.monitor.zeta,
    }


def summary_json(summary: Mapping[str, object]) -> str:
    """summary.json: strict JSON (a nan or infinite number, "not measured", is null)."""
    def strict(value: object) -> object:
        if isinstance(value, float | np.floating) and not math.isfinite(value):
            return None
        if isinstance(value, np.integer | np.bool_):
            return value.item()
        return value

    return json.dumps({k: strict(v) for k, v in summary.items()}, indent=2, allow_nan=False,
                      default=str)
