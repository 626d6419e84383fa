"""Arithmetic over signals: each expression typed with its dimension and width."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace

from stlmission.compiler import ir
from stlmission.compiler.language import syntax as s
from stlmission.compiler.language.constants import Constants
from stlmission.compiler.language.errors import (
    NumberError,
    TypeMismatchError,
    UnitMismatchError,
    UnknownNameError,
    suggest,
    unknown_name,
)
from stlmission.compiler.language.units import (
    ANGLE,
    DIMENSIONLESS,
    Dimension,
    product_dimension,
    same_dimension,
    sqrt_dimension,
    unknown_unit,
)
from stlmission.compiler.language.vehicle_frames import VehicleFrames
from stlmission.compiler.semantics.arithmetic import BINARY_OPERATIONS
from stlmission.compiler.semantics.signals import (
    AXES,
    PLANNED_KINDS,
    ROTORS,
    VEHICLE_SIGNALS,
    SignalKind,
    kind_signals,
)

FUNCTIONS = {"abs", "wrap", "sqrt", "norm", "sin", "cos"}
# every signal some vehicle kind has: a name among them depends on the mission's vehicle
ANY_VEHICLE_SIGNAL = frozenset(VEHICLE_SIGNALS).union(
    *(kind_signals(kind, {"dimension": 3}, "")[0] for kind in PLANNED_KINDS))


class VehicleSignalError(UnknownNameError):
    """A name only the mission's vehicle can answer (a rotor signal, a frame or joint of
    the vehicle, a signal of another vehicle kind) that the vehicle in scope lacks. When
    the vehicle file failed to load (already an error), the resolver drops these: they
    would blame a vehicle it could not read."""


def constant_value(e: ir.Expr) -> float | None:
    """The value of arithmetic on constants only (as `normalize.fold_expr` will fold it),
    None if ``e`` reads a signal or calls a function."""
    if isinstance(e, ir.Const):
        return e.value
    if isinstance(e, ir.Negate):
        inner = constant_value(e.arg)
        return None if inner is None else -inner
    if isinstance(e, ir.Binary):
        lhs, rhs = constant_value(e.lhs), constant_value(e.rhs)
        if lhs is None or rhs is None or (e.op == "/" and rhs == 0):
            return None
        return BINARY_OPERATIONS[e.op](lhs, rhs)
    return None


@dataclass(frozen=True, slots=True)
class Typed:
    """A resolved arithmetic expression with its dimension and width."""

    expr: ir.Expr
    dimension: Dimension | None
    width: int


def give_zero(typed: Typed, dimension: Dimension | None) -> Typed:
    """A bare 0 takes the dimension of what it is compared with."""
    if typed.dimension is None and isinstance(typed.expr, ir.Const) and dimension is not None:
        return Typed(ir.Const(typed.expr.value, dimension), dimension, typed.width)
    return typed


@dataclass
class Expressions:
    """Types arithmetic expressions; a named definition is looked up by ``definition``
    (which may give a formula, an error where a number is wanted)."""

    constants: Constants
    signals: Mapping[str, SignalKind]
    defs: Mapping[str, s.DefDecl]
    regions: Mapping[str, s.RegionDecl]
    rotor_count: int
    definition: Callable[[str], ir.Formula | Typed]
    vehicle_frames: VehicleFrames = field(default_factory=lambda: VehicleFrames())

    def expr(self, node: s.Node) -> Typed:
        match node:
            case s.Number():
                return self._constant(node)
            case s.Name():
                return self._name(node)
            case s.Attribute():
                return self._attribute(node)
            case s.IndexOp():
                return self._index(node)
            case s.UnaryOp(op="-", arg=arg):
                inner = self.expr(arg)
                if isinstance(inner.expr, ir.Const):
                    # a negative constant, as a param's value is: unparse prints both alike
                    negative = ir.Const(-inner.expr.value, inner.expr.dimension)
                    return Typed(negative, inner.dimension, inner.width)
                return Typed(ir.Negate(inner.expr), inner.dimension, inner.width)
            case s.BinaryOp(op="+" | "-" | "*" | "/"):
                return self._binary(node)
            case s.CallOp():
                return self._call(node)
            case s.Bool() | s.Comparison() | s.Membership() | s.Temporal() | s.BinaryOp() \
                    | s.UnaryOp() | s.Connective():
                raise TypeMismatchError(node.span, "expected a number here, found a formula")
        raise TypeMismatchError(node.span, "expected a number here")

    def _constant(self, node: s.Node) -> Typed:
        quantity = self.constants.number(node)
        return Typed(ir.Const(quantity.value, quantity.dimension or DIMENSIONLESS),
                     quantity.dimension, 1)

    def _name(self, node: s.Name) -> Typed:
        name = node.name
        if name in self.defs:
            value = self.definition(name)
            if not isinstance(value, Typed):
                raise TypeMismatchError(node.span, f"'{name}' is a formula, not a number")
            return value
        if name in self.constants.params:
            return self._constant(node)
        if name in self.signals:
            kind = self.signals[name]
            width = kind.width
            if width == ROTORS:
                if self.rotor_count == 0:
                    raise VehicleSignalError(
                        node.span, f"'{name}' needs a vehicle with rotors (a `vehicle` line)"
                    )
                width = self.rotor_count
            return Typed(ir.SignalRef(name), kind.dimension, width)
        if name in self.regions:
            raise TypeMismatchError(
                node.span, f"'{name}' is a region: write `position in {name}`"
            )
        if name in self.vehicle_frames.points:
            raise TypeMismatchError(
                node.span, f"'{name}' is a frame of the vehicle: write `{name}.position` or "
                f"`{name}.velocity`"
            )
        known = {**self.defs, **self.constants.params, **self.signals}
        if node.after_unit:  # `1 m/h`: written as a unit, and names nothing
            raise unknown_unit(name, node.span, suggest(name, known))
        error = unknown_name(name, node.span, "name", known)
        if name in ANY_VEHICLE_SIGNAL:  # another kind's signal (`heading` of a unicycle)
            raise VehicleSignalError(error.span, error.message, error.hint)
        raise error

    def _attribute(self, node: s.Attribute) -> Typed:
        try:
            if self.vehicle_frames.names_a_joint(node.base) and "joint" not in self.defs \
                    and "joint" not in self.constants.params:
                return self.vehicle_frames.joint_signal(node)
            if isinstance(node.base, s.Name) and self._names_a_frame(node.base.name):
                return self.vehicle_frames.signal(node.base, node.attribute, node.span)
        except UnknownNameError as error:  # a frame or joint the vehicle in scope lacks
            raise VehicleSignalError(error.span, error.message, error.hint) from None
        base = self.expr(node.base)
        if not isinstance(base.expr, ir.SignalRef) or base.width not in (2, 3):
            raise TypeMismatchError(node.span, f"`.{node.attribute}` needs a vector signal")
        if (node.attribute not in AXES or base.expr.component is not None
                or AXES[node.attribute] >= base.width):
            raise UnknownNameError(node.span, f"unknown component `.{node.attribute}`; "
                                   "use .x, .y or .z")
        return Typed(replace(base.expr, component=AXES[node.attribute]), base.dimension, 1)

    def _names_a_frame(self, name: str) -> bool:
        """``name.attr`` is about a frame of the vehicle: ``name`` is one, or names nothing
        else declared (then the frame lookup reports it)."""
        if name in self.vehicle_frames.points:
            return True
        return not (name in self.defs or name in self.constants.params
                    or name in self.signals)

    def _index(self, node: s.IndexOp) -> Typed:
        base = self.expr(node.base)
        if not isinstance(base.expr, ir.SignalRef) or base.expr.component is not None:
            raise TypeMismatchError(node.span, "only a vector signal can be indexed")
        index = self.constants.number(node.index)
        if index.dimension not in (DIMENSIONLESS, None) or index.value != int(index.value):
            raise TypeMismatchError(node.index.span, "an index must be a whole number")
        position = int(index.value)
        if not 1 <= position <= base.width:
            raise TypeMismatchError(
                node.index.span,
                f"index {position} is out of range: '{base.expr.name}' has entries 1 to "
                f"{base.width}",
            )
        return Typed(replace(base.expr, component=position - 1), base.dimension, 1)

    def _binary(self, node: s.BinaryOp) -> Typed:
        lhs, rhs = self.expr(node.lhs), self.expr(node.rhs)
        if lhs.width != rhs.width and 1 not in (lhs.width, rhs.width):
            raise TypeMismatchError(
                node.span, f"cannot combine a {lhs.width}-vector with a {rhs.width}-vector"
            )
        width = max(lhs.width, rhs.width)
        if node.op in "+-":
            dimension = same_dimension(lhs.dimension, rhs.dimension, node.span, "add")
            lhs, rhs = give_zero(lhs, dimension), give_zero(rhs, dimension)
        else:
            dimension = product_dimension(lhs.dimension, rhs.dimension, node.op)
        expr = ir.Binary(node.op, lhs.expr, rhs.expr)
        if node.op == "/" and constant_value(rhs.expr) == 0:
            raise TypeMismatchError(node.span, "division by zero")
        value = constant_value(expr)
        if value is not None and not math.isfinite(value):
            raise NumberError(
                node.span, "the value of this expression is not finite: the arithmetic "
                "overflows the largest floating-point number (about 1.8e308)",
            )
        return Typed(expr, dimension, width)

    def _call(self, node: s.CallOp) -> Typed:
        function = node.function
        if function not in FUNCTIONS:
            raise UnknownNameError(
                node.span, f"unknown function '{function}'", suggest(function, FUNCTIONS)
            )
        if len(node.args) != 1:
            raise TypeMismatchError(node.span, f"{function}() takes one argument")
        arg = self.expr(node.args[0])
        if function in {"wrap", "sin", "cos"} and arg.dimension not in (ANGLE, None):
            raise UnitMismatchError(
                node.args[0].span, f"{function}() needs an angle, not {arg.dimension.describe()}"
            )
        dimension: Dimension | None = arg.dimension
        width = arg.width
        if function in {"sin", "cos"}:
            dimension = DIMENSIONLESS
        elif function == "sqrt":
            dimension = sqrt_dimension(arg.dimension, node.span)
        elif function == "norm":
            width = 1
        return Typed(ir.Call(function, (arg.expr,)), dimension, width)
