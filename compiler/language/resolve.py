"""Surface syntax -> checked IR: names, units, intervals, regions, horizon.

Errors are collected per declaration and raised together, sorted by position.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.compiled import CompiledMission, compile_mission
from stlmission.compiler.language import syntax as s
from stlmission.compiler.language.errors import (
    DuplicateNameError,
    HorizonError,
    IntervalError,
    MissionError,
    MissionFileError,
    ParamOverrideError,
    RegionError,
    SourceSpan,
    TypeMismatchError,
    UnitMismatchError,
    UnknownNameError,
    raise_collected,
)
from stlmission.compiler.language.parse import parse_formula_text, parse_mission_text
from stlmission.compiler.language.units import (
    ANGLE,
    DIMENSIONLESS,
    LENGTH,
    TIME,
    UNIT_SYMBOLS,
    Dimension,
    UnitError,
    format_quantity,
    parse_unit,
)
from stlmission.compiler.semantics.geometry import deepest_margin
from stlmission.compiler.semantics.signals import (
    AXES,
    PLAIN_SIGNAL,
    PLANNED_KINDS,
    ROTORS,
    VEHICLE_SIGNALS,
    SignalKind,
    kind_signals,
)
from stlmission.compiler.vehicles.files import load_vehicle_file
from stlmission.compiler.vehicles.multirotor import VehicleError
from stlmission.compiler.walk import formula_horizon

FUNCTIONS = {"abs", "wrap", "sqrt", "norm", "sin", "cos"}
GRID_TOLERANCE = 1e-9
RESERVED = {"spec", "critical", "energy", "robustness"}


@dataclass(frozen=True, slots=True)
class Quantity:
    """A resolved number: SI value and dimension; ``dimension`` None is a bare zero,
    which fits any dimension."""

    value: float
    dimension: Dimension | None


@dataclass(frozen=True, slots=True)
class Typed:
    """A resolved arithmetic expression with its dimension and width."""

    expr: ir.Expr
    dimension: Dimension | None
    width: int


# ----------------------------------------------------------------------------- entry points


def load_declarations(path: Path, text: str | None = None) -> list[s.Declaration | s.WhenBlock]:
    """Parse a mission file (or ``text`` given as its contents) and the files it
    includes, in order; includes are relative to ``path``."""
    text = _read(path, None) if text is None else text
    return _expand_includes(parse_mission_text(text, str(path)), path, [])


def _read(path: Path, span: SourceSpan | None) -> str:
    try:
        return path.read_text()
    except OSError as error:
        raise MissionFileError(span, f"cannot read '{path}': {error.strerror}") from None


def _expand_includes(declarations: list[s.Declaration | s.WhenBlock], path: Path,
                     chain: list[Path]) -> list[s.Declaration | s.WhenBlock]:
    out: list[s.Declaration | s.WhenBlock] = []
    for declaration in declarations:
        if isinstance(declaration, s.Declaration) and declaration.kind == "include":
            target = (path.parent / declaration.value).resolve()
            if target in chain or target == path.resolve():
                raise MissionFileError(
                    declaration.span, f"'{declaration.value}' includes itself"
                )
            if not target.exists():
                raise MissionFileError(
                    declaration.span, f"cannot read the included file '{declaration.value}'"
                )
            included = parse_mission_text(_read(target, None), str(target))
            out.extend(_expand_includes(included, target, [*chain, path.resolve()]))
        else:
            out.append(declaration)
    return out


def resolve_mission(
    declarations: list[s.Declaration | s.WhenBlock],
    file: str,
    overrides: Mapping[str, str | float] | None = None,
    source_text: str = "",
) -> CompiledMission:
    """Check the declarations of one mission and compile it."""
    return _Resolver(declarations, file, dict(overrides or {}), source_text).mission()


def resolve_formula(
    node: s.Node, signals: list[str] | tuple[str, ...], step: float
) -> ir.Formula:
    """Resolve a lone formula over plain dimensionless signals."""
    resolver = _Resolver([], "<formula>", {}, "")
    resolver.step = step
    resolver.signals = {name: PLAIN_SIGNAL for name in signals}
    resolver.plain_signals = True
    return resolver.formula(node)


# ----------------------------------------------------------------------------- the resolver


@dataclass
class _Resolver:
    declarations: list[s.Declaration | s.WhenBlock]
    file: str
    overrides: dict[str, str | float]
    source_text: str
    step: float = 0.1
    signals: dict[str, SignalKind] = field(default_factory=dict)
    plain_signals: bool = False
    rotor_count: int = 0
    vehicle_kind: str = "multirotor"  # the vehicle file's `kind`
    vehicle: object = None  # the vehicle file's model, read once (`vehicles.files`)
    dimension: int = 3  # of the space the vehicle moves in: 2 (planar) or 3
    errors: list[MissionError] = field(default_factory=list)
    params: dict[str, s.Declaration] = field(default_factory=dict)
    param_values: dict[str, Quantity | str] = field(default_factory=dict)
    defs: dict[str, s.Declaration] = field(default_factory=dict)
    def_values: dict[str, ir.Formula | Typed] = field(default_factory=dict)
    regions: dict[str, s.Declaration] = field(default_factory=dict)
    frames: dict[str, s.Declaration] = field(default_factory=dict)
    in_progress: set[str] = field(default_factory=set)
    uncertainty_declarations: list[s.Declaration] = field(default_factory=list)

    # -- collection -------------------------------------------------------------------
    def mission(self) -> CompiledMission:
        flat = self._flatten(self.declarations)
        singles: dict[str, s.Declaration] = {}
        for declaration in flat:
            kind = declaration.kind
            if kind in {"mission", "vehicle", "horizon", "step", "extend", "start", "plan"}:
                self._unique(singles, kind, declaration, f"`{kind}`")
            elif kind in {"param", "choice"}:
                self._unique(self.params, declaration.name, declaration, "param")
            elif kind == "def":
                self._unique(self.defs, declaration.name, declaration, "name")
            elif kind == "region":
                self._unique(self.regions, declaration.name, declaration, "region")
            elif kind == "frame":
                self._unique(self.frames, declaration.name, declaration, "frame")
            elif kind == "uncertainty":
                self.uncertainty_declarations.append(declaration)
        self._check_overrides()
        everywhere = SourceSpan(self.file, 1, 1, 1, 2)

        name = singles["mission"].name if "mission" in singles else Path(self.file).stem
        horizon = self._time_setting(singles.get("horizon"), "horizon", everywhere)
        step = self._time_setting(singles.get("step"), "step", everywhere)
        if horizon is not None and step is not None:
            self.step = step
            self._check_grid(horizon, singles["horizon"].value.span, "the horizon")
        vehicle = singles["vehicle"].value if "vehicle" in singles else None
        self._load_vehicle_signals(vehicle, singles.get("vehicle"))

        params = self._all(self.params, self._param_ir)
        frames = self._all(self.frames, self._frame)
        regions = self._all(self.regions, self._region)
        definitions: list[ir.Definition] = []
        for def_name in self.defs:
            value = self._guard(lambda n=def_name: self._definition(n))
            is_formula = value is not None and not isinstance(value, Typed)
            if is_formula and def_name not in {"spec", "critical"}:
                definitions.append(ir.Definition(def_name, value))
        uncertainties = self._guard(self._uncertainties) or ()
        start = self._guard(lambda: self._start(singles.get("start")))
        plan = self._guard(lambda: self._plan(singles.get("plan"))) or ir.PlanSpec()

        spec = self._top_formula("spec", everywhere, required=True)
        critical = self._top_formula("critical", everywhere, required=False)
        extend_hold = "extend" in singles
        if spec is not None and horizon is not None and step is not None and not extend_hold:
            self._check_horizon(spec, horizon, step)
        raise_collected(self.errors)
        return compile_mission(ir.Mission(
            name=name,
            horizon=horizon,
            step=step,
            spec=spec,
            vehicle=vehicle,
            extend_hold=extend_hold,
            params=tuple(p for p in params if p is not None),
            frames=tuple(f for f in frames if f is not None),
            regions=tuple(r for r in regions if r is not None),
            definitions=tuple(definitions),
            critical=critical,
            uncertainties=uncertainties,
            start=start,
            plan=plan,
            source=self.file,
            rotor_count=self.rotor_count,
            vehicle_kind=self.vehicle_kind,
            dimension=self.dimension,
        ), self.vehicle)

    def _flatten(self, items) -> list[s.Declaration]:
        """Declarations with `when` blocks kept only where their choice matches."""
        choices = self._choice_values(items)
        out: list[s.Declaration] = []

        def visit(entries):
            for entry in entries:
                if isinstance(entry, s.WhenBlock):
                    if entry.choice not in choices:
                        self.errors.append(UnknownNameError(
                            entry.span, f"`when` names '{entry.choice}', which is no choice param"
                        ))
                        continue
                    options = choices[entry.choice][1]
                    if entry.value not in options:
                        self.errors.append(UnknownNameError(
                            entry.value_span,
                            f"'{entry.value}' is not one of the choices of '{entry.choice}' "
                            f"({', '.join(options)})",
                        ))
                    elif entry.value == choices[entry.choice][0]:
                        visit(entry.body)
                else:
                    out.append(entry)

        visit(items)
        return out

    def _choice_values(self, items) -> dict[str, tuple[str, tuple[str, ...]]]:
        found: dict[str, tuple[str, tuple[str, ...]]] = {}

        def visit(entries):
            for entry in entries:
                if isinstance(entry, s.WhenBlock):
                    visit(entry.body)
                elif entry.kind == "choice":
                    default_span, options = entry.extra
                    value = entry.value
                    if default_span is not None and value not in options:
                        self.errors.append(UnknownNameError(
                            default_span,
                            f"the default '{value}' is not among the choices "
                            f"({', '.join(options)})",
                        ))
                    if entry.name in self.overrides:
                        value = str(self.overrides[entry.name]).strip()
                        if value not in options:
                            self.errors.append(ParamOverrideError(
                                entry.name_span,
                                f"--set {entry.name}={value}: '{value}' is not one of "
                                f"{', '.join(options)}",
                            ))
                    found[entry.name] = (value, options)

        visit(items)
        return found

    def _unique(self, table: dict, name: str, declaration: s.Declaration, what: str) -> None:
        span = declaration.name_span or declaration.span
        if name in UNIT_SYMBOLS and declaration.kind in {"param", "def", "region", "frame"}:
            self.errors.append(DuplicateNameError(
                span, f"'{name}' is a unit symbol; choose another name"
            ))
            return
        if name in table:
            first = table[name].span
            self.errors.append(DuplicateNameError(
                span, f"{what} '{name}' is already declared at {first.line}:{first.column}"
            ))
            return
        table[name] = declaration

    def _all(self, table: dict[str, s.Declaration], build: Callable) -> list:
        return [self._guard(lambda n=n: build(n)) for n in table]

    def _guard(self, build: Callable):
        try:
            return build()
        except MissionError as error:
            self.errors.append(error)
            return None

    def _check_overrides(self) -> None:
        for name in self.overrides:
            if name not in self.params:
                hint = _suggest(name, self.params)
                self.errors.append(ParamOverrideError(
                    None, f"--set {name}: the mission has no param '{name}'", hint
                ))

    # -- settings ---------------------------------------------------------------------
    def _time_setting(self, declaration, what: str, everywhere: SourceSpan) -> float | None:
        if declaration is None:
            self.errors.append(MissionError(everywhere, f"the mission has no `{what}`"))
            return None
        try:
            value = self._quantity(declaration.value, TIME, f"the {what}")
        except MissionError as error:
            self.errors.append(error)
            return None
        if value <= 0:
            self.errors.append(IntervalError(declaration.value.span, f"the {what} must be > 0"))
            return None
        return value

    def _load_vehicle_signals(self, vehicle: str | None, declaration) -> None:
        self.signals = dict(VEHICLE_SIGNALS)
        if vehicle is None:
            return
        path = Path(self.file).parent / vehicle
        try:
            self.vehicle = load_vehicle_file(path)
        except OSError:
            self.errors.append(MissionFileError(
                declaration.value_span if hasattr(declaration, "value_span") else declaration.span,
                f"cannot read the vehicle file '{vehicle}'",
            ))
            return
        except tomllib.TOMLDecodeError as error:
            self.errors.append(MissionFileError(declaration.span, f"vehicle file: {error}"))
            return
        except VehicleError as error:
            self.errors.append(MissionFileError(declaration.span, f"vehicle file: {error}"))
            return
        self.vehicle_kind = self.vehicle.kind
        if self.vehicle_kind in PLANNED_KINDS:
            self.signals, self.dimension = kind_signals(
                self.vehicle_kind, {"dimension": self.vehicle.dimension}, str(path))
        else:
            self.rotor_count = len(self.vehicle.rotors)

    # -- params -----------------------------------------------------------------------
    def _param(self, name: str, span: SourceSpan) -> Quantity | str:
        if name in self.param_values:
            return self.param_values[name]
        if name in self.in_progress:
            raise TypeMismatchError(span, f"param '{name}' is defined in terms of itself")
        declaration = self.params[name]
        self.in_progress.add(name)
        try:
            if declaration.kind == "choice":
                value: Quantity | str = str(self.overrides.get(name, declaration.value)).strip()
            else:
                value = self._number(declaration.value)
                if name in self.overrides:
                    value = self._override(name, value, declaration)
        finally:
            self.in_progress.discard(name)
        self.param_values[name] = value
        return value

    def _override(self, name: str, declared: Quantity, declaration) -> Quantity:
        raw = self.overrides[name]
        text = raw if isinstance(raw, str) else repr(float(raw))
        try:
            node = parse_formula_text(text, f"--set {name}")
            value = self._number(node)
        except MissionError as error:
            raise ParamOverrideError(
                declaration.name_span, f"--set {name}={text}: {error.message}"
            ) from None
        if value.dimension is None and declared.dimension is not None:
            return Quantity(value.value, declared.dimension)
        if declared.dimension is not None and value.dimension != declared.dimension:
            want = _example_unit(declared.dimension)
            raise ParamOverrideError(
                declaration.name_span,
                f"--set {name}={text}: '{name}' is {declared.dimension.describe()}, "
                f"so the value needs a unit such as {want}",
            )
        return value

    def _param_ir(self, name: str) -> ir.Param:
        declaration = self.params[name]
        value = self._param(name, declaration.name_span)
        if isinstance(value, str):
            return ir.Param(name, value, None, declaration.extra[1])
        return ir.Param(name, value.value, value.dimension or DIMENSIONLESS)

    # -- numbers ----------------------------------------------------------------------
    def _number(self, node: s.Node) -> Quantity:
        """Evaluate a constant expression (numbers, params, arithmetic) to SI."""
        if isinstance(node, s.Number):
            if node.unit is None:
                return Quantity(node.value, None if node.value == 0 else DIMENSIONLESS)
            try:
                dimension, factor = parse_unit(node.unit)
            except UnitError as error:
                raise UnitMismatchError(node.span, str(error)) from None
            return Quantity(node.value * factor, dimension)
        if isinstance(node, s.Name):
            if node.name in self.params:
                value = self._param(node.name, node.span)
                if isinstance(value, str):
                    raise TypeMismatchError(
                        node.span, f"'{node.name}' is a choice, not a number"
                    )
                return value
            raise self._unknown(node.name, node.span, "param", self.params)
        if isinstance(node, s.UnaryOp) and node.op == "-":
            inner = self._number(node.arg)
            return Quantity(-inner.value, inner.dimension)
        if isinstance(node, s.BinaryOp) and node.op in "+-*/":
            lhs, rhs = self._number(node.lhs), self._number(node.rhs)
            if node.op in "+-":
                dimension = _same_dimension(lhs.dimension, rhs.dimension, node, "add")
                value = lhs.value + rhs.value if node.op == "+" else lhs.value - rhs.value
                return Quantity(value, dimension)
            dimension = _product_dimension(lhs.dimension, rhs.dimension, node.op)
            if node.op == "*":
                return Quantity(lhs.value * rhs.value, dimension)
            if rhs.value == 0:
                raise TypeMismatchError(node.span, "division by zero")
            return Quantity(lhs.value / rhs.value, dimension)
        if isinstance(node, s.CallOp) and node.function in {"sqrt", "abs", "sin", "cos"}:
            if len(node.args) != 1:
                raise TypeMismatchError(node.span, f"{node.function}() takes one argument")
            inner = self._number(node.args[0])
            if node.function == "abs":
                return Quantity(abs(inner.value), inner.dimension)
            if node.function == "sqrt":
                return Quantity(math.sqrt(inner.value), _sqrt_dimension(inner.dimension, node))
            if inner.dimension not in (ANGLE, None):
                raise UnitMismatchError(node.span, f"{node.function}() needs an angle")
            trig = math.sin if node.function == "sin" else math.cos
            return Quantity(trig(inner.value), DIMENSIONLESS)
        raise TypeMismatchError(node.span, "expected a number here")

    def _quantity(self, node: s.Node, dimension: Dimension, what: str) -> float:
        value = self._number(node)
        if value.dimension is None or value.dimension == dimension:
            return value.value
        if value.dimension == DIMENSIONLESS:
            raise UnitMismatchError(
                node.span,
                f"{what} is {dimension.describe()}: give it a unit, e.g. "
                f"{_number_text(value.value)} {_example_unit(dimension)}",
            )
        raise UnitMismatchError(
            node.span,
            f"{what} must be {dimension.describe()}, not {value.dimension.describe()}",
        )

    def _vector(self, vector: s.VectorSyntax, dimension: Dimension, what: str,
                size: int = 3) -> tuple[float, ...]:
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
            quantity = self._number(item)
            if quantity.dimension == DIMENSIONLESS and vector.unit is not None:
                values.append(quantity.value * factor)
            elif quantity.dimension is None or quantity.dimension == dimension:
                values.append(quantity.value if vector.unit is None or quantity.dimension
                              else quantity.value * factor)
            else:
                values.append(self._quantity(item, dimension, what))
        return tuple(values)

    # -- geometry ---------------------------------------------------------------------
    def _frame(self, name: str) -> ir.Frame:
        declaration = self.frames[name]
        position = self._vector(declaration.value, LENGTH, f"the origin of frame '{name}'")
        rpy = (0.0, 0.0, 0.0)
        if declaration.extra is not None:
            rpy = self._vector(declaration.extra, ANGLE, f"the roll, pitch, yaw of '{name}'")
        return ir.Frame(name, position, rpy)

    def _region(self, name: str) -> ir.Region:
        declaration = self.regions[name]
        frame_ref: s.Name | None = declaration.extra
        if frame_ref is not None and frame_ref.name not in self.frames:
            raise self._unknown(frame_ref.name, frame_ref.span, "frame", self.frames)
        shape = self._shape(declaration.value, name)
        if frame_ref is not None and self.dimension != 3:
            raise RegionError(frame_ref.span, "frames are for missions in 3-D space")
        return ir.Region(name, shape, frame_ref.name if frame_ref else None)

    def _shape(self, shape: s.Shape, name: str) -> ir.Box | ir.Polytope:
        what = f"region '{name}'"
        if isinstance(shape, s.BoxAxes):
            bounds = []
            axes = [(a, r) for a, r in zip("xyz", (shape.x, shape.y, shape.z), strict=True)
                    if r is not None]
            if len(axes) != self.dimension:
                raise RegionError(
                    shape.span, f"{what} has {len(axes)} axes but the vehicle moves in "
                    f"{self.dimension}-D space"
                )
            for axis, interval in axes:
                lo = self._box_bound(interval.lo, shape.unit, what)
                hi = self._box_bound(interval.hi, shape.unit, what)
                if lo >= hi:
                    raise RegionError(
                        interval.span,
                        f"{what} is empty: its {axis} range [{_number_text(lo)}, "
                        f"{_number_text(hi)}] m has lower bound >= upper bound",
                    )
                bounds.append((lo, hi))
            return ir.Box(tuple(b[0] for b in bounds), tuple(b[1] for b in bounds))
        if isinstance(shape, s.BoxCorners | s.BoxCenter):
            first = self._vector(shape.lo if isinstance(shape, s.BoxCorners) else shape.center,
                                 LENGTH, f"the corner of {what}", self.dimension)
            second = self._vector(shape.hi if isinstance(shape, s.BoxCorners) else shape.size,
                                  LENGTH, f"the corner of {what}", self.dimension)
            if isinstance(shape, s.BoxCenter):
                lo = tuple(c - d / 2 for c, d in zip(first, second, strict=True))
                hi = tuple(c + d / 2 for c, d in zip(first, second, strict=True))
            else:
                lo, hi = first, second
            for axis, a, b in zip("xyz", lo, hi, strict=True):
                if a >= b:
                    raise RegionError(
                        shape.span, f"{what} is empty: along {axis} it has no positive extent"
                    )
            return ir.Box(lo, hi)
        normals, offsets = [], []
        for halfspace in shape.halfspaces:
            normal = np.array(self._vector(halfspace.normal, DIMENSIONLESS,
                                           f"a face normal of {what}", self.dimension))
            length = float(np.linalg.norm(normal))
            if length == 0:
                raise RegionError(halfspace.normal.span, f"a face normal of {what} is zero")
            offset = self._quantity(halfspace.offset, LENGTH, f"a face offset of {what}")
            normals.append(tuple(float(v) for v in normal / length))
            offsets.append(offset / length)
        _check_polytope(normals, offsets, shape.span, what)
        return ir.Polytope(tuple(normals), tuple(offsets))

    def _box_bound(self, node: s.Node, unit: str | None, what: str) -> float:
        value = self._number(node)
        if unit is not None:
            try:
                dimension, factor = parse_unit(unit)
            except UnitError as error:
                raise UnitMismatchError(node.span, str(error)) from None
            if dimension != LENGTH:
                raise UnitMismatchError(node.span, f"{what} must be in a length unit")
            if value.dimension == DIMENSIONLESS:
                return value.value * factor
        return self._quantity(node, LENGTH, f"the bounds of {what}")

    def _uncertainties(self) -> tuple[ir.FrameUncertainty, ...]:
        found: dict[str, dict[str, tuple[float, ...]]] = {}
        seen: dict[tuple[str, str], s.Declaration] = {}
        for declaration in self.uncertainty_declarations:
            frame = declaration.name
            part, mean, variance = declaration.value
            if frame not in self.frames:
                raise self._unknown(frame, declaration.name_span, "frame", self.frames)
            if (frame, part) in seen:
                first = seen[(frame, part)].span
                raise DuplicateNameError(
                    declaration.span,
                    f"the {part} uncertainty of '{frame}' is already declared at "
                    f"{first.line}:{first.column}",
                )
            seen[(frame, part)] = declaration
            base = LENGTH if part == "position" else ANGLE
            nominal = self._frame(frame)
            entry = found.setdefault(frame, {
                "position_mean": nominal.position, "rpy_mean": nominal.rpy,
            })
            if mean is not None:
                entry[f"{part}_mean"] = self._vector(mean, base, f"the {part} mean of '{frame}'")
            values = self._vector(variance, base**2, f"the {part} variance of '{frame}'")
            if any(v < 0 for v in values):
                raise UnitMismatchError(variance.span, "a variance cannot be negative")
            entry[f"{part}_variance"] = values
        return tuple(ir.FrameUncertainty(frame, **entry) for frame, entry in found.items())

    def _start(self, declaration) -> ir.StartState | None:
        if declaration is None:
            return None
        position = self._vector(declaration.value, LENGTH, "the start position",
                                self.dimension)
        rpy = (0.0, 0.0, 0.0)
        if declaration.extra is not None:
            rpy = self._vector(declaration.extra, ANGLE, "the start roll, pitch, yaw")
        return ir.StartState(position, rpy)

    # -- plan -------------------------------------------------------------------------
    def _plan(self, declaration) -> ir.PlanSpec:
        if declaration is None:
            return ir.PlanSpec()
        options: dict[str, object] = {}
        for item in declaration.value:
            if item.kind == "minimize":
                options["energy_weight"] = self._objective(item.value)
            elif item.kind == "kappa":
                options["kappa"] = self._quantity(item.value, DIMENSIONLESS, "kappa")
            elif item.kind == "smoothing":
                value = self._quantity(item.value, DIMENSIONLESS, "the smoothing parameter")
                if value <= 0:
                    raise MissionError(item.span, "the smoothing parameter must be > 0")
                options["smoothing"] = value
            elif item.kind == "method":
                if item.value not in {"exact", "smooth"}:
                    raise MissionError(
                        item.span, f"unknown method '{item.value}': use exact or smooth"
                    )
                options["method"] = item.value
        return ir.PlanSpec(**options)

    def _objective(self, node: s.Node) -> float:
        """The energy weight w of ``minimize w * energy - robustness``."""
        terms = self._linear(node)
        robustness = terms.get("robustness", 0.0)
        if robustness >= 0 or set(terms) - {"energy", "robustness"}:
            raise MissionError(
                node.span,
                "the objective must read `w * energy - robustness` (or `-robustness`)",
            )
        return terms.get("energy", 0.0) / -robustness

    def _linear(self, node: s.Node) -> dict[str, float]:
        if isinstance(node, s.Name) and node.name in {"energy", "robustness"}:
            return {node.name: 1.0}
        if isinstance(node, s.UnaryOp) and node.op == "-":
            return {k: -v for k, v in self._linear(node.arg).items()}
        if isinstance(node, s.BinaryOp) and node.op in "+-":
            lhs, rhs = self._linear(node.lhs), self._linear(node.rhs)
            sign = 1.0 if node.op == "+" else -1.0
            return {k: lhs.get(k, 0.0) + sign * rhs.get(k, 0.0) for k in lhs | rhs}
        if isinstance(node, s.BinaryOp) and node.op == "*":
            for factor, term in ((node.lhs, node.rhs), (node.rhs, node.lhs)):
                if not _mentions_objective(factor):
                    weight = self._quantity(factor, DIMENSIONLESS, "an objective weight")
                    return {k: weight * v for k, v in self._linear(term).items()}
        return {"other": 1.0}

    # -- definitions and formulas -----------------------------------------------------
    def _definition(self, name: str) -> ir.Formula | Typed:
        if name in self.def_values:
            return self.def_values[name]
        declaration = self.defs[name]
        if name in self.in_progress:
            raise TypeMismatchError(
                declaration.name_span, f"'{name}' is defined in terms of itself"
            )
        self.in_progress.add(name)
        try:
            value = self._resolve(declaration.value)
        finally:
            self.in_progress.discard(name)
        if isinstance(value, ir.PREDICATE_TYPES):
            value = _named(value, name)
        self.def_values[name] = value
        return value

    def _top_formula(self, name: str, everywhere: SourceSpan, required: bool):
        if name not in self.defs:
            if required:
                self.errors.append(MissionError(
                    everywhere, "the mission has no formula: add `spec := ...`"
                ))
            return None
        value = self.def_values.get(name)
        if value is None:
            return None
        if isinstance(value, Typed):
            self.errors.append(TypeMismatchError(
                self.defs[name].value.span, f"`{name}` must be a formula, not a number"
            ))
            return None
        return value

    def formula(self, node: s.Node) -> ir.Formula:
        value = self._resolve(node)
        if isinstance(value, Typed):
            raise TypeMismatchError(
                node.span, "expected a formula (a comparison or membership), found a number"
            )
        return value

    def _resolve(self, node: s.Node) -> ir.Formula | Typed:
        if isinstance(node, s.Bool):
            return ir.TrueF() if node.value else ir.FalseF()
        if isinstance(node, s.BinaryOp) and node.op in {"and", "or", "->"}:
            lhs, rhs = self.formula(node.lhs), self.formula(node.rhs)
            if node.op == "->":
                return ir.Implies(lhs, rhs)
            cls = ir.And if node.op == "and" else ir.Or
            return cls(_flatten(cls, lhs) + _flatten(cls, rhs))
        if isinstance(node, s.UnaryOp) and node.op == "not":
            return ir.Not(self.formula(node.arg))
        if isinstance(node, s.Temporal):
            return self._temporal(node)
        if isinstance(node, s.Comparison):
            return self._comparison(node)
        if isinstance(node, s.Membership):
            return self._membership(node)
        if isinstance(node, s.Name) and node.name in self.defs:
            return self._definition(node.name)
        return self._expr(node)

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
        lo = self._quantity(node.lo, TIME, f"the lower bound of the `{op}` interval")
        hi = self._quantity(node.hi, TIME, f"the upper bound of the `{op}` interval")
        if lo < 0:
            raise IntervalError(node.lo.span, f"the `{op}` interval starts before 0 s")
        if lo > hi:
            raise IntervalError(
                node.span,
                f"the `{op}` interval [{_number_text(lo)} s, {_number_text(hi)} s] has its "
                "lower bound after its upper bound",
            )
        self._check_grid(lo, node.lo.span, f"the lower bound of the `{op}` interval")
        self._check_grid(hi, node.hi.span, f"the upper bound of the `{op}` interval")
        return ir.TimeInterval(lo, hi)

    def _check_grid(self, value: float, span: SourceSpan, what: str) -> None:
        steps = value / self.step
        if abs(steps - round(steps)) > GRID_TOLERANCE * max(1.0, abs(steps)):
            below = math.floor(steps) * self.step
            above = math.ceil(steps) * self.step
            raise IntervalError(
                span,
                f"{what} ({_number_text(value)} s) is not on the {_number_text(self.step)} s "
                f"sample grid; the nearest valid values are {_number_text(round(below, 9))} s "
                f"and {_number_text(round(above, 9))} s",
            )

    def _scale(self, node: s.Node | None, dimension: Dimension | None) -> float:
        if node is None:
            return 1.0
        value = self._number(node)
        want = dimension or DIMENSIONLESS
        if value.dimension not in (want, None) and not (
            value.dimension == DIMENSIONLESS and want == DIMENSIONLESS
        ):
            raise UnitMismatchError(
                node.span,
                f"the scale must be in the unit of what it scales ({want.describe()}), "
                f"not {value.dimension.describe()}",
            )
        if value.value <= 0:
            raise UnitMismatchError(node.span, "the scale must be > 0")
        return value.value

    def _comparison(self, node: s.Comparison) -> ir.Compare:
        lhs, rhs = self._expr(node.lhs), self._expr(node.rhs)
        dimension = self._compatible(lhs, rhs, node)
        lhs, rhs = _give_zero(lhs, dimension), _give_zero(rhs, dimension)
        op = ">=" if node.op in {">=", ">"} else "<="
        return ir.Compare(lhs.expr, op, rhs.expr, self._scale(node.scale, dimension),
                          span=node.span)

    def _membership(self, node: s.Membership) -> ir.Formula:
        value = self._expr(node.expr)
        if isinstance(node.target, s.RangeSyntax):
            lo, hi = self._expr(node.target.lo), self._expr(node.target.hi)
            dimension = self._compatible(value, lo, node)
            dimension = self._compatible(Typed(value.expr, dimension, value.width), hi, node)
            lo, hi = _give_zero(lo, dimension), _give_zero(hi, dimension)
            return ir.InRange(value.expr, lo.expr, hi.expr, self._scale(node.scale, dimension),
                              span=node.span)
        region = node.target.name
        if region not in self.regions:
            raise self._unknown(region, node.target.span, "region", self.regions)
        if value.width != self.dimension or value.dimension not in (LENGTH, None):
            raise TypeMismatchError(
                node.expr.span,
                f"only a position (a {self.dimension}-vector of lengths) can be in a region",
            )
        predicate = ir.InRegion(value.expr, region, self._scale(node.scale, LENGTH),
                                span=node.span)
        return ir.Not(predicate) if node.outside else predicate

    def _compatible(self, lhs: Typed, rhs: Typed, node) -> Dimension | None:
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
                _span_of(node, "rhs"),
                f"this number needs a unit: the other side is {lhs.dimension.describe()} "
                f"(e.g. {_example_unit(lhs.dimension)})",
            )
        if lhs.dimension == DIMENSIONLESS:
            raise UnitMismatchError(
                _span_of(node, "lhs"),
                f"this number needs a unit: the other side is {rhs.dimension.describe()} "
                f"(e.g. {_example_unit(rhs.dimension)})",
            )
        raise UnitMismatchError(
            node.span,
            f"cannot compare {lhs.dimension.describe()} with {rhs.dimension.describe()}",
        )

    # -- arithmetic -------------------------------------------------------------------
    def _expr(self, node: s.Node) -> Typed:
        if isinstance(node, s.Number):
            quantity = self._number(node)
            return Typed(ir.Const(quantity.value, quantity.dimension or DIMENSIONLESS),
                         quantity.dimension, 1)
        if isinstance(node, s.Name):
            return self._name_expr(node)
        if isinstance(node, s.Attribute):
            base = self._expr(node.base)
            if not isinstance(base.expr, ir.SignalRef) or base.width not in (2, 3):
                raise TypeMismatchError(node.span, f"`.{node.attribute}` needs a vector signal")
            if (node.attribute not in AXES or base.expr.component is not None
                    or AXES[node.attribute] >= base.width):
                raise UnknownNameError(node.span, f"unknown component `.{node.attribute}`; "
                                       "use .x, .y or .z")
            return Typed(ir.SignalRef(base.expr.name, AXES[node.attribute]), base.dimension, 1)
        if isinstance(node, s.IndexOp):
            return self._index(node)
        if isinstance(node, s.UnaryOp) and node.op == "-":
            inner = self._expr(node.arg)
            return Typed(ir.Negate(inner.expr), inner.dimension, inner.width)
        if isinstance(node, s.BinaryOp) and node.op in "+-*/":
            return self._binary(node)
        if isinstance(node, s.CallOp):
            return self._call(node)
        if isinstance(node, s.Bool | s.Comparison | s.Membership | s.Temporal | s.BinaryOp
                      | s.UnaryOp):
            raise TypeMismatchError(node.span, "expected a number here, found a formula")
        raise TypeMismatchError(node.span, "expected a number here")

    def _name_expr(self, node: s.Name) -> Typed:
        name = node.name
        if name in self.defs:
            value = self._definition(name)
            if not isinstance(value, Typed):
                raise TypeMismatchError(node.span, f"'{name}' is a formula, not a number")
            return value
        if name in self.params:
            quantity = self._number(node)
            return Typed(ir.Const(quantity.value, quantity.dimension or DIMENSIONLESS),
                         quantity.dimension, 1)
        if name in self.signals:
            kind = self.signals[name]
            width = kind.width
            if width == ROTORS:
                if self.rotor_count == 0:
                    raise UnknownNameError(
                        node.span, f"'{name}' needs a vehicle with rotors (a `vehicle` line)"
                    )
                width = self.rotor_count
            return Typed(ir.SignalRef(name), kind.dimension, width)
        if name in self.regions:
            raise TypeMismatchError(
                node.span, f"'{name}' is a region: write `position in {name}`"
            )
        known = {**self.defs, **self.params, **self.signals}
        raise self._unknown(name, node.span, "name", known)

    def _index(self, node: s.IndexOp) -> Typed:
        base = self._expr(node.base)
        if not isinstance(base.expr, ir.SignalRef) or base.expr.component is not None:
            raise TypeMismatchError(node.span, "only a vector signal can be indexed")
        index = self._number(node.index)
        if index.dimension not in (DIMENSIONLESS, None) or index.value != int(index.value):
            raise TypeMismatchError(node.index.span, "an index must be a whole number")
        position = int(index.value)
        if not 1 <= position <= base.width:
            raise TypeMismatchError(
                node.index.span,
                f"index {position} is out of range: '{base.expr.name}' has entries 1 to "
                f"{base.width}",
            )
        return Typed(ir.SignalRef(base.expr.name, position - 1), base.dimension, 1)

    def _binary(self, node: s.BinaryOp) -> Typed:
        lhs, rhs = self._expr(node.lhs), self._expr(node.rhs)
        if lhs.width != rhs.width and 1 not in (lhs.width, rhs.width):
            raise TypeMismatchError(
                node.span, f"cannot combine a {lhs.width}-vector with a {rhs.width}-vector"
            )
        width = max(lhs.width, rhs.width)
        if node.op in "+-":
            dimension = _same_dimension(lhs.dimension, rhs.dimension, node, "add")
            lhs, rhs = _give_zero(lhs, dimension), _give_zero(rhs, dimension)
        else:
            dimension = _product_dimension(lhs.dimension, rhs.dimension, node.op)
        return Typed(ir.Binary(node.op, lhs.expr, rhs.expr), dimension, width)

    def _call(self, node: s.CallOp) -> Typed:
        function = node.function
        if function not in FUNCTIONS:
            raise UnknownNameError(
                node.span, f"unknown function '{function}'", _suggest(function, FUNCTIONS)
            )
        if len(node.args) != 1:
            raise TypeMismatchError(node.span, f"{function}() takes one argument")
        arg = self._expr(node.args[0])
        if function in {"wrap", "sin", "cos"} and arg.dimension not in (ANGLE, None):
            raise UnitMismatchError(
                node.args[0].span, f"{function}() needs an angle, not {arg.dimension.describe()}"
            )
        dimension: Dimension | None = arg.dimension
        width = arg.width
        if function in {"sin", "cos"}:
            dimension = DIMENSIONLESS
        elif function == "sqrt":
            dimension = _sqrt_dimension(arg.dimension, node)
        elif function == "norm":
            width = 1
        return Typed(ir.Call(function, (arg.expr,)), dimension, width)

    def _unknown(self, name: str, span: SourceSpan, what: str, known) -> UnknownNameError:
        return UnknownNameError(span, f"unknown {what} '{name}'", _suggest(name, known))

    def _check_horizon(self, spec: ir.Formula, horizon: float, step: float) -> None:
        needed = formula_horizon(spec, step)
        steps = round(horizon / step)
        if needed > steps:
            declaration = self.defs["spec"]
            self.errors.append(HorizonError(
                declaration.name_span,
                f"the formula looks {_number_text(round(needed * step, 9))} s ahead "
                f"({needed} steps) but the horizon is {_number_text(horizon)} s "
                f"({steps} steps); shorten its intervals or add `extend hold`",
            ))


# ----------------------------------------------------------------------------- small pieces


def _named(predicate: ir.Predicate, name: str) -> ir.Predicate:
    from dataclasses import replace

    return replace(predicate, name=name)


def _flatten(cls, formula: ir.Formula) -> tuple[ir.Formula, ...]:
    return formula.args if isinstance(formula, cls) else (formula,)


def _give_zero(typed: Typed, dimension: Dimension | None) -> Typed:
    """A bare 0 takes the dimension of what it is compared with."""
    if typed.dimension is None and isinstance(typed.expr, ir.Const) and dimension is not None:
        return Typed(ir.Const(typed.expr.value, dimension), dimension, typed.width)
    return typed


def _same_dimension(a: Dimension | None, b: Dimension | None, node, verb: str):
    if a is None:
        return b
    if b is None or a == b:
        return a
    raise UnitMismatchError(node.span, f"cannot {verb} {a.describe()} and {b.describe()}")


def _product_dimension(a: Dimension | None, b: Dimension | None, op: str) -> Dimension | None:
    if a is None or b is None:
        return None if op == "*" else a
    return a * b if op == "*" else a / b


def _sqrt_dimension(dimension: Dimension | None, node) -> Dimension | None:
    if dimension is None:
        return None
    exponents = (dimension.length, dimension.time, dimension.angle, dimension.mass)
    if any(e % 2 for e in exponents):
        raise UnitMismatchError(node.span, f"cannot take the square root of {dimension.describe()}")
    return Dimension(*(e // 2 for e in exponents))


def _mentions_objective(node: s.Node) -> bool:
    if isinstance(node, s.Name):
        return node.name in {"energy", "robustness"}
    return any(
        _mentions_objective(child)
        for child in (getattr(node, "lhs", None), getattr(node, "rhs", None),
                      getattr(node, "arg", None))
        if child is not None
    )


def _span_of(node, side: str) -> SourceSpan:
    child = getattr(node, side, None)
    return child.span if child is not None and hasattr(child, "span") else node.span


def _check_polytope(normals, offsets, span: SourceSpan, what: str) -> None:
    """A polytope must have an interior: a positive inscribed margin."""
    if deepest_margin(np.array(normals), np.array(offsets)) <= 1e-9:
        raise RegionError(span, f"{what} is empty: its faces enclose no volume")


def _suggest(name: str, known) -> str | None:
    matches = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    return f"did you mean '{matches[0]}'?" if matches else None


def _example_unit(dimension: Dimension) -> str:
    text = format_quantity(1.0, dimension)
    return text.split(" ", 1)[1] if " " in text else "(no unit)"


def _number_text(value: float) -> str:
    return f"{value:g}"
