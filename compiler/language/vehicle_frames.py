"""The frames and joints of the mission's vehicle as the language names them
(``tool.position``, ``tool.velocity``; an articulated vehicle's ``joint.NAME``,
``joint.NAME.rate``, ``joint.NAME.torque``): which exist, and the typed signal a name and
attribute give."""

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
from stlmission.compiler.language.syntax import Attribute, Name
from stlmission.compiler.language.units import (
    ANGLE,
    ANGULAR_VELOCITY,
    LENGTH,
    TORQUE,
    VELOCITY,
    Dimension,
)

if TYPE_CHECKING:
    from stlmission.compiler.language.expressions import Typed

# the signals a frame of the vehicle has, with their dimension (each a 3-vector, world axes)
FRAME_SIGNALS: dict[str, Dimension] = {"position": LENGTH, "velocity": VELOCITY}
# an articulated vehicle's joint signals by attribute ("" for the angle), each a scalar
JOINT_SIGNALS: dict[str, Dimension] = {"": ANGLE, "rate": ANGULAR_VELOCITY, "torque": TORQUE}
JOINT_NAMESPACE = "joint"


@dataclass(frozen=True, slots=True)
class VehicleFrames:
    """The frames of the mission's vehicle (none without a `vehicle` line, or for a vehicle
    that declares none); ``vehicle`` is the vehicle's name, None without one."""

    vehicle: str | None = None
    points: Mapping[str, ir.BodyPoint | ir.ArmPoint] = field(
        default_factory=lambda: MappingProxyType({}))
    mission_frames: frozenset[str] = frozenset()  # `frame` declarations, for a hint
    joints: tuple[str, ...] = ()  # an articulated vehicle's, in state order

    @staticmethod
    def of(vehicle: Any, mission_frames: frozenset[str] = frozenset()) -> VehicleFrames:
        """The frames of a loaded vehicle (its ``frames``: name -> a frame with an
        ``offset`` [m] from the CoM in body axes; kinematic vehicles have none) and an
        articulated vehicle's ``arm_frames`` and ``joints``."""
        if vehicle is None:
            return VehicleFrames(mission_frames=mission_frames)
        frames = getattr(vehicle, "frames", None) or {}
        points: dict[str, ir.BodyPoint | ir.ArmPoint] = {
            name: ir.BodyPoint(name, tuple(float(c) for c in frame.offset))  # type: ignore[misc]
            for name, frame in frames.items()}
        points.update({point.name: point for point in getattr(vehicle, "arm_frames", ())})
        joints = tuple(joint.name for joint in getattr(vehicle, "joints", ()))
        return VehicleFrames(vehicle.name, MappingProxyType(points), mission_frames, joints)

    def names_a_joint(self, node: Any) -> bool:
        """Whether ``node`` (an attribute's base) is the joint namespace ``joint`` or a
        joint in it (``joint.NAME``)."""
        if isinstance(node, Name):
            return node.name == JOINT_NAMESPACE
        return (isinstance(node, Attribute) and isinstance(node.base, Name)
                and node.base.name == JOINT_NAMESPACE)

    def joint_signal(self, node: Attribute) -> Typed:
        """``joint.NAME`` [rad], ``joint.NAME.rate`` [rad/s] or ``joint.NAME.torque``
        [N m], a scalar; an `UnknownNameError` at the joint's name for a joint the vehicle
        lacks, at the attribute for another attribute."""
        from stlmission.compiler.language.expressions import Typed

        if isinstance(node.base, Name):
            joint, attribute = node, ""
        else:
            assert isinstance(node.base, Attribute)  # `names_a_joint` said so
            joint, attribute = node.base, node.attribute
        name = joint.attribute
        if name not in self.joints:
            span = joint.span  # the caret under the joint's name, after `joint.`
            at = SourceSpan(span.file, span.end_line, span.end_column - len(name),
                            span.end_line, span.end_column)
            raise UnknownNameError(at, self._no_joint(name), suggest(name, self.joints))
        if attribute not in JOINT_SIGNALS:
            raise UnknownNameError(
                node.span, f"a joint has the signals `joint.{name}` (angle), "
                f"`joint.{name}.rate` and `joint.{name}.torque`, not `.{attribute}`",
                suggest(attribute, [key for key in JOINT_SIGNALS if key]))
        signal = f"{JOINT_NAMESPACE}.{name}" + (f".{attribute}" if attribute else "")
        return Typed(ir.SignalRef(signal), JOINT_SIGNALS[attribute], 1)

    def _no_joint(self, name: str) -> str:
        if self.vehicle is None:
            return (f"'joint.{name}' needs a vehicle with joints: the mission names no "
                    "vehicle (a `vehicle` line)")
        if not self.joints:
            return (f"the vehicle '{self.vehicle}' has no joint '{name}'; it has no moving "
                    "joints (an arm in its URDF, not locked)")
        return (f"the vehicle '{self.vehicle}' has no joint '{name}'; its joints are: "
                f"{', '.join(self.joints)}")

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
