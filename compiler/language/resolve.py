"""Surface syntax -> checked, compiled mission: ties the resolver's parts together.

Errors are collected per declaration and raised together, sorted by position.
"""

from __future__ import annotations

import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

from stlmission.compiler import ir
from stlmission.compiler.compiled import CompiledMission, compile_mission
from stlmission.compiler.language import syntax as s
from stlmission.compiler.language.constants import Constants
from stlmission.compiler.language.declarations import (
    RESERVED,
    Declarations,
    collect,
    load_declarations,
)
from stlmission.compiler.language.errors import (
    FormulaDepthError,
    IntervalError,
    MissionError,
    MissionFileError,
    SourceSpan,
    raise_collected,
)
from stlmission.compiler.language.expressions import Typed, VehicleSignalError
from stlmission.compiler.language.formulas import Formulas, check_grid, check_samples
from stlmission.compiler.language.geometry import Geometry
from stlmission.compiler.language.limits import MAX_DEPTH
from stlmission.compiler.language.plan_block import PlanBlock
from stlmission.compiler.language.source_files import check_regular_file
from stlmission.compiler.language.units import TIME
from stlmission.compiler.language.vehicle_frames import VehicleFrames
from stlmission.compiler.semantics.signals import (
    PLAIN_SIGNAL,
    PLANNED_KINDS,
    VEHICLE_SIGNALS,
    SignalKind,
    VehicleKindError,
    kind_signals,
)
from stlmission.compiler.vehicles.files import load_vehicle_file, read_vehicle_bytes
from stlmission.compiler.vehicles.multirotor import VehicleError
from stlmission.compiler.walk import formula_depth

if TYPE_CHECKING:
    from stlmission.compiler.vehicles.kinematic import KinematicVehicle
    from stlmission.compiler.vehicles.multirotor import Vehicle

__all__ = ["RESERVED", "load_declarations", "resolve_formula", "resolve_mission"]

T = TypeVar("T")


def resolve_mission(
    declarations: list[s.Declaration],
    file: str,
    overrides: Mapping[str, str | float] | None = None,
    source_text: str = "",
) -> CompiledMission:
    """Check the declarations of one mission and compile it; ``file`` anchors the vehicle
    path. ``source_text`` is accepted for callers and not needed."""
    return _Mission(file, dict(overrides or {})).compile(declarations)


def resolve_formula(
    node: s.Node, signals: list[str] | tuple[str, ...], step: float
) -> ir.Formula:
    """Resolve a lone formula over plain dimensionless signals."""
    plain = {name: PLAIN_SIGNAL for name in signals}
    return Formulas(Constants({}, {}), {}, {}, plain, step).formula(node)


@dataclass
class _VehicleScope:
    """What the vehicle file tells the front end: its signals and space."""

    signals: dict[str, SignalKind] = field(default_factory=lambda: dict(VEHICLE_SIGNALS))
    vehicle: Vehicle | KinematicVehicle | None = None  # read once (`vehicles.files`)
    kind: str = "multirotor"  # the vehicle file's `kind`
    dimension: int = 3  # of the space the vehicle moves in: 2 (planar) or 3
    rotor_count: int = 0
    # the `vehicle` line names a file that did not load (already an error): what depends
    # on the vehicle (rotor signals, its frames and joints) is not reported again
    failed: bool = False


def _vehicle_scope(file: str, declaration: s.VehicleDecl | None,
                   errors: list[MissionError]) -> _VehicleScope:
    scope = _VehicleScope()
    if declaration is None:
        return scope
    path = Path(file).parent / declaration.path
    try:
        if path.exists():  # a missing file is the OSError below
            check_regular_file(path, declaration.path, declaration.span, "a vehicle file")
        scope.vehicle = load_vehicle_file(path)
    except MissionFileError as error:
        errors.append(error)
        return _failed(scope)
    except (tomllib.TOMLDecodeError, VehicleError) as error:
        errors.append(MissionFileError(declaration.span, f"vehicle file: {error}"))
        return _failed(scope, path)
    except (OSError, ValueError):  # ValueError: a NUL byte in the path
        errors.append(MissionFileError(
            declaration.span, f"cannot read the vehicle file '{declaration.path}'"
        ))
        return _failed(scope)
    scope.kind = scope.vehicle.kind
    if scope.kind in PLANNED_KINDS:
        scope.signals, scope.dimension = kind_signals(
            scope.kind, {"dimension": scope.vehicle.dimension}, str(path))
    else:
        scope.rotor_count = len(scope.vehicle.rotors)
    return scope


def _failed(scope: _VehicleScope, path: Path | None = None) -> _VehicleScope:
    """``scope`` of a vehicle file that did not load (``path``: one that was read); with the
    signals of its `kind` when it names a kinematic one, so they are not unknown names."""
    scope.failed = True
    try:
        document = tomllib.loads(read_vehicle_bytes(path, str(path), "a vehicle file")
                                 .decode()) if path is not None else {}
        kind = document.get("kind")
        if kind in PLANNED_KINDS:
            scope.signals, scope.dimension = kind_signals(kind, document, str(path))
            scope.kind = kind
    except (OSError, ValueError, VehicleError, VehicleKindError, tomllib.TOMLDecodeError):
        pass  # the vehicle's error is reported; the scope stays a multirotor's
    return scope


