"""Read-only walks over the IR: the predicates and signals a formula uses."""

from __future__ import annotations

from collections.abc import Iterator

from stlmission.compiler import ir


def subformulas(f: ir.Formula) -> Iterator[ir.Formula]:
    """Every node of a formula, parents before children."""
    yield f
    if isinstance(f, ir.And | ir.Or):
        for arg in f.args:
            yield from subformulas(arg)
    elif isinstance(f, ir.Not | ir.Next | ir.Always | ir.Eventually):
        yield from subformulas(f.arg)
    elif isinstance(f, ir.Until | ir.Release | ir.Implies):
        yield from subformulas(f.lhs)
        yield from subformulas(f.rhs)


def predicates(f: ir.Formula) -> list[ir.Predicate]:
    return [g for g in subformulas(f) if isinstance(g, ir.PREDICATE_TYPES)]


def expressions(e: ir.Expr) -> Iterator[ir.Expr]:
    yield e
    if isinstance(e, ir.Binary):
        yield from expressions(e.lhs)
        yield from expressions(e.rhs)
    elif isinstance(e, ir.Negate):
        yield from expressions(e.arg)
    elif isinstance(e, ir.Call):
        for arg in e.args:
            yield from expressions(arg)


def predicate_expressions(p: ir.Predicate) -> tuple[ir.Expr, ...]:
    if isinstance(p, ir.Compare):
        return (p.lhs, p.rhs)
    if isinstance(p, ir.InRange):
        return (p.expr, p.lo, p.hi)
    return (p.expr,)


def signal_names(f: ir.Formula) -> set[str]:
    """Names of the signals a formula reads."""
    return {
        e.name
        for p in predicates(f)
        for root in predicate_expressions(p)
        for e in expressions(root)
        if isinstance(e, ir.SignalRef)
    }
