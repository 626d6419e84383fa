"""IR -> mission text. ``parse(unparse(m)) == m`` for every checked mission."""

from __future__ import annotations

from collections.abc import Callable

from stlmission.compiler import ir
from stlmission.compiler.language.units import (
    ANGLE,
    DIMENSIONLESS,
    LENGTH,
    Dimension,
    display_quantity,
    format_quantity,
)

# How a value with its dimension is written: `format_quantity` (full precision, parses
# back to the identical float) or `display_quantity` (what a user reads).
Quantity = Callable[[float, Dimension], str]

_PRECEDENCE = {"->": 1, "or": 2, "and": 3, "until": 4, "unary": 5, "atom": 6}


def unparse(mission: ir.Mission) -> str:
    """Canonical text of a mission: SI values, `when` blocks resolved, named
    predicates declared before the formula."""
    lines = [f"mission {mission.name}"]
    if mission.vehicle is not None:
        lines.append(f'vehicle "{mission.vehicle}"')
    lines.append(f"horizon {format_quantity(mission.horizon, _TIME)}")
    lines.append(f"step {format_quantity(mission.step, _TIME)}")
    if mission.extend_hold:
        lines.append("extend hold")
    for param in mission.params:
        if param.choices:
            lines.append(f"choice {param.name} = {param.value} of {{{', '.join(param.choices)}}}")
        else:
            lines.append(f"param {param.name} = {format_quantity(param.value, param.dimension)}")
    for frame in mission.frames:
        lines.append(f"frame {frame.name} at {_vector(frame.position, LENGTH)} "
                     f"rpy {_vector(frame.rpy, ANGLE)}")
    for u in mission.uncertainties:
        lines.append(f"uncertainty {u.frame} position mean {_vector(u.position_mean, LENGTH)} "
                     f"variance {_vector(u.position_variance, LENGTH**2)}")
        lines.append(f"uncertainty {u.frame} rpy mean {_vector(u.rpy_mean, ANGLE)} "
                     f"variance {_vector(u.rpy_variance, ANGLE**2)}")
    if mission.start is not None:
        lines.append(f"start position {_vector(mission.start.position, LENGTH)} "
                     f"rpy {_vector(mission.start.rpy, ANGLE)}")
    for region in mission.regions:
        lines.append(_region(region))
    names = {d.formula: d.name for d in mission.definitions}
    for definition in mission.definitions:
        lines.append(f"{definition.name} := {definition_text(definition.formula, names)}")
    # as definitions: a lone predicate carries the name `spec` (`critical`) itself
    lines.append(f"spec := {definition_text(mission.spec, names)}")
    if mission.critical is not None:
        lines.append(f"critical := {definition_text(mission.critical, names)}")
    plan = mission.plan
    lines.append("plan")
    lines.append(f"  minimize {_number(plan.energy_weight)} * energy - robustness")
    lines.append(f"  robustness >= {_number(plan.kappa)}")
    lines.append(f"  smoothing {_number(plan.smoothing)}")
    lines.append(f"  method {plan.method}")
    lines.extend(f"  option {name} = {_option_value(value)}" for name, value in plan.options)
    return "\n".join(lines) + "\n"


_TIME = ir.Dimension(time=1)


def _number(value: float) -> str:
    return format_quantity(value, DIMENSIONLESS)


def _option_value(value: bool | int | float | str) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return value if isinstance(value, str) else _number(value)


def _vector(values, dimension) -> str:
    text = format_quantity(1.0, dimension)
    unit = f" {text.split(' ', 1)[1]}" if " " in text else ""
    return "(" + ", ".join(_number(v) for v in values) + f"){unit}"


def _region(region: ir.Region) -> str:
    shape = region.shape
    if isinstance(shape, ir.Box) and len(shape.lo) == 2:
        text = " ".join(f"{axis} [{_number(a)}, {_number(b)}]"
                        for axis, a, b in zip("xy", shape.lo, shape.hi, strict=True)) + " m"
        text = f"box {text}"
    elif isinstance(shape, ir.Box):
        text = f"box from {_vector(shape.lo, LENGTH)} to {_vector(shape.hi, LENGTH)}"
    else:
        faces = ", ".join(
            f"{_vector(n, DIMENSIONLESS)} <= {format_quantity(b, LENGTH)}"
            for n, b in zip(shape.normals, shape.offsets, strict=True)
        )
        text = f"polytope {faces}"
    frame = f" in {region.frame}" if region.frame else ""
    return f"region {region.name} = {text}{frame}"


def definition_text(f: ir.Formula, names: dict[ir.Formula, str], display: bool = False
                    ) -> str:
    """The body of a named definition, other definitions by their names; ``display``
    rounds values for a reader (`units.display_quantity`) and does not parse back
    exactly."""
    quantity = display_quantity if display else format_quantity
    if isinstance(f, ir.PREDICATE_TYPES):
        return _predicate(f, named=False, quantity=quantity)
    return _Printer(names, skip=f, quantity=quantity).formula(f, 0)


