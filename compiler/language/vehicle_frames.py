"""The frames of the mission's vehicle as the language names them (``tool.position``,
``tool.velocity``): which exist, and the typed signal a name and attribute give."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from stlmission.compiler import ir
from stlmission.compiler.language.errors import (
    SourceSpan,
    UnknownNameError,
    suggest,
)
from stlmission.compiler.language.syntax import Name
from stlmission.compiler.language.units import LENGTH, VELOCITY, Dimension

if TYPE_CHECKING:
    from stlmission.compiler.language.expressions import Typed

# the signals a frame of the vehicle has, with their dimension (each a 3-vector, world axes)
FRAME_SIGNALS: dict[str, Dimension] = {"position": LENGTH, "velocity": VELOCITY}


@dataclass(frozen=True, slots=True)
class VehicleFrames:
    """The frames of the mission's vehicle (none without a `vehicle` line, or for a vehicle
    that declares none); ``vehicle`` is the vehicle's name, None without one."""

    vehicle: str | None = None
    points: Mapping[str, ir.BodyPoint] = field(default_factory=lambda: MappingProxyType({}))
    mission_frames: frozenset[str] = frozenset()  # `frame` declarations, for a hint

    @staticmethod
    def of(vehicle: Any, mission_frames: frozenset[str] = frozenset()) -> VehicleFrames:
        """The frames of a loaded vehicle (its ``frames``: name -> a frame with an
        ``offset`` [m] from the CoM in body axes; kinematic vehicles have none)."""
        if vehicle is None:
            return VehicleFrames(mission_frames=mission_frames)
        frames = getattr(vehicle, "frames", None) or {}
        points = {name: ir.BodyPoint(name, tuple(float(c) for c in frame.offset))
                  for name, frame in frames.items()}
        return VehicleFrames(vehicle.name, MappingProxyType(points), mission_frames)

    def signal(self, frame: Name, attribute: str, span: SourceSpan) -> Typed:
        """The signal ``frame.attribute`` (a 3-vector in world axes); an `UnknownNameError`
        at the frame's name when the vehicle has no such frame, at the whole attribute
        when the frame has no such signal."""
        from stlmission.compiler.language.expressions import Typed

        point = self.points.get(frame.name)
        if point is None:
            raise self._no_frame(frame)
        if attribute not in FRAME_SIGNALS:
            raise UnknownNameError(
                span, f"a frame of the vehicle has the signals `.position` and `.velocity`, "
                f"not `.{attribute}`", suggest(attribute, FRAME_SIGNALS))
        return Typed(ir.SignalRef(attribute, frame=point), FRAME_SIGNALS[attribute], 3)

    def _no_frame(self, frame: Name) -> UnknownNameError:
        name = frame.name
        if name in self.mission_frames:
            hint = f"'{name}' is a frame of the mission: its regions move with it"
        else:
            hint = suggest(name, self.points)
        if self.vehicle is None:
            return UnknownNameError(
                frame.span, f"'{name}' is no frame of a vehicle: the mission names no vehicle "
                "(a `vehicle` line)", hint)
        if not self.points:
            return UnknownNameError(
                frame.span, f"the vehicle '{self.vehicle}' has no frame '{name}'; it declares "
                "no frames (`[[frame]]` tables in its vehicle file)", hint)
        return UnknownNameError(
            frame.span, f"the vehicle '{self.vehicle}' has no frame '{name}'; its frames "
            f"are: {', '.join(self.points)}", hint)
