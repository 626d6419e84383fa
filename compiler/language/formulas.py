"""Formulas: named definitions, predicates (comparisons and memberships), temporal
operators with their intervals on the sample grid, and the horizon check."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

from stlmission.compiler import ir
from stlmission.compiler.language import syntax as s
from stlmission.compiler.language.constants import Constants
from stlmission.compiler.language.errors import (
    HorizonError,
    IntervalError,
    MissionError,
    NumberError,
    SourceSpan,
    TypeMismatchError,
    UnitMismatchError,
    unknown_name,
)
from stlmission.compiler.language.expressions import (
    Expressions,
    Typed,
    constant_value,
    give_zero,
)
from stlmission.compiler.language.limits import MAX_SAMPLES, MIN_SCALE
from stlmission.compiler.language.units import (
    DIMENSIONLESS,
    LENGTH,
    TIME,
    Dimension,
    display_quantity,
    example_unit,
    number_text,
)
from stlmission.compiler.language.vehicle_frames import VehicleFrames
from stlmission.compiler.semantics.signals import SignalKind
from stlmission.compiler.walk import formula_horizon

GRID_TOLERANCE = 1e-9  # relative: how far off a multiple of the step still counts as on it


def check_grid(value: float, step: float, span: SourceSpan, what: str) -> None:
    """An error unless ``value`` [s] is a whole number of ``step`` [s]."""
    steps = value / step
    if abs(steps - round(steps)) > GRID_TOLERANCE * max(1.0, abs(steps)):
        below = math.floor(steps) * step
        above = math.ceil(steps) * step
        raise IntervalError(
            span,
            f"{what} ({number_text(value)} s) is not on the {number_text(step)} s "
            f"sample grid; the nearest valid values are {number_text(round(below, 9))} s "
            f"and {number_text(round(above, 9))} s",
        )


def check_samples(duration: float, step: float, span: SourceSpan,
                  what: str = "the horizon") -> None:
    """An error if ``duration`` [s] spans more than `limits.MAX_SAMPLES` samples of
    ``step`` [s]."""
    samples = duration / step + 1
    if samples > MAX_SAMPLES:
        count = f"{samples:.0f}" if samples < 1e15 else number_text(samples)
        raise NumberError(
            span,
            f"{what} ({number_text(duration)} s) at a step of {number_text(step)} s spans "
            f"{count} samples; the limit is {MAX_SAMPLES}",
        )


@dataclass
class Formulas:
    """Resolves formulas and the definitions they name, on a ``step`` [s] grid, for a
    vehicle moving in ``dimension``-D space."""

    constants: Constants
    defs: Mapping[str, s.DefDecl]
    regions: Mapping[str, s.RegionDecl]
    signals: Mapping[str, SignalKind]
    step: float
    dimension: int = 3
    rotor_count: int = 0
    vehicle_frames: VehicleFrames = field(default_factory=VehicleFrames)
    values: dict[str, ir.Formula | Typed] = field(default_factory=dict)
    expressions: Expressions = field(init=False)

    def __post_init__(self) -> None:
        self.expressions = Expressions(self.constants, self.signals, self.defs, self.regions,
                                       self.rotor_count, self.definition,
                                       self.vehicle_frames)

    # -- definitions ------------------------------------------------------------------
    def definition(self, name: str) -> ir.Formula | Typed:
        """The value of ``name := ...``: a formula (a predicate takes the name) or a
        typed number."""
        if name in self.values:
            return self.values[name]
        declaration = self.defs[name]
        in_progress = self.constants.in_progress
        if name in in_progress:
            raise TypeMismatchError(
                declaration.name_span, f"'{name}' is defined in terms of itself"
            )
        in_progress.add(name)
        try:
            value = self._resolve(declaration.value)
        finally:
            in_progress.discard(name)
        if isinstance(value, ir.PREDICATE_TYPES):
            value = replace(value, name=name)
        self.values[name] = value
        return value

    def top_formula(self, name: str, everywhere: SourceSpan, required: bool,
                    errors: list[MissionError]) -> ir.Formula | None:
        """The formula ``spec`` or ``critical`` (already resolved as a definition)."""
        if name not in self.defs:
            if required:
                errors.append(MissionError(
                    everywhere, "the mission has no formula: add `spec := ...`"
                ))
            return None
        value = self.values.get(name)
        if value is None:
            return None
        if isinstance(value, Typed):
            errors.append(TypeMismatchError(
                self.defs[name].value.span, f"`{name}` must be a formula, not a number"
            ))
            return None
        return value

    def check_horizon(self, spec: ir.Formula, horizon: float) -> MissionError | None:
        """An error if ``spec`` looks further ahead than ``horizon`` [s]."""
        needed = formula_horizon(spec, self.step)
        steps = round(horizon / self.step)
        if needed <= steps:
            return None
        return HorizonError(
            self.defs["spec"].name_span,
            f"the formula looks {number_text(round(needed * self.step, 9))} s ahead "
            f"({needed} steps) but the horizon is {number_text(horizon)} s "
            f"({steps} steps); shorten its intervals or add `extend hold`",
        )

    # -- formulas ---------------------------------------------------------------------
    def formula(self, node: s.Node) -> ir.Formula:
        value = self._resolve(node)
        if isinstance(value, Typed):
            raise TypeMismatchError(
                node.span, "expected a formula (a comparison or membership), found a number"
            )
        return value

    def _resolve(self, node: s.Node) -> ir.Formula | Typed:
        match node:
            case s.Bool(value=value):
                return ir.TrueF() if value else ir.FalseF()
            case s.BinaryOp(op="->"):
                return ir.Implies(self.formula(node.lhs), self.formula(node.rhs))
            case s.Connective(op=op, args=args):
                cls = ir.And if op == "and" else ir.Or
                return cls(tuple(a for arg in args for a in _operands(cls, self.formula(arg))))
            case s.UnaryOp(op="not", arg=arg):
                return ir.Not(self.formula(arg))
            case s.Temporal():
                return self._temporal(node)
            case s.Comparison():
                return self._comparison(node)
            case s.Membership():
                return self._membership(node)
            case s.Name(name=name) if name in self.defs:
                return self.definition(name)
        return self.expressions.expr(node)

    def _temporal(self, node: s.Temporal) -> ir.Formula:
        args = tuple(self.formula(a) for a in node.args)
        if node.op == "next":
            return ir.Next(args[0])
        interval = self._interval(node.interval, node.op)
        if node.op == "always":
            return ir.Always(interval, args[0])
        if node.op == "eventually":
            return ir.Eventually(interval, args[0])
        if node.op == "until":
            return ir.Until(interval, args[0], args[1])
        return ir.Release(interval, args[0], args[1])

    def _interval(self, node: s.RangeSyntax, op: str) -> ir.TimeInterval:
        quantity = self.constants.quantity
        lo = quantity(node.lo, TIME, f"the lower bound of the `{op}` interval")
        hi = quantity(node.hi, TIME, f"the upper bound of the `{op}` interval")
        if lo < 0:
            raise IntervalError(node.lo.span, f"the `{op}` interval starts before 0 s")
        if lo > hi:
            raise IntervalError(
                node.span,
                f"the `{op}` interval [{number_text(lo)} s, {number_text(hi)} s] has its "
                "lower bound after its upper bound",
            )
        check_samples(hi, self.step, node.hi.span, f"the upper bound of the `{op}` interval")
        check_grid(lo, self.step, node.lo.span, f"the lower bound of the `{op}` interval")
        check_grid(hi, self.step, node.hi.span, f"the upper bound of the `{op}` interval")
        return ir.TimeInterval(lo, hi)

    # -- predicates -------------------------------------------------------------------
    def _scale(self, node: s.Node | None, dimension: Dimension | None) -> float:
        if node is None:
            return 1.0
        value = self.constants.number(node)
        want = dimension or DIMENSIONLESS
        if value.dimension not in (want, None):
            raise UnitMismatchError(
                node.span,
                f"the scale must be in the unit of what it scales ({want.describe()}), "
                f"not {value.dimension.describe()}",
            )
        if value.value <= 0:
            raise UnitMismatchError(node.span, "the scale must be > 0")
        if value.value < MIN_SCALE:  # a margin divided by it would overflow
            raise NumberError(
                node.span, f"the scale {number_text(value.value)} is too small; the least is "
                f"{number_text(MIN_SCALE)} (in SI units)",
            )
        return value.value

    def _comparison(self, node: s.Comparison) -> ir.Compare:
        expr = self.expressions.expr
        lhs, rhs = expr(node.lhs), expr(node.rhs)
        dimension = _compatible(lhs, rhs, node)
        lhs, rhs = give_zero(lhs, dimension), give_zero(rhs, dimension)
        op = ">=" if node.op in {">=", ">"} else "<="
        return ir.Compare(lhs.expr, op, rhs.expr, self._scale(node.scale, dimension),
                          span=node.span)

    def _membership(self, node: s.Membership) -> ir.Formula:
        expr = self.expressions.expr
        value = expr(node.expr)
        if isinstance(node.target, s.RangeSyntax):
            lo, hi = expr(node.target.lo), expr(node.target.hi)
            dimension = _compatible(value, lo, node)
            dimension = _compatible(Typed(value.expr, dimension, value.width), hi, node)
            lo, hi = give_zero(lo, dimension), give_zero(hi, dimension)
            _check_range(node.target, lo, hi, dimension)
            return ir.InRange(value.expr, lo.expr, hi.expr, self._scale(node.scale, dimension),
                              span=node.span)
        region = node.target.name
        if region not in self.regions:
            raise unknown_name(region, node.target.span, "region", self.regions)
        if value.width != self.dimension or value.dimension not in (LENGTH, None):
            raise TypeMismatchError(
                node.expr.span,
                f"only a position (a {self.dimension}-vector of lengths) can be in a region",
            )
        predicate = ir.InRegion(value.expr, region, self._scale(node.scale, LENGTH),
                                span=node.span)
        return ir.Not(predicate) if node.outside else predicate


def _check_range(node: s.RangeSyntax, lo: Typed, hi: Typed,
                 dimension: Dimension | None) -> None:
    """An error at the range if both its bounds are constants and the lower is above the
    upper: no value is in it, so its robustness could never be positive."""
    lo_value, hi_value = constant_value(lo.expr), constant_value(hi.expr)
    if lo_value is None or hi_value is None or lo_value <= hi_value:
        return
    dimension = dimension or DIMENSIONLESS
    raise IntervalError(
        node.span,
        f"the range [{display_quantity(lo_value, dimension)}, "
        f"{display_quantity(hi_value, dimension)}] has its lower bound above its upper bound",
    )


def _operands(cls: type[ir.And] | type[ir.Or], formula: ir.Formula) -> tuple[ir.Formula, ...]:
    """Nested and (or) flattened into one."""
    return formula.args if isinstance(formula, cls) else (formula,)


def _compatible(lhs: Typed, rhs: Typed, node: s.Comparison | s.Membership) -> Dimension | None:
    """The common dimension of two compared sides, else an error at the offending side."""
    if lhs.width != rhs.width and 1 not in (lhs.width, rhs.width):
        raise TypeMismatchError(
            node.span, f"cannot compare a {lhs.width}-vector with a {rhs.width}-vector"
        )
    if lhs.dimension is None:
        return rhs.dimension
    if rhs.dimension is None or lhs.dimension == rhs.dimension:
        return lhs.dimension
    if rhs.dimension == DIMENSIONLESS:
        raise UnitMismatchError(
            _side_span(node, "rhs"),
            f"this number needs a unit: the other side is {lhs.dimension.describe()} "
            f"(e.g. {example_unit(lhs.dimension)})",
        )
    if lhs.dimension == DIMENSIONLESS:
        raise UnitMismatchError(
            _side_span(node, "lhs"),
            f"this number needs a unit: the other side is {rhs.dimension.describe()} "
            f"(e.g. {example_unit(rhs.dimension)})",
        )
    raise UnitMismatchError(
        node.span,
        f"cannot compare {lhs.dimension.describe()} with {rhs.dimension.describe()}",
    )


def _side_span(node: s.Comparison | s.Membership, side: str) -> SourceSpan:
    """The span of one side of a comparison; a membership is reported as a whole."""
    child = getattr(node, side, None)
    return child.span if child is not None else node.span