def formula_text(f: ir.Formula, names: dict[ir.Formula, str] | None = None,
                 display: bool = False) -> str:
    """Mission-language text of a formula; subformulas found in ``names`` (named
    definitions) print as their name; ``display`` as in `definition_text`."""
    quantity = display_quantity if display else format_quantity
    return _Printer(names or {}, skip=None, quantity=quantity).formula(f, 0)


class _Printer:
    def __init__(self, names: dict[ir.Formula, str], skip: ir.Formula | None,
                 quantity: Quantity = format_quantity):
        self.names = names
        self.skip = skip
        self.quantity = quantity

    def formula(self, f: ir.Formula, context: int) -> str:
        if f is not self.skip and f in self.names:
            return self.names[f]
        sub = self.formula
        if isinstance(f, ir.TrueF):
            return "true"
        if isinstance(f, ir.FalseF):
            return "false"
        if isinstance(f, ir.PREDICATE_TYPES):
            text, level = _predicate(f, named=True, quantity=self.quantity), _PRECEDENCE["atom"]
            if f.name is None:
                level = _PRECEDENCE["until"]
        elif isinstance(f, ir.Not):
            text, level = f"not {sub(f.arg, _PRECEDENCE['unary'])}", _PRECEDENCE["unary"]
        elif isinstance(f, ir.And | ir.Or):
            word = "and" if isinstance(f, ir.And) else "or"
            level = _PRECEDENCE[word]
            # operands one level up, so that nested and/or keep their parentheses
            text = f" {word} ".join(sub(a, level + 1) for a in f.args)
        elif isinstance(f, ir.Implies):
            level = _PRECEDENCE["->"]
            text = f"{sub(f.lhs, level + 1)} -> {sub(f.rhs, level)}"
        elif isinstance(f, ir.Always | ir.Eventually):
            word = "always" if isinstance(f, ir.Always) else "eventually"
            level = _PRECEDENCE["unary"]
            text = f"{word}{_interval(f.interval, self.quantity)} {sub(f.arg, level)}"
        elif isinstance(f, ir.Until | ir.Release):
            word = "until" if isinstance(f, ir.Until) else "release"
            level = _PRECEDENCE["until"]
            text = (f"{sub(f.lhs, _PRECEDENCE['unary'])} {word}"
                    f"{_interval(f.interval, self.quantity)} "
                    f"{sub(f.rhs, _PRECEDENCE['unary'])}")
        elif isinstance(f, ir.Next):
            level = _PRECEDENCE["unary"]
            text = f"next {sub(f.arg, level)}"
        else:
            raise TypeError(f"cannot print {f!r}")
        return f"({text})" if level < context else text


def _interval(interval: ir.Interval, quantity: Quantity = format_quantity) -> str:
    if isinstance(interval, ir.StepInterval):
        return f"[{interval.lo} steps, {interval.hi} steps]"
    return f"[{quantity(interval.lo, _TIME)}, {quantity(interval.hi, _TIME)}]"


def _predicate(p: ir.Predicate, named: bool, quantity: Quantity = format_quantity) -> str:
    if named and p.name is not None:
        return p.name
    def text_of(e: ir.Expr) -> str:
        return expr_text(e, quantity=quantity)

    if isinstance(p, ir.Compare):
        text = f"{text_of(p.lhs)} {p.op} {text_of(p.rhs)}"
        dimension = _dimension_of(p.lhs) or _dimension_of(p.rhs)
    elif isinstance(p, ir.InRange):
        text = f"{text_of(p.expr)} in [{text_of(p.lo)}, {text_of(p.hi)}]"
        dimension = _dimension_of(p.lo) or _dimension_of(p.hi)
    else:
        text = f"{text_of(p.expr)} in {p.region}"
        dimension = LENGTH
    if p.scale != 1.0:
        text += f" scale {quantity(p.scale, dimension or DIMENSIONLESS)}"
    return text


def _dimension_of(e: ir.Expr):
    return e.dimension if isinstance(e, ir.Const) else None


_AXIS_NAMES = ("x", "y", "z")
_OP_LEVEL = {"+": 1, "-": 1, "*": 2, "/": 2}


def expr_text(e: ir.Expr, context: int = 0, quantity: Quantity = format_quantity) -> str:
    if isinstance(e, ir.Const):
        text = quantity(e.value, e.dimension)
        return f"({text})" if e.value < 0 and context > 0 else text
    if isinstance(e, ir.SignalRef):
        name = e.name if e.frame is None else f"{e.frame.name}.{e.name}"
        if e.component is None:
            return name
        if e.name in {"position", "velocity", "angular_velocity", "euler"}:
            return f"{name}.{_AXIS_NAMES[e.component]}"
        return f"{name}[{e.component + 1}]"
    if isinstance(e, ir.Negate):
        return f"-{expr_text(e.arg, 3, quantity)}"
    if isinstance(e, ir.Call):
        return f"{e.function}({', '.join(expr_text(a, 0, quantity) for a in e.args)})"
    level = _OP_LEVEL[e.op]
    text = f"{expr_text(e.lhs, level, quantity)} {e.op} {expr_text(e.rhs, level + 1, quantity)}"
    return f"({text})" if level < context else text
