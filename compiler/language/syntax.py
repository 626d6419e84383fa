"""The surface syntax tree: what the text says, before names and units are resolved.

One frozen class per expression node and per declaration kind, each with its span.
"""

from __future__ import annotations

from dataclasses import dataclass

from stlmission.compiler.language.errors import SourceSpan


@dataclass(frozen=True, slots=True)
class Number:
    value: float
    unit: str | None
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class Name:
    """A name; ``after_unit`` when it is written against a unit (``1 m/h``, ``2 N*ft``):
    then, if it names nothing, it is reported as an unknown unit."""

    name: str
    span: SourceSpan
    after_unit: bool = False


@dataclass(frozen=True, slots=True)
class BinaryOp:
    """Arithmetic (+ - * /) or implication (->) between two operands."""

    op: str
    lhs: Node
    rhs: Node
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class Connective:
    """``a and b and ...`` or ``a or b or ...``: one node for the whole chain."""

    op: str
    args: tuple[Node, ...]
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class UnaryOp:
    """'-' (negation of a number) or 'not'."""

    op: str
    arg: Node
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class CallOp:
    function: str
    args: tuple[Node, ...]
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class Attribute:
    base: Node
    attribute: str
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class IndexOp:
    base: Node
    index: Node
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class Bool:
    value: bool
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class RangeSyntax:
    lo: Node
    hi: Node
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class Comparison:
    lhs: Node
    op: str
    rhs: Node
    scale: Node | None
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class Membership:
    """``expr in [lo, hi]``, ``expr in region`` or ``expr outside region``."""

    expr: Node
    target: RangeSyntax | Name
    outside: bool
    scale: Node | None
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class Temporal:
    """always / eventually (one operand), until (two), next (one, no interval)."""

    op: str
    interval: RangeSyntax | None
    args: tuple[Node, ...]
    span: SourceSpan


Node = (
    Number | Name | BinaryOp | Connective | UnaryOp | CallOp | Attribute | IndexOp | Bool
    | Comparison | Membership | Temporal
)


@dataclass(frozen=True, slots=True)
class VectorSyntax:
    items: tuple[Node, ...]
    unit: str | None
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class BoxAxes:
    x: RangeSyntax
    y: RangeSyntax
    z: RangeSyntax | None  # None for a planar (2-D) region
    unit: str | None
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class BoxCorners:
    lo: VectorSyntax
    hi: VectorSyntax
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class BoxCenter:
    center: VectorSyntax
    size: VectorSyntax
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class Halfspace:
    normal: VectorSyntax
    offset: Node
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class PolytopeSyntax:
    halfspaces: tuple[Halfspace, ...]
    span: SourceSpan


Shape = BoxAxes | BoxCorners | BoxCenter | PolytopeSyntax


# ----------------------------------------------------------------------------- declarations


@dataclass(frozen=True, slots=True)
class MissionDecl:
    name: str
    span: SourceSpan
    name_span: SourceSpan


@dataclass(frozen=True, slots=True)
class VehicleDecl:
    path: str  # the vehicle file, relative to the mission file
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class HorizonDecl:
    value: Node
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class StepDecl:
    value: Node
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class ExtendDecl:
    """``extend hold``: the trajectory holds its last sample past the horizon."""

    span: SourceSpan


@dataclass(frozen=True, slots=True)
class IncludeDecl:
    path: str  # relative to the including file
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class ParamDecl:
    name: str
    value: Node
    span: SourceSpan
    name_span: SourceSpan


@dataclass(frozen=True, slots=True)
class ChoiceDecl:
    """``choice NAME = DEFAULT of {A, B, ...}``."""

    name: str
    default: str
    options: tuple[str, ...]
    span: SourceSpan
    name_span: SourceSpan
    default_span: SourceSpan


@dataclass(frozen=True, slots=True)
class FrameDecl:
    name: str
    position: VectorSyntax
    rpy: VectorSyntax | None
    span: SourceSpan
    name_span: SourceSpan


@dataclass(frozen=True, slots=True)
class RegionDecl:
    name: str
    shape: Shape
    frame: Name | None  # ``in FRAME``
    span: SourceSpan
    name_span: SourceSpan


@dataclass(frozen=True, slots=True)
class StartDecl:
    position: VectorSyntax
    rpy: VectorSyntax | None
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class UncertaintyDecl:
    """``uncertainty FRAME position|rpy [mean V] variance V``."""

    frame: str
    part: str  # "position" or "rpy"
    mean: VectorSyntax | None
    variance: VectorSyntax
    span: SourceSpan
    name_span: SourceSpan


@dataclass(frozen=True, slots=True)
class DefDecl:
    """``NAME := expr``: a named formula or number."""

    name: str
    value: Node
    span: SourceSpan
    name_span: SourceSpan


@dataclass(frozen=True, slots=True)
class Minimize:
    objective: Node
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class Kappa:
    """``robustness >= value``."""

    value: Node
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class Smoothing:
    value: Node
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class Method:
    method: str
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class OptionItem:
    """``option NAME = VALUE``; VALUE is a number, true/false or a bare name."""

    name: str
    value: Node
    span: SourceSpan
    name_span: SourceSpan


PlanItem = Minimize | Kappa | Smoothing | Method | OptionItem


@dataclass(frozen=True, slots=True)
class PlanDecl:
    items: tuple[PlanItem, ...]
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class WhenBlock:
    """Declarations that count only when choice param ``choice`` equals ``value``."""

    choice: str
    value: str
    body: tuple[Declaration, ...]
    span: SourceSpan
    value_span: SourceSpan


Declaration = (
    MissionDecl | VehicleDecl | HorizonDecl | StepDecl | ExtendDecl | IncludeDecl | ParamDecl
    | ChoiceDecl | FrameDecl | RegionDecl | StartDecl | UncertaintyDecl | DefDecl | PlanDecl
    | WhenBlock
)
