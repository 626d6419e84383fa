"""Where the frames a mission's formula reads go (``tool.position``: a point on the body or
on an arm), for the figures: a region predicate of a frame (``tool.position in
handover``) is met by that frame's path, not by the vehicle's."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from stlmission.compiler import ir
from stlmission.compiler.semantics.expressions import NUMPY
from stlmission.compiler.semantics.frame_signals import frame_signal
from stlmission.compiler.semantics.signals import POSITION_COLUMNS
from stlmission.compiler.semantics.trajectory import mission_signal_table
from stlmission.compiler.walk import predicates

if TYPE_CHECKING:
    from stlmission.mission import Mission
    from stlmission.runtime.simulate import Flight

__all__ = ["ReplannedPaths", "frame_paths", "region_signal", "replanned_paths"]


@dataclass(frozen=True)
class ReplannedPaths:
    """An adopted mission re-plan from its junction on: the vehicle's positions [m]
    (L, 3) and those of the frames the formula's region predicates read (`frame_paths`)."""

    vehicle: np.ndarray
    frames: dict[str, np.ndarray]


def frame_paths(mission: Mission, trajectory: pd.DataFrame) -> dict[str, np.ndarray]:
    """Frame name -> its world positions [m] (L, 3) along ``trajectory`` (a trajectory or
    flight table), for every frame whose ``position`` the mission's formulas read."""
    refs = {ref.frame.name: replace(ref, component=None) for ref in _position_refs(mission)}
    if not refs:
        return {}
    table, _ = mission_signal_table(mission.compiled, trajectory)
    return {name: np.asarray(frame_signal(NUMPY, table, ref), dtype=float)[:, 0].T
            for name, ref in sorted(refs.items())}


def replanned_paths(mission: Mission, flight: Flight) -> dict[int, ReplannedPaths]:
    """Event index -> the paths of that event's adopted mission re-plan (its table in
    ``flight.mission_plans``) from the event's junction (``t_start``) on."""
    paths = {}
    for index, plan in flight.mission_plans.items():
        later = plan["t"].to_numpy(dtype=float) >= flight.events[index].t_start - 1e-9
        paths[index] = ReplannedPaths(
            plan.loc[later, list(POSITION_COLUMNS)].to_numpy(dtype=float),
            {name: positions[later] for name, positions in frame_paths(mission, plan).items()})
    return paths


def region_signal(mission: Mission, region: str) -> ir.SignalRef:
    """The position signal the mission's first predicate on ``region`` reads (a frame's
    ``tool.position``, or the vehicle's ``position`` when none names a frame)."""
    for name, ref in _region_refs(mission):
        if name == region:
            return ref
    return ir.SignalRef("position")


def _position_refs(mission: Mission) -> list[ir.SignalRef]:
    """The frames' position signals of the mission's region predicates."""
    return [ref for _, ref in _region_refs(mission)
            if ref.frame is not None and ref.name == "position"]


def _region_refs(mission: Mission) -> list[tuple[str, ir.SignalRef]]:
    """(region, signal) of every region predicate of the formula on a plain signal."""
    regions = (p for p in predicates(mission.compiled.formula) if isinstance(p, ir.InRegion))
    return [(p.region, p.expr) for p in regions if isinstance(p.expr, ir.SignalRef)]
