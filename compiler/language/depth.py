"""The nesting check: a formula or expression deeper than `limits.MAX_DEPTH` is an error at
its first too-deep operator, found without recursion (the backends recurse, and the limit
keeps them within Python's recursion limit)."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator

from stlmission.compiler.language import syntax as s
from stlmission.compiler.language.errors import FormulaDepthError, SourceSpan
from stlmission.compiler.language.limits import MAX_DEPTH

# The nodes that make a level: operators, predicates and `when` blocks, as
# `walk.formula_depth` counts the IR; numbers, names and a signal's component
# (`position.x`, `rotor_speed[1]`) are leaves.
_LEVELS = (
    s.BinaryOp, s.Connective, s.UnaryOp, s.CallOp, s.Attribute, s.IndexOp, s.Comparison,
    s.Membership, s.Temporal, s.WhenBlock,
)


def _is_level(node: object) -> bool:
    if isinstance(node, s.Attribute | s.IndexOp):
        return not isinstance(node.base, s.Name)
    return isinstance(node, _LEVELS)


def check_depth(parsed: object, limit: int = MAX_DEPTH) -> None:
    """An error if anything in ``parsed`` (a syntax node or a list of declarations) nests
    more than ``limit`` levels deep."""
    roots = parsed if isinstance(parsed, list) else [parsed]
    for root in roots:
        deepest, first = _deepest(root, limit)
        if first is not None:
            what = "the `when` blocks (with what they hold) nest" \
                if isinstance(first, s.WhenBlock) else "the formula nests"
            raise FormulaDepthError(
                _head(first.span),
                f"{what} {deepest} levels deep; the limit is {limit}",
            )


def _deepest(root: object, limit: int) -> tuple[int, object | None]:
    """The greatest depth under ``root`` and the first node (by position) beyond
    ``limit``."""
    deepest, first = 0, None
    stack: list[tuple[object, int]] = [(root, 0)]
    while stack:
        node, depth = stack.pop()
        if _is_level(node):
            depth += 1
            deepest = max(deepest, depth)
            if depth == limit + 1 and (first is None or _before(node, first)):
                first = node
        stack.extend((child, depth) for child in _children(node))
    return deepest, first


def _children(node: object) -> Iterator[object]:
    for field in dataclasses.fields(node):
        value = getattr(node, field.name)
        items = value if isinstance(value, tuple) else (value,)
        for item in items:
            if dataclasses.is_dataclass(item) and not isinstance(item, SourceSpan):
                yield item


def _before(a, b) -> bool:
    return (a.span.line, a.span.column) < (b.span.line, b.span.column)


def _head(span: SourceSpan) -> SourceSpan:
    """The first character of ``span``: where the too-deep operator starts."""
    return SourceSpan(span.file, span.line, span.column, span.line, span.column + 1)
