"""The surface syntax tree: what the text says, before names and units are resolved.

Built by `parse` from Lark's tree (which never leaves `parse`), consumed by `resolve`,
which turns it into the IR. Every node has the span of its text.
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
    name: str
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class BinaryOp:
    """Arithmetic (+ - * /) or logic (and, or, ->) between two operands."""

    op: str
    lhs: Node
    rhs: Node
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
    Number | Name | BinaryOp | UnaryOp | CallOp | Attribute | IndexOp | Bool | Comparison
    | Membership | Temporal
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


@dataclass(frozen=True, slots=True)
class Declaration:
    """One top-level statement. ``kind`` is the keyword (``param``, ``region``, ``def``,
    ...); ``name`` the declared name if any; ``value`` its syntax."""

    kind: str
    name: str | None
    value: object
    span: SourceSpan
    name_span: SourceSpan | None = None
    extra: object = None


@dataclass(frozen=True, slots=True)
class PlanItem:
    kind: str
    value: Node | str
    span: SourceSpan


@dataclass(frozen=True, slots=True)
class WhenBlock:
    """Declarations that count only when choice param ``choice`` equals ``value``."""

    choice: str
    value: str
    body: tuple[Declaration | WhenBlock, ...]
    span: SourceSpan
    value_span: SourceSpan
