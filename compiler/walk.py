"""Walks over the IR: children, the windows at which a parent reads them, horizons, and
the predicates and signals a formula uses. Every pass and backend traverses with these."""

from __future__ import annotations

from collections.abc import Callable, Iterator

from stlmission.compiler import ir


def children(f: ir.Formula) -> tuple[ir.Formula, ...]:
    """The direct subformulas of ``f`` (none for a predicate or a constant)."""
    if isinstance(f, ir.And | ir.Or):
        return f.args
    if isinstance(f, ir.Not | ir.Next | ir.Always | ir.Eventually):
        return (f.arg,)
    if isinstance(f, ir.Until | ir.Release | ir.Implies):
        return (f.lhs, f.rhs)
    return ()


def map_children(f: ir.Formula, fn: Callable[[ir.Formula], ir.Formula]) -> ir.Formula:
    """``f`` with ``fn`` applied to each direct subformula (intervals kept)."""
    if isinstance(f, ir.And | ir.Or):
        return type(f)(tuple(fn(a) for a in f.args))
    if isinstance(f, ir.Not | ir.Next):
        return type(f)(fn(f.arg))
    if isinstance(f, ir.Always | ir.Eventually):
        return type(f)(f.interval, fn(f.arg))
    if isinstance(f, ir.Until | ir.Release):
        return type(f)(f.interval, fn(f.lhs), fn(f.rhs))
    if isinstance(f, ir.Implies):
        return ir.Implies(fn(f.lhs), fn(f.rhs))
    return f


def read_windows(f: ir.Formula) -> tuple[tuple[ir.Formula, int, int], ...]:
    """(child, lo, hi) for each direct subformula of a normalised ``f``: its value at k
    reads the child at the samples k + lo .. k + hi (steps)."""
    if isinstance(f, ir.Always | ir.Eventually):
        return ((f.arg, f.interval.lo, f.interval.hi),)
    if isinstance(f, ir.Until | ir.Release):
        return ((f.lhs, 0, f.interval.hi), (f.rhs, f.interval.lo, f.interval.hi))
    if isinstance(f, ir.Next):
        return ((f.arg, 1, 1),)
    return tuple((child, 0, 0) for child in children(f))


def formula_horizon(formula: ir.Formula, step: float) -> int:
    """Steps beyond k that the robustness at k depends on (intervals in seconds or steps)."""

    def reach(interval: ir.Interval) -> int:
        if isinstance(interval, ir.StepInterval):
            return interval.hi
        return round(interval.hi / step)

    own = 0
    if isinstance(formula, ir.Always | ir.Eventually | ir.Until | ir.Release):
        own = reach(formula.interval)
    elif isinstance(formula, ir.Next):
        own = 1
    return own + max((formula_horizon(c, step) for c in children(formula)), default=0)


def subformulas(f: ir.Formula) -> Iterator[ir.Formula]:
    """Every node of a formula, parents before children."""
    yield f
    for child in children(f):
        yield from subformulas(child)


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
