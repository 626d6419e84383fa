"""Frames, regions (boxes and polytopes, each checked to enclose a volume), frame
uncertainty and the start state, in SI."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.language import syntax as s
from stlmission.compiler.language.constants import Constants
from stlmission.compiler.language.errors import (
    DuplicateNameError,
    RegionError,
    SourceSpan,
    UnitMismatchError,
    unknown_name,
)
from stlmission.compiler.language.limits import MAX_COORDINATE, MIN_NORMAL_COMPONENT
from stlmission.compiler.language.units import (
    ANGLE,
    DIMENSIONLESS,
    LENGTH,
    UnitError,
    number_text,
    parse_unit,
)
from stlmission.compiler.semantics.geometry import deepest_margin


@dataclass
class Geometry:
    """Resolves the geometric declarations of a mission whose vehicle moves in
    ``dimension``-D space (2 or 3)."""

    constants: Constants
    frames: Mapping[str, s.FrameDecl]
    regions: Mapping[str, s.RegionDecl]
    dimension: int

    def frame(self, name: str) -> ir.Frame:
        declaration = self.frames[name]
        position = self.constants.vector(declaration.position, LENGTH,
                                         f"the origin of frame '{name}'")
        _within(position, declaration.position.span, f"the origin of frame '{name}'")
        rpy = (0.0, 0.0, 0.0)
        if declaration.rpy is not None:
            rpy = self.constants.vector(declaration.rpy, ANGLE,
                                        f"the roll, pitch, yaw of '{name}'")
        return ir.Frame(name, position, rpy)

    def region(self, name: str) -> ir.Region:
        declaration = self.regions[name]
        frame_ref = declaration.frame
        if frame_ref is not None and frame_ref.name not in self.frames:
            raise unknown_name(frame_ref.name, frame_ref.span, "frame", self.frames)
        shape = self._shape(declaration.shape, f"region '{name}'")
        if frame_ref is not None and self.dimension != 3:
            raise RegionError(frame_ref.span, "frames are for missions in 3-D space")
        return ir.Region(name, shape, frame_ref.name if frame_ref else None)

    def _shape(self, shape: s.Shape, what: str) -> ir.Box | ir.Polytope:
        match shape:
            case s.BoxAxes():
                return self._box_axes(shape, what)
            case s.BoxCorners(lo=lo, hi=hi):
                return self._box(shape.span, what, self._corner(lo, what), self._corner(hi, what))
            case s.BoxCenter(center=center, size=size):
                middle, extent = self._corner(center, what), self._corner(size, what)
                return self._box(
                    shape.span, what,
                    tuple(c - d / 2 for c, d in zip(middle, extent, strict=True)),
                    tuple(c + d / 2 for c, d in zip(middle, extent, strict=True)),
                )
        return self._polytope(shape, what)

    def _box_axes(self, shape: s.BoxAxes, what: str) -> ir.Box:
        axes = [(a, r) for a, r in zip("xyz", (shape.x, shape.y, shape.z), strict=True)
                if r is not None]
        if len(axes) != self.dimension:
            raise RegionError(
                shape.span, f"{what} has {len(axes)} axes but the vehicle moves in "
                f"{self.dimension}-D space"
            )
        bounds = []
        for axis, interval in axes:
            lo = self._box_bound(interval.lo, shape.unit, what)
            hi = self._box_bound(interval.hi, shape.unit, what)
            if lo >= hi:
                raise RegionError(
                    interval.span,
                    f"{what} is empty: its {axis} range [{number_text(lo)}, "
                    f"{number_text(hi)}] m has lower bound >= upper bound",
                )
            bounds.append((lo, hi))
        return ir.Box(tuple(b[0] for b in bounds), tuple(b[1] for b in bounds))

    def _corner(self, vector: s.VectorSyntax, what: str) -> tuple[float, ...]:
        values = self.constants.vector(vector, LENGTH, f"the corner of {what}", self.dimension)
        return _within(values, vector.span, what)

    @staticmethod
    def _box(span: SourceSpan, what: str, lo: tuple[float, ...], hi: tuple[float, ...]
             ) -> ir.Box:
        for axis, a, b in zip("xyz", lo, hi, strict=True):
            if a >= b:
                raise RegionError(span, f"{what} is empty: along {axis} it has no positive extent")
        # a center and size each within the limit may still reach beyond it
        return ir.Box(_within(lo, span, what), _within(hi, span, what))

    def _polytope(self, shape: s.PolytopeSyntax, what: str) -> ir.Polytope:
        normals, offsets = [], []
        for halfspace in shape.halfspaces:
            normal = np.array(self.constants.vector(
                halfspace.normal, DIMENSIONLESS, f"a face normal of {what}", self.dimension))
            length = math.hypot(*normal)  # inf rather than a warning on overflow
            if abs(length - 1.0) <= 4e-16:
                length = 1.0  # already unit (as unparse prints it): dividing would move it
            if not np.isfinite(length):
                raise RegionError(halfspace.normal.span, f"a face normal of {what} is too long")
            if length == 0:
                raise RegionError(halfspace.normal.span, f"a face normal of {what} is zero")
            offset = self.constants.quantity(halfspace.offset, LENGTH,
                                             f"a face offset of {what}")
            _within((offset / length,), halfspace.offset.span, what)
            unit = normal / length
            if any(0 < abs(v) < MIN_NORMAL_COMPONENT for v in unit):
                # a solver would drop such a coefficient (or refuse it)
                raise RegionError(
                    halfspace.normal.span,
                    f"a face normal of {what} mixes components too different in size (a "
                    f"ratio beyond {number_text(1 / MIN_NORMAL_COMPONENT)})",
                )
            normals.append(tuple(float(v) for v in unit))
            offsets.append(offset / length)
        # A polytope must have an interior: a positive inscribed margin.
        if deepest_margin(np.array(normals), np.array(offsets)) <= 1e-9:
            raise RegionError(shape.span, f"{what} is empty: its faces enclose no volume")
        return ir.Polytope(tuple(normals), tuple(offsets))

    def _box_bound(self, node: s.Node, unit: str | None, what: str) -> float:
        return _within((self._box_bound_si(node, unit, what),), node.span, what)[0]

    def _box_bound_si(self, node: s.Node, unit: str | None, what: str) -> float:
        value = self.constants.number(node)
        if unit is not None:
            try:
                dimension, factor = parse_unit(unit)
            except UnitError as error:
                raise UnitMismatchError(node.span, str(error)) from None
            if dimension != LENGTH:
                raise UnitMismatchError(node.span, f"{what} must be in a length unit")
            if value.dimension == DIMENSIONLESS:
                return value.value * factor
        return self.constants.quantity(node, LENGTH, f"the bounds of {what}")

    # -- uncertainty and start -------------------------------------------------------------
    def uncertainties(self, declarations: list[s.UncertaintyDecl]
                      ) -> tuple[ir.FrameUncertainty, ...]:
        """The pose uncertainty of each frame that has one; an unstated mean is the
        frame's nominal pose."""
        found: dict[str, dict[str, tuple[float, ...]]] = {}
        seen: dict[tuple[str, str], s.UncertaintyDecl] = {}
        for declaration in declarations:
            frame, part = declaration.frame, declaration.part
            if frame not in self.frames:
                raise unknown_name(frame, declaration.name_span, "frame", self.frames)
            if (frame, part) in seen:
                first = seen[(frame, part)].span
                raise DuplicateNameError(
                    declaration.span,
                    f"the {part} uncertainty of '{frame}' is already declared at "
                    f"{first.line}:{first.column}",
                )
            seen[(frame, part)] = declaration
            base = LENGTH if part == "position" else ANGLE
            nominal = self.frame(frame)
            entry = found.setdefault(frame, {
                "position_mean": nominal.position, "rpy_mean": nominal.rpy,
            })
            if declaration.mean is not None:
                entry[f"{part}_mean"] = self.constants.vector(
                    declaration.mean, base, f"the {part} mean of '{frame}'")
            values = self.constants.vector(declaration.variance, base**2,
                                           f"the {part} variance of '{frame}'")
            if any(v < 0 for v in values):
                raise UnitMismatchError(declaration.variance.span,
                                        "a variance cannot be negative")
            entry[f"{part}_variance"] = values
        return tuple(ir.FrameUncertainty(frame, **entry) for frame, entry in found.items())

    def start(self, declaration: s.StartDecl | None) -> ir.StartState | None:
        if declaration is None:
            return None
        position = self.constants.vector(declaration.position, LENGTH, "the start position",
                                         self.dimension)
        _within(position, declaration.position.span, "the start position")
        rpy = (0.0, 0.0, 0.0)
        if declaration.rpy is not None:
            rpy = self.constants.vector(declaration.rpy, ANGLE, "the start roll, pitch, yaw")
        return ir.StartState(position, rpy)


def _within(values: tuple[float, ...], span: SourceSpan, what: str) -> tuple[float, ...]:
    """``values`` [m], else an error if one lies beyond `limits.MAX_COORDINATE` (a
    workspace larger than that is a typo, and the planner's solvers cannot use it)."""
    for value in values:
        if not abs(value) <= MAX_COORDINATE:
            raise RegionError(
                span, f"{what} reaches {number_text(value)} m; coordinates are limited to "
                f"{number_text(MAX_COORDINATE)} m",
            )
    return values
