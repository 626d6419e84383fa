"""The compiled mission: what every backend takes (evaluators, planner, runtime, risk)."""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING

from stlmission.compiler import ir
from stlmission.compiler.language.unparse import unparse
from stlmission.compiler.normalize import normalize
from stlmission.compiler.semantics.geometry import FramePose, frame_pose

if TYPE_CHECKING:
    from stlmission.compiler.vehicles.kinematic import KinematicVehicle
    from stlmission.compiler.vehicles.multirotor import Vehicle


@dataclass(frozen=True, eq=False)
class CompiledMission:
    """A checked mission, normalised and with its vehicle loaded (once).

    ``source`` is the mission as written (params substituted, `when` blocks chosen);
    ``formula`` and ``critical`` are in negation normal form with intervals in steps.
    Lengths in m, angles in rad, times in s.
    """

    source: ir.Mission
    formula: ir.Formula
    critical: ir.Formula | None
    regions: Mapping[str, ir.Region]
    frames: Mapping[str, ir.Frame]
    poses: Mapping[str, FramePose]  # nominal pose of each frame
    vehicle: Vehicle | KinematicVehicle | None
    text: str = field(repr=False)  # canonical mission text (`unparse`)
    content_hash: str = ""  # sha256 of ``text`` and the vehicle: equal for equal missions

    # -- what the source says ---------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.source.name

    @property
    def path(self) -> Path:
        return Path(self.source.source)

    @property
    def step(self) -> float:
        """Ts [s]."""
        return self.source.step

    @property
    def horizon(self) -> float:
        """[s]"""
        return self.source.horizon

    @property
    def steps(self) -> int:
        """N: the trajectory has samples k = 0..N."""
        return self.source.steps

    @property
    def start(self) -> ir.StartState | None:
        return self.source.start

    @property
    def plan(self) -> ir.PlanSpec:
        return self.source.plan

    @property
    def uncertainties(self) -> tuple[ir.FrameUncertainty, ...]:
        return self.source.uncertainties

    @property
    def definitions(self) -> tuple[ir.Definition, ...]:
        return self.source.definitions

    @property
    def params(self) -> dict[str, float | str]:
        return {p.name: p.value for p in self.source.params}

    @property
    def extend_hold(self) -> bool:
        return self.source.extend_hold

    # -- what the vehicle says ------------------------------------------------------------
    @property
    def vehicle_path(self) -> Path | None:
        if self.source.vehicle is None:
            return None
        return (self.path.parent / self.source.vehicle).resolve()

    @property
    def vehicle_kind(self) -> str:
        return self.source.vehicle_kind

    @property
    def rotor_count(self) -> int:
        return self.source.rotor_count

    @property
    def dimension(self) -> int:
        """Of the space the vehicle moves in: 2 (planar) or 3."""
        return self.source.dimension

    @property
    def force_coefficient(self) -> float | None:
        """c_f of a multirotor [N/Hz^2], for rotor speeds from rotor forces."""
        return getattr(self.vehicle, "c_f", None)

    def frame_poses(self, overrides: Mapping[str, FramePose] | None = None
                    ) -> dict[str, FramePose]:
        """The nominal frame poses, with ``overrides`` (e.g. a batch of sampled poses);
        KeyError naming the mission's frames for an override of no frame of it (a
        misspelt name would otherwise leave the nominal pose in force, unnoticed)."""
        for name in overrides or {}:
            if name not in self.frames:
                known = ", ".join(self.frames) or "none"
                raise KeyError(f"the mission has no frame '{name}' (its frames: {known})")
        return {**self.poses, **(overrides or {})}

    def with_poses(self, overrides: Mapping[str, FramePose] | None) -> CompiledMission:
        """This mission with other nominal frame poses (a worker who moved): the MILP, the
        discrete choices and the verification then use them. KeyError for an unknown frame."""
        if not overrides:
            return self
        return replace(self, poses=MappingProxyType(self.frame_poses(overrides)))


def compile_mission(source: ir.Mission, vehicle: Vehicle | KinematicVehicle | None
                    ) -> CompiledMission:
    """Normalise a checked mission and index its regions and frames by name."""
    text = unparse(source)
    return CompiledMission(
        source=source,
        formula=normalize(source.spec, source.step),
        critical=normalize(source.critical, source.step) if source.critical else None,
        regions=MappingProxyType({r.name: r for r in source.regions}),
        frames=MappingProxyType({f.name: f for f in source.frames}),
        poses=MappingProxyType({f.name: frame_pose(f) for f in source.frames}),
        vehicle=vehicle,
        text=text,
        content_hash=hashlib.sha256(
            f"{text}\n{vehicle_fingerprint(vehicle)}".encode()).hexdigest()[:16],
    )


# where a vehicle file lives is not what the vehicle is
_LOCATION_FIELDS = ("source", "urdf")


def vehicle_fingerprint(vehicle: Vehicle | KinematicVehicle | None) -> str:
    """The vehicle's physical description as text (its fields but the file paths): a
    mission hash that includes it changes when the vehicle file (or its URDF) is edited, so
    a cached plan or a finished sweep cell made for the old vehicle is not reused."""
    if vehicle is None:
        return ""
    return repr({f.name: getattr(vehicle, f.name) for f in fields(vehicle)
                 if f.name not in _LOCATION_FIELDS})
