"""Body frames of a vehicle: named points (and axes) fixed to the rigid body, e.g. a tool tip.

A body frame is given relative to the vehicle's body frame, whose origin is the centre of
mass (CoM) and whose axes are the body axes (x forward, y left, z up), so a frame's world
position is ``p + R(eta) offset`` with ``p`` the CoM position (`kinematics`). TOML
vehicles declare them as ``[[frame]]`` tables; URDF vehicles get one per link or frame of
the model that is neither the base nor a rotor (`urdf`).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass

import numpy as np

__all__ = ["RESERVED_FRAME_NAMES", "BodyFrame", "BodyFrames"]

Vector3 = tuple[float, float, float]
Matrix3 = tuple[Vector3, Vector3, Vector3]

# A frame's name becomes a signal prefix (``tool.position``), so it must not read as one
# of the vehicle's own signals, the body itself or the joint namespace of articulated
# vehicles.
RESERVED_FRAME_NAMES = frozenset({
    "position", "velocity", "speed", "horizontal_speed", "euler", "roll", "pitch", "yaw",
    "angular_velocity", "course", "rotor_force", "rotor_speed", "acceleration", "heading",
    "turn_rate", "body", "base", "joint", "rotor",
})


@dataclass(frozen=True, slots=True)
class BodyFrame:
    """A frame fixed to the vehicle's rigid body.

    Attributes:
        name: The frame's name (an identifier, e.g. ``tool``).
        offset: The frame's origin in the body frame, relative to the CoM [m].
        rotation: The frame's axes in body axes (columns: its x, y, z axes), a rotation
            matrix; None when the frame has the body's axes.
    """

    name: str
    offset: Vector3
    rotation: Matrix3 | None = None

    @property
    def offset_vector(self) -> np.ndarray:
        """The offset [m] as an array of shape (3,)."""
        return np.array(self.offset, dtype=float)

    @property
    def rotation_matrix(self) -> np.ndarray:
        """The frame's axes in body axes, a 3x3 array (the identity when ``rotation`` is None)."""
        return np.eye(3) if self.rotation is None else np.array(self.rotation, dtype=float)


class BodyFrames(Mapping[str, BodyFrame]):
    """A vehicle's body frames by name, in declaration order; immutable and hashable (a
    `Vehicle` is a cache key)."""

    __slots__ = ("_frames",)

    def __init__(self, frames: Iterable[BodyFrame] = ()) -> None:
        table: dict[str, BodyFrame] = {}
        for frame in frames:
            if frame.name in table:
                raise ValueError(f"frame {frame.name!r} is declared twice")
            table[frame.name] = frame
        self._frames = table

    def __getitem__(self, name: str) -> BodyFrame:
        return self._frames[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._frames)

    def __len__(self) -> int:
        return len(self._frames)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Mapping):
            return NotImplemented
        return dict(self.items()) == dict(other.items())

    def __hash__(self) -> int:
        return hash(tuple(self._frames.values()))

    def __repr__(self) -> str:
        return f"BodyFrames({list(self._frames.values())!r})"
