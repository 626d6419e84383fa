"""Constant expressions: params (with their overrides) and arithmetic on numbers with
units, folded to SI values."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from stlmission.compiler import ir
from stlmission.compiler.language import syntax as s
from stlmission.compiler.language.errors import (
    MissionError,
    NumberError,
    ParamOverrideError,
    TypeMismatchError,
    UnitMismatchError,
    suggest,
    unknown_name,
)
from stlmission.compiler.language.parse import parse_formula_text
from stlmission.compiler.language.units import (
    ANGLE,
    DIMENSIONLESS,
    Dimension,
    UnitError,
    example_unit,
    number_text,
    parse_unit,
    product_dimension,
    same_dimension,
    sqrt_dimension,
    unknown_unit,
)


@dataclass(frozen=True, slots=True)
class Quantity:
    """A resolved number: SI value and dimension; ``dimension`` None is a bare zero,
    which fits any dimension."""

    value: float
    dimension: Dimension | None


@dataclass
class Constants:
    """Folds constant expressions over the mission's params; ``in_progress`` (shared with
    the definitions) catches a name defined in terms of itself."""

    params: Mapping[str, s.ParamDecl | s.ChoiceDecl]
    overrides: Mapping[str, str | float]
    in_progress: set[str] = field(default_factory=set)
    values: dict[str, Quantity | str] = field(default_factory=dict)

    # -- params -----------------------------------------------------------------------
    def param(self, name: str, span) -> Quantity | str:
        """The value of param ``name``: a quantity, or the selected option of a choice."""
        if name in self.values:
            return self.values[name]
        if name in self.in_progress:
            raise TypeMismatchError(span, f"param '{name}' is defined in terms of itself")
        declaration = self.params[name]
        self.in_progress.add(name)
        try:
            if isinstance(declaration, s.ChoiceDecl):
                value: Quantity | str = str(self.overrides.get(name, declaration.default)).strip()
            else:
                value = self.number(declaration.value)
                if name in self.overrides:
                    value = self._override(name, value, declaration)
        finally:
            self.in_progress.discard(name)
        self.values[name] = value
        return value

    def _override(self, name: str, declared: Quantity, declaration: s.ParamDecl) -> Quantity:
        raw = self.overrides[name]
        if not isinstance(raw, str) and not math.isfinite(float(raw)):
            raise NumberError(declaration.name_span, f"--set {name}={raw}: the value is not finite")
        text = raw if isinstance(raw, str) else repr(float(raw))
        try:
            value = self.number(parse_formula_text(text, f"--set {name}"))
        except MissionError as error:
            raise ParamOverrideError(
                declaration.name_span, f"--set {name}={_shortened(text)}: {error.message}"
            ) from None
        if value.dimension is None and declared.dimension is not None:
            return Quantity(value.value, declared.dimension)
        if declared.dimension is not None and value.dimension != declared.dimension:
            raise ParamOverrideError(
                declaration.name_span,
                f"--set {name}={text}: '{name}' is {declared.dimension.describe()}, "
                f"so the value needs a unit such as {example_unit(declared.dimension)}",
            )
        return value

    def param_ir(self, name: str) -> ir.Param:
        declaration = self.params[name]
        value = self.param(name, declaration.name_span)
        if isinstance(value, str):
            return ir.Param(name, value, None, declaration.options)
        return ir.Param(name, value.value, value.dimension or DIMENSIONLESS)

    # -- numbers ----------------------------------------------------------------------
    def number(self, node: s.Node) -> Quantity:
        """Evaluate a constant expression (numbers, params, arithmetic) to SI; a value
        that is not finite (an overflow) is an error at the expression."""
        value = self._evaluate(node)
        if not math.isfinite(value.value):
            raise NumberError(
                node.span, "the value of this expression is not finite: the arithmetic "
                "overflows the largest floating-point number (about 1.8e308)",
            )
        return value

    def _evaluate(self, node: s.Node) -> Quantity:
        match node:
            case s.Number(value=value, unit=None):
                return Quantity(value, None if value == 0 else DIMENSIONLESS)
            case s.Number(value=value, unit=unit):
                try:
                    dimension, factor = parse_unit(unit)
                except UnitError as error:
                    raise UnitMismatchError(node.span, str(error)) from None
                return Quantity(value * factor, dimension)
            case s.Name(name=name) if name in self.params:
                value = self.param(name, node.span)
                if isinstance(value, str):
                    raise TypeMismatchError(node.span, f"'{name}' is a choice, not a number")
                return value
            case s.Name(name=name, after_unit=True):
                # `1 m/h`: a name against a unit that names nothing (`1 m/T` divides by T)
                raise unknown_unit(name, node.span, suggest(name, self.params))
            case s.Name(name=name):
                raise unknown_name(name, node.span, "param", self.params)
            case s.UnaryOp(op="-", arg=arg):
                inner = self.number(arg)
                return Quantity(-inner.value, inner.dimension)
            case s.BinaryOp(op="+" | "-" | "*" | "/"):
                return self._binary(node)
            case s.CallOp(function="sqrt" | "abs" | "sin" | "cos"):
                return self._call(node)
        raise TypeMismatchError(node.span, "expected a number here")

    def _binary(self, node: s.BinaryOp) -> Quantity:
        lhs, rhs = self.number(node.lhs), self.number(node.rhs)
        if node.op in "+-":
            dimension = same_dimension(lhs.dimension, rhs.dimension, node.span, "add")
            value = lhs.value + rhs.value if node.op == "+" else lhs.value - rhs.value
            return Quantity(value, dimension)
        dimension = product_dimension(lhs.dimension, rhs.dimension, node.op)
        if node.op == "*":
            return Quantity(lhs.value * rhs.value, dimension)
        if rhs.value == 0:
            raise TypeMismatchError(node.span, "division by zero")
        return Quantity(lhs.value / rhs.value, dimension)

    def _call(self, node: s.CallOp) -> Quantity:
        if len(node.args) != 1:
            raise TypeMismatchError(node.span, f"{node.function}() takes one argument")
        inner = self.number(node.args[0])
        if node.function == "abs":
            return Quantity(abs(inner.value), inner.dimension)
        if node.function == "sqrt":
            if inner.value < 0:
                raise TypeMismatchError(node.span, "sqrt() of a negative number")
            return Quantity(math.sqrt(inner.value), sqrt_dimension(inner.dimension, node.span))
        if inner.dimension not in (ANGLE, None):
            raise UnitMismatchError(node.span, f"{node.function}() needs an angle")
        trig = math.sin if node.function == "sin" else math.cos
        return Quantity(trig(inner.value), DIMENSIONLESS)

    def quantity(self, node: s.Node, dimension: Dimension, what: str) -> float:
        """The SI value of a constant that must have ``dimension``; ``what`` names it in
        the error."""
        value = self.number(node)
        if value.dimension is None or value.dimension == dimension:
            return value.value
        if value.dimension == DIMENSIONLESS:
            raise UnitMismatchError(
                node.span,
                f"{what} is {dimension.describe()}: give it a unit, e.g. "
                f"{number_text(value.value)} {example_unit(dimension)}",
            )
        raise UnitMismatchError(
            node.span,
            f"{what} must be {dimension.describe()}, not {value.dimension.describe()}",
        )

    def vector(self, vector: s.VectorSyntax, dimension: Dimension, what: str,
               size: int = 3) -> tuple[float, ...]:
        """The SI components of a constant vector; a unit after the parenthesis applies
        to the components written without one."""
        if len(vector.items) != size:
            raise TypeMismatchError(
                vector.span, f"{what} needs {size} components, not {len(vector.items)}"
            )
        factor = 1.0
        if vector.unit is not None:
            try:
                unit_dimension, factor = parse_unit(vector.unit)
            except UnitError as error:
                raise UnitMismatchError(vector.span, str(error)) from None
            if unit_dimension != dimension:
                raise UnitMismatchError(
                    vector.span,
                    f"{what} must be {dimension.describe()}, not {unit_dimension.describe()}",
                )
        values = []
        for item in vector.items:
            quantity = self.number(item)
            if quantity.dimension == DIMENSIONLESS and vector.unit is not None:
                values.append(quantity.value * factor)
            elif quantity.dimension is None or quantity.dimension == dimension:
                values.append(quantity.value if vector.unit is None or quantity.dimension
                              else quantity.value * factor)
            else:
                values.append(self.quantity(item, dimension, what))
        if not all(math.isfinite(v) for v in values):
            raise NumberError(vector.span, f"{what} is not finite: its unit overflows it")
        return tuple(values)


def _shortened(text: str, keep: int = 40) -> str:
    """An override as an error quotes it: at most ``keep`` characters."""
    return text if len(text) <= keep else text[: keep - 3] + "..."
