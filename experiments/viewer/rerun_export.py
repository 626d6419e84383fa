"""A plan or a flight as a Rerun recording (``.rrd``): the vehicle's pose over time, the
regions as boxes moving with their frame, the worker's frame, the planned (nominal),
flown and re-planned paths, and as time series the rotor speeds, each named predicate's
robustness (margin) and a flight's monitor signals. Open it with ``rerun FILE.rrd``."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from stlmission.compiler.semantics.geometry import FramePose
from stlmission.compiler.semantics.signals import TrajectoryError
from stlmission.experiments.figures.frame_paths import frame_paths, replanned_paths
from stlmission.experiments.trajectory_grid import on_mission_grid
from stlmission.experiments.viewer import entities
from stlmission.experiments.viewer.frames import flown_tracks, log_frames, nominal_tracks
from stlmission.experiments.viewer.paths import log_path
from stlmission.experiments.viewer.recording import (
    TIMELINE,
    Layout,
    SeriesPanel,
    ViewerError,
    require_rerun,
    write_recording,
)
from stlmission.experiments.viewer.regions import log_regions
from stlmission.experiments.viewer.series import log_series, predicate_traces
from stlmission.experiments.viewer.vehicle import log_vehicle_body, log_vehicle_pose

if TYPE_CHECKING:
    import rerun as rr

    from stlmission.mission import Mission
    from stlmission.runtime.simulate import Flight

__all__ = ["export_flight", "export_plan"]

POSITION = ["p_x", "p_y", "p_z"]
EULER = ["roll", "pitch", "yaw"]
# the margins' axis shows where each predicate changes sign; a predicate far from its
# region (tens of metres or scales) stays readable by zooming out
MARGIN_RANGE = (-2.0, 2.0)
PLAN_PANELS = (SeriesPanel(entities.MARGINS, "predicate robustness over time (> 0: holds; "
                                             "m or the predicate's scale)", MARGIN_RANGE),
               SeriesPanel(entities.ROTOR_SPEEDS, "rotor speeds [Hz]"))
FLIGHT_PANELS = (*PLAN_PANELS,
                 SeriesPanel(entities.FLIGHT_SERIES,
                             "monitor: critical margin rho_hat, deviation [m]"))
# the camera looks at the path's middle from behind-left and above, this many times the
# path's extent away (at least MIN_EYE_DISTANCE m)
EYE_DIRECTION = np.array([-0.55, 0.65, 0.52])
EYE_DISTANCE = 1.5
MIN_EYE_DISTANCE = 4.0


def export_plan(mission: Mission, trajectory: pd.DataFrame, path: Path) -> None:
    """Write the planned ``trajectory`` (a trajectory table on the mission's grid) of
    ``mission`` to the recording ``path``: the frames at their nominal poses."""
    _check_three_d(mission, trajectory)
    times = trajectory["t"].to_numpy(dtype=float)

    def log(recording: rr.RecordingStream) -> None:
        log_frames(recording, nominal_tracks(mission, len(times)), times)
        _log_scene(recording, mission, trajectory)
        log_path(recording, "planned", trajectory[POSITION].to_numpy(), "planned")
        for name, positions in frame_paths(mission, trajectory).items():
            log_path(recording, f"planned/{name}", positions, "frame")
        _log_margins(recording, times, predicate_traces(mission, trajectory))

    write_recording(path, mission.name, _layout(trajectory, PLAN_PANELS), log)


def export_flight(mission: Mission, plan: pd.DataFrame, flight: Flight, path: Path) -> None:
    """Write ``flight`` of ``mission`` (flown from the planned trajectory ``plan``) to the
    recording ``path``: the frames where they really were, the recoveries and mission
    re-plans appearing at their trigger time, the triggers as a log."""
    table = flight.table
    _check_three_d(mission, table)
    times = table["t"].to_numpy(dtype=float)

    def log(recording: rr.RecordingStream) -> None:
        tracks = flown_tracks(mission, table)
        log_frames(recording, tracks, times)
        _log_scene(recording, mission, table)
        log_path(recording, "nominal", plan[POSITION].to_numpy(), "nominal")
        log_path(recording, "flown", table[POSITION].to_numpy(), "flown")
        for name, positions in frame_paths(mission, table).items():
            log_path(recording, f"flown/{name}", positions, "frame")
        for track in tracks:
            if np.ptp(track.positions, axis=0).max() > 0.0:
                log_path(recording, f"worker/{track.name}", track.positions, "worker")
        _log_replans(recording, mission, flight)
        for column, name in (("rho_hat", "rho_hat: critical margin [m]"),
                             ("deviation", "deviation from the reference [m]")):
            log_series(recording, f"{entities.FLIGHT_SERIES}/{column}", times,
                       table[column].to_numpy(), name)
        margins = _flown_margins(mission, table)
        if margins is not None:
            _log_margins(recording, *margins)

    write_recording(path, mission.name, _layout(table, FLIGHT_PANELS), log)


def _layout(table: pd.DataFrame, panels: tuple[SeriesPanel, ...]) -> Layout:
    """The 3-D scene looking at the middle of the path of ``table`` (`EYE_DIRECTION`)."""
    positions = table[POSITION].to_numpy(dtype=float)
    lo, hi = positions.min(axis=0), positions.max(axis=0)
    target = (lo + hi) / 2
    distance = max(MIN_EYE_DISTANCE, EYE_DISTANCE * float(np.linalg.norm(hi - lo)))
    eye = target + distance * EYE_DIRECTION / np.linalg.norm(EYE_DIRECTION)
    return Layout(tuple(map(float, eye)), tuple(map(float, target)), panels)


def _check_three_d(mission: Mission, table: pd.DataFrame) -> None:
    missing = [c for c in ["t", *POSITION, *EULER] if c not in table.columns]
    if missing:
        raise ViewerError(f"{mission.name}: the 3-D viewer shows a vehicle's position and "
                          f"attitude; the trajectory has no {', '.join(missing)}")


def _log_scene(recording: rr.RecordingStream, mission: Mission, table: pd.DataFrame) -> None:
    """The regions, the vehicle's body and pose, and its rotor speeds over ``table``."""
    times = table["t"].to_numpy(dtype=float)
    log_regions(recording, mission)
    log_vehicle_body(recording, mission.compiled.vehicle)
    log_vehicle_pose(recording, times, table[POSITION].to_numpy(), table[EULER].to_numpy())
    rotors = sorted((c for c in table.columns if c.startswith("rotor_speed_")),
                    key=lambda c: int(c.rsplit("_", 1)[1]))
    for column in rotors:
        rotor = int(column.rsplit("_", 1)[1])
        log_series(recording, entities.rotor_speed(rotor), times, table[column].to_numpy(),
                   f"rotor {rotor} [Hz]")


def _log_margins(recording: rr.RecordingStream, times: np.ndarray,
                 traces: dict[str, np.ndarray]) -> None:
    for name, trace in traces.items():
        log_series(recording, entities.margin(name), times, trace, name)


def _log_replans(recording: rr.RecordingStream, mission: Mission, flight: Flight) -> None:
    """Each recovery and adopted mission re-plan (with the paths of the frames its region
    predicates read) as a path from its trigger's time on, and every trigger as a line of
    the event log."""
    rr = require_rerun()
    for index, recovery in flight.recoveries.items():
        log_path(recording, f"recovery/{index}", recovery.states[:, 0:3], "recovery",
                 at=flight.events[index].time)
    for index, replan in replanned_paths(mission, flight).items():
        at = flight.events[index].time
        log_path(recording, f"replan/{index}", replan.vehicle, "replan", at=at)
        for name, positions in replan.frames.items():
            log_path(recording, f"replan/{index}/{name}", positions, "replan", at=at)
    for event in flight.events:
        recording.set_time(TIMELINE, duration=float(event.time))
        recording.log(entities.EVENTS, rr.TextLog(event.describe().strip(),
                                                  level="WARN" if event.fallback else "INFO"))


def _flown_margins(mission: Mission, table: pd.DataFrame
                   ) -> tuple[np.ndarray, dict[str, np.ndarray]] | None:
    """The predicates' robustness on the flight sampled at the mission's grid, against
    where the frames really were at each sample; None for a flight that ended before
    the horizon (diverged): the predicates past its end are not defined."""
    numeric = table.drop(columns=[c for c in table.columns
                                  if not pd.api.types.is_numeric_dtype(table[c].dtype)])
    try:
        sampled, _ = on_mission_grid(numeric, mission, "the flight")
    except TrajectoryError:
        return None
    frames = {track.name: FramePose(track.positions, track.rotations, timed=True)
              for track in flown_tracks(mission, sampled)}
    return sampled["t"].to_numpy(dtype=float), predicate_traces(mission, sampled, frames)
