"""Normalisation passes, each a function Formula -> Formula, and their pipeline.

After `normalize` a formula has no implication, negation only directly above
predicates (negation normal form), no foldable constants, and intervals in steps.
None of the passes changes the exact robustness.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from functools import partial

from stlmission.compiler import ir
from stlmission.compiler.semantics.arithmetic import BINARY_OPERATIONS
from stlmission.compiler.walk import map_children


def remove_implications(f: ir.Formula) -> ir.Formula:
    """a -> b becomes (not a) or b."""
    if isinstance(f, ir.Implies):
        return ir.Or((ir.Not(remove_implications(f.lhs)), remove_implications(f.rhs)))
    return map_children(f, remove_implications)


def negation_normal_form(f: ir.Formula) -> ir.Formula:
    """Push every `not` down to the predicates (needs implications removed first)."""
    if isinstance(f, ir.Not):
        return _negate(f.arg)
    return map_children(f, negation_normal_form)


def _negate(f: ir.Formula) -> ir.Formula:
    if isinstance(f, ir.Not):
        return negation_normal_form(f.arg)
    if isinstance(f, ir.TrueF):
        return ir.FalseF()
    if isinstance(f, ir.FalseF):
        return ir.TrueF()
    if isinstance(f, ir.And):
        return ir.Or(tuple(_negate(a) for a in f.args))
    if isinstance(f, ir.Or):
        return ir.And(tuple(_negate(a) for a in f.args))
    if isinstance(f, ir.Implies):
        return ir.And((negation_normal_form(f.lhs), _negate(f.rhs)))
    if isinstance(f, ir.Always):
        return ir.Eventually(f.interval, _negate(f.arg))
    if isinstance(f, ir.Eventually):
        return ir.Always(f.interval, _negate(f.arg))
    if isinstance(f, ir.Until):
        return ir.Release(f.interval, _negate(f.lhs), _negate(f.rhs))
    if isinstance(f, ir.Release):
        return ir.Until(f.interval, _negate(f.lhs), _negate(f.rhs))
    if isinstance(f, ir.Next):
        return ir.Next(_negate(f.arg))
    return ir.Not(f)  # a predicate


def fold_constants(f: ir.Formula) -> ir.Formula:
    """Fold true/false through the operators, flatten nested and/or, fold arithmetic.

    Only folds that keep the robustness: true is +inf and false is -inf, so e.g.
    `a and true` is `a`; a comparison of two constants is left as it is (its robustness
    is a finite number, not +-inf).
    """
    f = map_children(f, fold_constants)
    if isinstance(f, ir.And | ir.Or):
        cls = type(f)
        absorbing, neutral = (ir.FalseF, ir.TrueF) if cls is ir.And else (ir.TrueF, ir.FalseF)
        args: list[ir.Formula] = []
        for arg in f.args:
            if isinstance(arg, absorbing):
                return arg
            if isinstance(arg, neutral):
                continue
            args.extend(arg.args if isinstance(arg, cls) else (arg,))
        if not args:
            return neutral()
        return args[0] if len(args) == 1 else cls(tuple(args))
    if isinstance(f, ir.Always | ir.Eventually | ir.Next) and isinstance(
        f.arg, ir.TrueF | ir.FalseF
    ):
        return f.arg
    if isinstance(f, ir.Not) and isinstance(f.arg, ir.TrueF | ir.FalseF):
        return ir.FalseF() if isinstance(f.arg, ir.TrueF) else ir.TrueF()
    if isinstance(f, ir.Until) and isinstance(f.rhs, ir.FalseF):
        return ir.FalseF()
    if isinstance(f, ir.Release) and isinstance(f.rhs, ir.TrueF):
        return ir.TrueF()
    if isinstance(f, ir.Until) and isinstance(f.lhs, ir.TrueF):
        return ir.Eventually(f.interval, f.rhs)
    if isinstance(f, ir.Release) and isinstance(f.lhs, ir.FalseF):
        return ir.Always(f.interval, f.rhs)
    if isinstance(f, ir.PREDICATE_TYPES):
        return _fold_predicate(f)
    return f


def _fold_predicate(p: ir.Predicate) -> ir.Predicate:
    if isinstance(p, ir.Compare):
        return replace(p, lhs=fold_expr(p.lhs), rhs=fold_expr(p.rhs))
    if isinstance(p, ir.InRange):
        return replace(p, expr=fold_expr(p.expr), lo=fold_expr(p.lo), hi=fold_expr(p.hi))
    return replace(p, expr=fold_expr(p.expr))


def fold_expr(e: ir.Expr) -> ir.Expr:
    """Evaluate arithmetic on constants."""
    if isinstance(e, ir.Binary):
        lhs, rhs = fold_expr(e.lhs), fold_expr(e.rhs)
        if isinstance(lhs, ir.Const) and isinstance(rhs, ir.Const) and not (
            e.op == "/" and rhs.value == 0
        ):
            value = BINARY_OPERATIONS[e.op](lhs.value, rhs.value)
            if e.op in "+-":
                dimension = lhs.dimension
            elif e.op == "*":
                dimension = lhs.dimension * rhs.dimension
            else:
                dimension = lhs.dimension / rhs.dimension
            return ir.Const(value, dimension)
        return ir.Binary(e.op, lhs, rhs)
    if isinstance(e, ir.Negate):
        arg = fold_expr(e.arg)
        return ir.Const(-arg.value, arg.dimension) if isinstance(arg, ir.Const) else ir.Negate(arg)
    if isinstance(e, ir.Call):
        return ir.Call(e.function, tuple(fold_expr(a) for a in e.args))
    return e


def intervals_to_steps(f: ir.Formula, step: float) -> ir.Formula:
    """Time intervals [s] become sample-step intervals."""
    if isinstance(f, ir.Always | ir.Eventually | ir.Until | ir.Release) and isinstance(
        f.interval, ir.TimeInterval
    ):
        f = replace(f, interval=ir.StepInterval(round(f.interval.lo / step),
                                                round(f.interval.hi / step)))
    return map_children(f, partial(intervals_to_steps, step=step))


Pass = Callable[[ir.Formula], ir.Formula]


def normalize(f: ir.Formula, step: float) -> ir.Formula:
    """The pipeline: implications, NNF, constants, steps."""
    passes: tuple[Pass, ...] = (
        remove_implications,
        negation_normal_form,
        fold_constants,
        partial(intervals_to_steps, step=step),
    )
    for normalisation in passes:
        f = normalisation(f)
    return f