@dataclass
class _Mission:
    """One resolution of a mission file; ``errors`` collects one error per declaration."""

    file: str
    overrides: dict[str, str | float]
    errors: list[MissionError] = field(default_factory=list)

    def compile(self, items: list[s.Declaration]) -> CompiledMission:
        found = collect(items, self.overrides, self.errors)
        singles = found.singles
        everywhere = SourceSpan(self.file, 1, 1, 1, 2)
        constants = Constants(found.params, self.overrides)

        mission = singles.get("mission")
        name = mission.name if mission is not None else Path(self.file).stem
        horizon = self._time_setting(constants, singles.get("horizon"), "horizon", everywhere)
        step = self._time_setting(constants, singles.get("step"), "step", everywhere)
        if horizon is not None and step is not None:
            # raised at once rather than collected, as the front end always has
            check_samples(horizon, step, singles["horizon"].value.span)
            check_grid(horizon, step, singles["horizon"].value.span, "the horizon")
        vehicle_declaration = singles.get("vehicle")
        vehicle = _vehicle_scope(self.file, vehicle_declaration, self.errors)

        geometry = Geometry(constants, found.frames, found.regions, vehicle.dimension)
        # without a valid horizon and step (already an error) intervals meet a 0.1 s grid
        grid = step if horizon is not None and step is not None else 0.1
        formulas = Formulas(constants, found.defs, found.regions, vehicle.signals, grid,
                            vehicle.dimension, vehicle.rotor_count,
                            VehicleFrames.of(vehicle.vehicle, frozenset(found.frames)))
        params = self._each(found.params, constants.param_ir)
        frames = self._each(found.frames, geometry.frame)
        regions = self._each(found.regions, geometry.region)
        definitions = self._definitions(found, formulas)
        uncertainties = self._guard(lambda: geometry.uncertainties(found.uncertainties)) or ()
        start = self._guard(lambda: geometry.start(singles.get("start")))
        plan = self._guard(lambda: PlanBlock(constants).plan(singles.get("plan")))

        spec = formulas.top_formula("spec", everywhere, True, self.errors)
        critical = formulas.top_formula("critical", everywhere, False, self.errors)
        extend_hold = "extend" in singles
        if spec is not None and horizon is not None and step is not None and not extend_hold:
            error = formulas.check_horizon(spec, horizon)
            if error is not None:
                self.errors.append(error)
        if vehicle.failed:  # they would blame a vehicle that was never read
            self.errors[:] = [e for e in self.errors if not isinstance(e, VehicleSignalError)]
        raise_collected(self.errors)
        return compile_mission(ir.Mission(
            name=name,
            horizon=horizon,
            step=step,
            spec=spec,
            vehicle=vehicle_declaration.path if vehicle_declaration is not None else None,
            extend_hold=extend_hold,
            params=params,
            frames=frames,
            regions=regions,
            definitions=definitions,
            critical=critical,
            uncertainties=uncertainties,
            start=start,
            plan=plan or ir.PlanSpec(),
            source=self.file,
            rotor_count=vehicle.rotor_count,
            vehicle_kind=vehicle.kind,
            dimension=vehicle.dimension,
        ), vehicle.vehicle)

    def _time_setting(self, constants: Constants, declaration: s.HorizonDecl | s.StepDecl | None,
                      what: str, everywhere: SourceSpan) -> float | None:
        if declaration is None:
            self.errors.append(MissionError(everywhere, f"the mission has no `{what}`"))
            return None
        value = self._guard(lambda: constants.quantity(declaration.value, TIME, f"the {what}"))
        if value is None:
            return None
        if value <= 0:
            self.errors.append(IntervalError(declaration.value.span, f"the {what} must be > 0"))
            return None
        return value

    def _definitions(self, found: Declarations, formulas: Formulas
                     ) -> tuple[ir.Definition, ...]:
        """Every named formula but ``spec`` and ``critical``, each resolved once."""
        definitions: list[ir.Definition] = []
        too_deep = False
        for name in found.defs:
            try:
                value = self._guard(lambda n=name: formulas.definition(n))
            except RecursionError:  # a chain of names, each shallow, too deep together
                if not any(isinstance(e, FormulaDepthError) for e in self.errors):
                    self.errors.append(_too_deep(found.defs[name].name_span, name))
                continue
            is_formula = value is not None and not isinstance(value, Typed)
            # shallow in the text, too deep with the definitions it names put in; the
            # first such name is reported, the names built on it would repeat it
            if is_formula and not too_deep and formula_depth(value) > MAX_DEPTH:
                self.errors.append(
                    _too_deep(found.defs[name].name_span, name, formula_depth(value)))
                too_deep = True
            if is_formula and name not in {"spec", "critical"}:
                definitions.append(ir.Definition(name, value))
        return tuple(definitions)

    def _each(self, table: Mapping[str, s.Declaration], build: Callable[[str], T]
              ) -> tuple[T, ...]:
        built: list[T] = []
        for name in table:
            try:
                value = self._guard(lambda n=name: build(n))
            except RecursionError:  # params defined through a very long chain of params
                # the rest would follow the same chain again, each as deep
                self.errors.append(_too_deep(table[name].name_span, name))
                break
            if value is not None:
                built.append(value)
        return tuple(built)

    def _guard(self, build: Callable[[], T]) -> T | None:
        try:
            return build()
        except MissionError as error:
            self.errors.append(error)
            return None


def _too_deep(span: SourceSpan, name: str, depth: int | None = None) -> FormulaDepthError:
    """The error for a name whose value, with the names it uses put in, nests ``depth``
    levels (None: so deep that resolving it ran out of Python's recursion limit)."""
    if depth is None:
        return FormulaDepthError(
            span, f"'{name}' is defined through a chain of names too long to follow; "
            f"shorten it (formulas may nest {MAX_DEPTH} levels)",
        )
    return FormulaDepthError(
        span, f"'{name}' nests {depth} levels deep with the names it uses; the limit is "
        f"{MAX_DEPTH}",
    )
