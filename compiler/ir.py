"""The mission IR: small, typed and immutable.

Expressions (`Expr`) are arithmetic over signals with every constant in SI units.
Formulas (`Formula`) are STL over predicates. Intervals are `TimeInterval` (seconds) as
the front end writes them and `StepInterval` (sample indices) after normalisation; the
backends only accept steps. Source positions are carried for messages but never take
part in equality, so ``parse(print(ir)) == ir``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from stlmission.compiler.language.errors import SourceSpan
from stlmission.compiler.language.units import Dimension

# ----------------------------------------------------------------------------- expressions


@dataclass(frozen=True, slots=True)
class Const:
    """A constant in SI units; ``dimension`` is kept for printing and checking."""

    value: float
    dimension: Dimension


@dataclass(frozen=True, slots=True)
class BodyPoint:
    """A frame of the vehicle's rigid body (``tool`` in ``tool.position``): its name and
    its origin's offset [m] from the centre of mass in body axes (x forward, y left, z up),
    as the vehicle file gives it."""

    name: str
    offset: tuple[float, float, float]


# What a frame's signal is computed from: world position p + R(eta) offset, world velocity
# v + R(eta) (omega x offset), omega the body angular velocity.
FRAME_SIGNAL_READS = {
    "position": ("position", "euler"),
    "velocity": ("velocity", "euler", "angular_velocity"),
}


@dataclass(frozen=True, slots=True)
class ArmLink:
    """One revolute joint on the way from an articulated vehicle's root link to a frame on
    its arm: the joint's name (its angle is the signal ``joint.NAME``), its frame in the
    previous joint's frame (the root link's for the first): ``rotation`` (9, row-major) and
    ``translation`` [m], and its unit ``axis`` in its own frame."""

    joint: str
    rotation: tuple[float, ...]
    translation: tuple[float, float, float]
    axis: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class ArmPoint:
    """A frame on an articulated vehicle's arm (``tool`` in ``tool.position``): it moves
    with the joint angles. ``chain`` are the joints from the root link to the frame's
    link, ``offset`` [m] the frame's origin in the last joint's frame."""

    name: str
    chain: tuple[ArmLink, ...]
    offset: tuple[float, float, float]

    def reads(self, signal: str) -> tuple[str, ...]:
        """The vehicle signals frame signal ``signal`` (position or velocity) reads."""
        angles = tuple(f"joint.{link.joint}" for link in self.chain)
        if signal == "position":
            return ("position", "euler", *angles)
        rates = tuple(f"{angle}.rate" for angle in angles)
        return ("velocity", "euler", "angular_velocity", *angles, *rates)


@dataclass(frozen=True, slots=True)
class SignalRef:
    """A signal of the vehicle (or a plain monitored signal); ``component`` selects one
    entry of a vector signal: 0..2 for x, y, z, or a rotor index 0..N_p-1. With ``frame``
    the signal (``position`` or ``velocity``, world axes) is that of a point of the body
    rather than of the centre of mass."""

    name: str
    component: int | None = None
    frame: BodyPoint | ArmPoint | None = None

    @property
    def reads(self) -> tuple[str, ...]:
        """The vehicle signals this one is computed from (itself, for a CoM signal)."""
        if self.frame is None:
            return (self.name,)
        if isinstance(self.frame, ArmPoint):
            return self.frame.reads(self.name)
        return FRAME_SIGNAL_READS[self.name]


@dataclass(frozen=True, slots=True)
class Binary:
    """``lhs op rhs`` with op one of + - * /."""

    op: str
    lhs: Expr
    rhs: Expr


@dataclass(frozen=True, slots=True)
class Negate:
    arg: Expr


@dataclass(frozen=True, slots=True)
class Call:
    """A pointwise function: abs, wrap (angle into (-pi, pi]), sqrt, norm, sin, cos."""

    function: str
    args: tuple[Expr, ...]


Expr = Const | SignalRef | Binary | Negate | Call

# ----------------------------------------------------------------------------- intervals


@dataclass(frozen=True, slots=True)
class TimeInterval:
    """A closed time interval [lo, hi] in seconds, as written in the mission."""

    lo: float
    hi: float


@dataclass(frozen=True, slots=True)
class StepInterval:
    """A closed interval [lo, hi] of sample steps (lo, hi >= 0)."""

    lo: int
    hi: int


Interval = TimeInterval | StepInterval

# ----------------------------------------------------------------------------- predicates


@dataclass(frozen=True, slots=True)
class Compare:
    """``lhs >= rhs`` or ``lhs <= rhs`` (strict forms mean the same for robustness).

    Robustness: (lhs - rhs) / scale for >=, (rhs - lhs) / scale for <=; a vector side is
    compared componentwise and the minimum taken.
    """

    lhs: Expr
    op: str
    rhs: Expr
    scale: float = 1.0
    name: str | None = None
    span: SourceSpan | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class InRange:
    """``expr in [lo, hi]``: robustness min(expr - lo, hi - expr) / scale, componentwise."""

    expr: Expr
    lo: Expr
    hi: Expr
    scale: float = 1.0
    name: str | None = None
    span: SourceSpan | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class InRegion:
    """``expr in region`` for a 3-vector: signed distance to the faces, positive inside,
    in metres divided by ``scale``. ``outside`` is ``Not(InRegion(...))``."""

    expr: Expr
    region: str
    scale: float = 1.0
    name: str | None = None
    span: SourceSpan | None = field(default=None, compare=False, repr=False)


Predicate = Compare | InRange | InRegion

# ----------------------------------------------------------------------------- formulas


@dataclass(frozen=True, slots=True)
class TrueF:
    pass


@dataclass(frozen=True, slots=True)
class FalseF:
    pass


@dataclass(frozen=True, slots=True)
class Not:
    arg: Formula


@dataclass(frozen=True, slots=True)
class And:
    args: tuple[Formula, ...]


@dataclass(frozen=True, slots=True)
class Or:
    args: tuple[Formula, ...]


@dataclass(frozen=True, slots=True)
class Implies:
    lhs: Formula
    rhs: Formula


@dataclass(frozen=True, slots=True)
class Always:
    interval: Interval
    arg: Formula


@dataclass(frozen=True, slots=True)
class Eventually:
    interval: Interval
    arg: Formula


@dataclass(frozen=True, slots=True)
class Until:
    """``lhs until[a, b] rhs``: max over k' in [k+a, k+b] of min(rhs(k'), min over
    k'' in [k, k'] of lhs(k'')) (the inclusive window of the paper)."""

    interval: Interval
    lhs: Formula
    rhs: Formula


@dataclass(frozen=True, slots=True)
class Release:
    """The dual of until, produced by negation normal form: ``not (a until b)`` is
    ``(not a) release (not b)``: min over k' in [k+a, k+b] of max(rhs(k'), max over
    k'' in [k, k'] of lhs(k''))."""

    interval: Interval
    lhs: Formula
    rhs: Formula


@dataclass(frozen=True, slots=True)
class Next:
    """The value one sample step later."""

    arg: Formula


Formula = (
    TrueF | FalseF | Not | And | Or | Implies | Always | Eventually | Until | Release | Next
    | Predicate
)

PREDICATE_TYPES = (Compare, InRange, InRegion)

# ----------------------------------------------------------------------------- declarations


@dataclass(frozen=True, slots=True)
class Param:
    """A named number (SI value and dimension) or a choice among names."""

    name: str
    value: float | str
    dimension: Dimension | None = None
    choices: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class Frame:
    """A named frame: origin [m] and roll, pitch, yaw [rad] (ZYX) in the world frame."""

    name: str
    position: tuple[float, float, float]
    rpy: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class FrameUncertainty:
    """A Gaussian pose of a frame: position [m] and roll, pitch, yaw [rad] drawn
    independently per axis with these means (world frame; the nominal pose where not
    given) and variances [m^2], [rad^2]. Risk analysis samples it."""

    frame: str
    position_mean: tuple[float, float, float]
    position_variance: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy_mean: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy_variance: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class Box:
    """An axis-aligned box from ``lo`` to ``hi`` [m] (in its region's frame)."""

    lo: tuple[float, ...]  # 3 entries, or 2 for a planar mission
    hi: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class Polytope:
    """{p : normal_i . p <= offset_i for all i}; normals are unit vectors, offsets in m."""

    normals: tuple[tuple[float, float, float], ...]
    offsets: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class Region:
    name: str
    shape: Box | Polytope
    frame: str | None = None


@dataclass(frozen=True, slots=True)
class StartState:
    """The vehicle's initial pose: position [m] and roll, pitch, yaw [rad]; at rest."""

    position: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class PlanSpec:
    """The plan block: minimise energy_weight * energy - robustness, subject to
    robustness >= kappa; ``smoothing`` is lambda of the smooth method; ``options`` the
    planner options set by ``option NAME = VALUE`` lines, in their order."""

    energy_weight: float = 0.0
    kappa: float = 0.0
    smoothing: float = 10.0
    method: str = "exact"
    options: tuple[tuple[str, bool | int | float | str], ...] = ()


@dataclass(frozen=True, slots=True)
class Definition:
    """A named formula of the mission (``name := ...``), kept for per-predicate reports."""

    name: str
    formula: Formula


@dataclass(frozen=True, slots=True)
class Mission:
    """A checked mission. ``spec`` is the formula; ``critical`` its safety-critical part."""

    name: str
    horizon: float
    step: float
    spec: Formula
    vehicle: str | None = None
    extend_hold: bool = False
    params: tuple[Param, ...] = ()
    frames: tuple[Frame, ...] = ()
    regions: tuple[Region, ...] = ()
    definitions: tuple[Definition, ...] = ()
    critical: Formula | None = None
    uncertainties: tuple[FrameUncertainty, ...] = ()
    start: StartState | None = None
    plan: PlanSpec = PlanSpec()
    source: str = field(default="", compare=False, repr=False)
    rotor_count: int = field(default=0, compare=False, repr=False)
    # the vehicle file's `kind` (multirotor, or a `signals.PLANNED_KINDS` kinematic one)
    vehicle_kind: str = field(default="multirotor", compare=False, repr=False)
    dimension: int = field(default=3, compare=False, repr=False)

    @property
    def steps(self) -> int:
        """N: the trajectory has samples k = 0..N."""
        return round(self.horizon / self.step)

    def definition(self, name: str) -> Formula:
        for definition in self.definitions:
            if definition.name == name:
                return definition.formula
        raise KeyError(name)

    def region(self, name: str) -> Region:
        for region in self.regions:
            if region.name == name:
                return region
        raise KeyError(name)

    def frame(self, name: str) -> Frame:
        for frame in self.frames:
            if frame.name == name:
                return frame
        raise KeyError(name)

    def param(self, name: str) -> Param:
        for param in self.params:
            if param.name == name:
                return param
        raise KeyError(name)
