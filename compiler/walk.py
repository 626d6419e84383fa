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

    def own(f: ir.Formula) -> int:
        if isinstance(f, ir.Always | ir.Eventually | ir.Until | ir.Release):
            interval = f.interval
            if isinstance(interval, ir.StepInterval):
                return interval.hi
            return round(interval.hi / step)
        return 1 if isinstance(f, ir.Next) else 0

    # the deepest path from the root, summed without recursion
    deepest = 0
    stack = [(formula, 0)]
    while stack:
        f, before = stack.pop()
        reach = before + own(f)
        deepest = max(deepest, reach)
        stack.extend((child, reach) for child in children(f))
    return deepest


def formula_depth(f: ir.Formula) -> int:
    """Levels of nesting of ``f``: each operator and predicate one, and each arithmetic
    operation inside a predicate one (constants and signals none)."""
    deepest = 0
    stack: list[tuple[ir.Formula | ir.Expr, int]] = [(f, 1)]
    while stack:
        node, depth = stack.pop()
        deepest = max(deepest, depth)
        if isinstance(node, ir.PREDICATE_TYPES):
            below: tuple = predicate_expressions(node)
        elif isinstance(node, ir.Binary):
            below = (node.lhs, node.rhs)
        elif isinstance(node, ir.Negate):
            below = (node.arg,)
        elif isinstance(node, ir.Call):
            below = node.args
        else:
            below = children(node)
        stack.extend((child, depth + 1) for child in below
                     if not isinstance(child, ir.Const | ir.SignalRef))
    return deepest


def subformulas(f: ir.Formula) -> Iterator[ir.Formula]:
    """Every node of a formula, parents before children."""
    stack = [f]
    while stack:
        node = stack.pop()
        yield node
        stack.extend(reversed(children(node)))


def predicates(f: ir.Formula) -> list[ir.Predicate]:
    return [g for g in subformulas(f) if isinstance(g, ir.PREDICATE_TYPES)]


def expressions(e: ir.Expr) -> Iterator[ir.Expr]:
    """Every node of an arithmetic expression, parents before children."""
    stack = [e]
    while stack:
        node = stack.pop()
        yield node
        if isinstance(node, ir.Binary):
            stack.extend((node.rhs, node.lhs))
        elif isinstance(node, ir.Negate):
            stack.append(node.arg)
        elif isinstance(node, ir.Call):
            stack.extend(reversed(node.args))


def predicate_expressions(p: ir.Predicate) -> tuple[ir.Expr, ...]:
    if isinstance(p, ir.Compare):
        return (p.lhs, p.rhs)
    if isinstance(p, ir.InRange):
        return (p.expr, p.lo, p.hi)
    return (p.expr,)


def signal_names(f: ir.Formula) -> set[str]:
    """Names of the signals a formula reads (a frame's signal reads those it is computed
    from: `ir.SignalRef.reads`)."""
    return {
        name
        for p in predicates(f)
        for root in predicate_expressions(p)
        for e in expressions(root)
        if isinstance(e, ir.SignalRef)
        for name in e.reads
    }
