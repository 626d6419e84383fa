"""Vehicle files (TOML): read once per file, whatever the vehicle's kind."""

from __future__ import annotations

import tomllib
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

from stlmission.compiler.semantics.signals import PLANNED_KINDS
from stlmission.compiler.vehicles.multirotor import Vehicle, vehicle_from_table

if TYPE_CHECKING:
    from stlmission.compiler.vehicles.kinematic import KinematicVehicle



def load_vehicle_file(path: str | Path) -> Vehicle | KinematicVehicle:
    """The vehicle a file describes: a `Vehicle` (multirotor) or, for the kinds of
    `signals.PLANNED_KINDS`, a `KinematicVehicle`. Raises OSError when the file cannot be
    read, `tomllib.TOMLDecodeError` for invalid TOML and `VehicleError` for invalid content;
    the same file is read once per process (keyed by its resolved path)."""
    return _load(str(Path(path).resolve()))


@lru_cache(maxsize=32)
def _load(path: str) -> Vehicle | KinematicVehicle:
    with open(path, "rb") as handle:
        table = tomllib.load(handle)
    if table.get("kind") in PLANNED_KINDS:
        # CasADi loads with the kinematic models only: a multirotor mission's `check` skips it
        from stlmission.compiler.vehicles.kinematic import kinematic_from_table

        return kinematic_from_table(table, path)
    return vehicle_from_table(table, path)
