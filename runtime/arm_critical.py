"""The monitor's critical set of an articulated vehicle's mission: what the event monitor can
score from the base's state alone.

`monitor.CriticalSet.from_mission` reads conjunctions of ``position in/outside R`` of the
CoM or of a frame fixed to the body. For an arm mission this keeps those terms on the root
link (``position`` is the root link's origin, a root frame's offset is from it), adds a
bound on one coordinate of the root's position (``position.z >= z_head``) as the one-face
polytope it is, and leaves out what moves with the arm (``tool.position outside behind``:
the monitor sees no joint angles) and any other predicate. What it leaves out is named
(`ArmCriticalSet.skipped`) and said in the flight's summary; the flown mission robustness
still scores every term.
"""

from __future__ import annotations

from dataclasses import dataclass

from stlmission.compiler import ir
from stlmission.compiler.compiled import CompiledMission
from stlmission.runtime.monitor import CriticalSet, CriticalTerm, conjuncts

__all__ = ["ArmCriticalSet", "arm_critical_set"]


@dataclass(frozen=True)
class ArmCriticalSet:
    """The monitored terms (``critical``) and the names (or kinds) of those left out."""

    critical: CriticalSet
    skipped: tuple[str, ...]


def arm_critical_set(mission: CompiledMission) -> ArmCriticalSet:
    """The critical set of the module docstring.

    Raises:
        ValueError: The mission declares no ``critical :=`` formula, or none of its terms
            can be scored from the base's state.
    """
    formula = mission.critical
    if formula is None:
        raise ValueError(f"{mission.path}: the mission declares no 'critical :=' formula, "
                         "which the monitor needs")
    terms: list[CriticalTerm] = []
    skipped: list[str] = []
    for f in conjuncts(formula):
        term = _term(f, mission)
        if term is None:
            skipped.append(_name(f))
        else:
            terms.append(term)
    if not terms:
        raise ValueError(f"{mission.path}: critical: no term can be monitored from the base's "
                         f"state (left out: {', '.join(skipped)})")
    return ArmCriticalSet(CriticalSet(terms), tuple(skipped))


def _term(f: ir.Formula, mission: CompiledMission) -> CriticalTerm | None:
    """The monitored term of one predicate, None when it cannot be."""
    inside = not isinstance(f, ir.Not)
    predicate = f.arg if isinstance(f, ir.Not) else f
    if isinstance(predicate, ir.InRegion) and _root_point(predicate.expr):
        expr = predicate.expr
        assert isinstance(expr, ir.SignalRef)
        offset = None if expr.frame is None else expr.frame.offset
        return CriticalTerm(mission.regions[predicate.region], inside, predicate.scale, offset)
    if inside and isinstance(predicate, ir.Compare):
        return _coordinate_bound(predicate)
    return None


def _root_point(expr: ir.Expr) -> bool:
    """The whole position of the root link's origin or of a frame fixed to it."""
    return (isinstance(expr, ir.SignalRef) and expr.name == "position"
            and expr.component is None and not isinstance(expr.frame, ir.ArmPoint))


def _coordinate_bound(f: ir.Compare) -> CriticalTerm | None:
    """``position.x|y|z >= c`` or ``<= c`` (either side) as a one-face world polytope."""
    lhs, rhs, op = f.lhs, f.rhs, f.op
    if isinstance(lhs, ir.Const) and isinstance(rhs, ir.SignalRef):
        lhs, rhs, op = rhs, lhs, {">=": "<=", "<=": ">="}.get(op, op)
    if not (isinstance(lhs, ir.SignalRef) and lhs.name == "position" and lhs.frame is None
            and lhs.component in (0, 1, 2) and isinstance(rhs, ir.Const)
            and isinstance(rhs.value, int | float) and op in (">=", "<=")):
        return None
    sign = -1.0 if op == ">=" else 1.0  # p_k >= c is -p_k <= -c
    normal = [0.0, 0.0, 0.0]
    normal[lhs.component] = sign
    region = ir.Region(f.name or f"position bound {lhs.component}",
                       ir.Polytope((tuple(normal),), (sign * float(rhs.value),)))  # type: ignore[arg-type]
    return CriticalTerm(region, True, f.scale)


def _name(f: ir.Formula) -> str:
    """A left-out term as written (``tool.position outside behind``), or its name."""
    predicate = f.arg if isinstance(f, ir.Not) else f
    if isinstance(predicate, ir.InRegion) and isinstance(predicate.expr, ir.SignalRef):
        expr = predicate.expr
        point = f"{expr.frame.name}.{expr.name}" if expr.frame is not None else expr.name
        return f"{point} {'outside' if isinstance(f, ir.Not) else 'in'} {predicate.region}"
    return getattr(predicate, "name", None) or type(predicate).__name__
