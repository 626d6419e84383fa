"""The flight envelope: where a simulated state is still physically meaningful.

A flight whose state leaves it (a non-finite number, a position far outside the mission's
regions and plan, a speed, rate or tilt no multirotor flies, rotor forces beyond the
vehicle's bounds) ends as *diverged* (``docs/runtime.md``, "Divergence").
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.compiler.vehicles.multirotor import Vehicle

__all__ = ["Envelope", "EnvelopeConfig"]

_PARTS = ("position", "attitude", "velocity", "body rate", "rotor forces")


@dataclass(frozen=True)
class EnvelopeConfig:
    """``[envelope]`` of the runtime config: margin [m] around the mission's regions and
    plan, speed [m/s], body rate [rad/s] and tilt [rad] limits."""

    margin: float
    speed: float
    rate: float
    tilt: float


@dataclass(frozen=True)
class Envelope:
    """An axis-aligned box [m] (world) and the speed, rate, tilt and rotor-force limits."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    speed: float
    rate: float
    tilt: float
    force_min: float
    force_max: float

    @classmethod
    def around(cls, mission: CompiledMission, positions: np.ndarray, vehicle: Vehicle,
               config: EnvelopeConfig) -> Envelope:
        """The box around the plan's ``positions`` (T, 3) [m] and the corners of the
        mission's box regions at their nominal poses, grown by ``config.margin``."""
        points = [np.asarray(positions, dtype=float)[:, 0:3]]
        for region in mission.regions.values():
            corners = _corners(region, mission.poses)
            if corners is not None:
                points.append(corners)
        cloud = np.vstack(points)
        finite = cloud[np.all(np.isfinite(cloud), axis=1)]
        lo = finite.min(axis=0) - config.margin
        hi = finite.max(axis=0) + config.margin
        return cls(tuple(float(v) for v in lo), tuple(float(v) for v in hi),  # type: ignore[arg-type]
                   config.speed, config.rate, config.tilt, vehicle.force_min,
                   vehicle.force_max)

    def violation(self, x: np.ndarray) -> str | None:
        """Why the paper state ``x = (p, eta, v, omega, xi)`` is outside, or None."""
        if not np.isfinite(x).all():
            name, part = next((n, part) for n, part in zip(
                _PARTS, np.split(x, [3, 6, 9, 12]), strict=True)
                if not np.all(np.isfinite(part)))
            values = ", ".join(f"{v:.3g}" for v in part)
            return f"the state is no longer finite (the {name} is ({values}))"
        p = x[0:3]
        if not all(lo <= v <= hi for v, lo, hi in zip(p, self.lo, self.hi, strict=True)):
            return (f"the position ({p[0]:.3g}, {p[1]:.3g}, {p[2]:.3g}) m left the envelope "
                    f"{_box(self.lo, self.hi)} around the mission's regions and plan")
        speed = math.hypot(*x[6:9])
        if speed > self.speed:
            return f"the speed {speed:.3g} m/s exceeds the envelope's {self.speed:g} m/s"
        rate = math.hypot(*x[9:12])
        if rate > self.rate:
            return f"the body rate {rate:.3g} rad/s exceeds the envelope's {self.rate:g} rad/s"
        tilt = math.acos(max(-1.0, min(1.0, math.cos(x[3]) * math.cos(x[4]))))
        if tilt > self.tilt:
            return (f"the tilt {math.degrees(tilt):.0f} deg exceeds the envelope's "
                    f"{math.degrees(self.tilt):.0f} deg")
        xi = x[12:]
        slack = 1e-6 * max(1.0, abs(self.force_max))
        if xi.min() < self.force_min - slack or xi.max() > self.force_max + slack:
            return (f"a rotor force left the vehicle's bounds [{self.force_min:g}, "
                    f"{self.force_max:g}] N (got {xi.min():.3g}..{xi.max():.3g} N)")
        return None


def _corners(region: ir.Region, poses: Mapping[str, FramePose]) -> np.ndarray | None:
    """The 8 world corners [m] of a 3-D box region at its frame's pose (None otherwise)."""
    shape = region.shape
    if not isinstance(shape, ir.Box) or len(shape.lo) != 3:
        return None
    grid = np.array([[(shape.lo, shape.hi)[i >> k & 1][k] for k in range(3)]
                     for i in range(8)], dtype=float)
    if region.frame is None:
        return grid
    pose = poses[region.frame]
    rotation = np.asarray(pose.rotation, dtype=float)
    position = np.asarray(pose.position, dtype=float)
    if rotation.shape != (3, 3) or position.shape != (3,):
        return None
    return grid @ rotation.T + position


def _box(lo: tuple[float, ...], hi: tuple[float, ...]) -> str:
    return " ".join(f"{axis} [{a:.3g}, {b:.3g}]" for axis, a, b in zip("xyz", lo, hi,
                                                                        strict=True)) + " m"
