"""The rows of a comparison or range predicate in the MILP (`milp_encoding`): each row is
(scaled margin as a highspy array over the L samples, lo, hi), lo <= row <= hi wherever
the vehicle may be. Affine comparisons of position and velocity are exact; speed is
written by inner polyhedral approximations (docs/planner.md, "Warm start")."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.walk import expressions, predicate_expressions

POSITION_BOUND = 20.0  # [m] per axis in the MILP (only for big-M constants)
MARGIN_CAP = 1.0  # the point-mass MILP's common margin is capped here (scaled units)
# the "loose" big-M: a bound of every row over the position box (three axes of
# POSITION_BOUND and the cap) with 10 m to spare, deliberately not the least one
GENERIC_ROW_BOUND = POSITION_BOUND * 3 + MARGIN_CAP + 10.0

Positions = Callable[[ir.SignalRef], np.ndarray]  # a position signal -> its rows (3, L)


def affine(e: ir.Expr, position: Positions, v):
    """HiGHS expression row (length L) or float for an affine expression of
    position/velocity components; None otherwise. ``position`` gives a position signal's
    rows: the point mass's own, or for an arm frame the point mass plus its bounded offset
    (`MilpEncoder.position`). A frame's velocity and a rigid body's frame read the point
    mass's own: the NLP moves the vehicle so that the frame meets the predicate
    (docs/language.md, "Frames of the vehicle")."""
    if isinstance(e, ir.Const):
        return float(e.value)
    if isinstance(e, ir.SignalRef) and e.component is not None:
        if e.name == "position":
            return position(e)[e.component, :]
        if e.name == "velocity":
            return v[e.component, :]
        return None
    if isinstance(e, ir.Negate):
        inner = affine(e.arg, position, v)
        return None if inner is None else -inner
    if isinstance(e, ir.Binary):
        lhs, rhs = affine(e.lhs, position, v), affine(e.rhs, position, v)
        if lhs is None or rhs is None:
            return None
        if e.op == "+":
            return lhs + rhs
        if e.op == "-":
            return lhs - rhs
        if e.op == "*" and (isinstance(lhs, float) or isinstance(rhs, float)):
            return lhs * rhs
        if e.op == "/" and isinstance(rhs, float):
            return lhs / rhs
    return None




def comparison_rows(pred: ir.Predicate, position: Positions, v):
    """`MilpEncoder._pred_rows` of a comparison or range of position, velocity and speed
    (``position`` as in `_affine`, v: dimension x L highspy array); None when not linear."""
    M = GENERIC_ROW_BOUND / pred.scale
    dimension = v.shape[0]
    sides: list[tuple[ir.Expr, ir.Expr]] = []  # each (big, small): big >= small
    if isinstance(pred, ir.Compare):
        sides = [(pred.lhs, pred.rhs)] if pred.op == ">=" else [(pred.rhs, pred.lhs)]
    elif isinstance(pred, ir.InRange):
        sides = [(pred.expr, pred.lo), (pred.hi, pred.expr)]
    else:
        return None
    conj: list = []
    disj: list = []
    for big, small in sides:
        if is_speed(big) and isinstance(small, ir.Const):  # speed >= c
            if disj:
                return None
            c = small.value
            disj = [((s * v[i, :] - c) / pred.scale, -M, M)
                    for i in range(dimension) for s in (1, -1)]
        elif is_speed(small) and isinstance(big, ir.Const):  # speed <= c
            c = big.value
            conj += [((c - np.sqrt(dimension) * s * v[i, :]) / pred.scale, -M, M)
                     for i in range(dimension) for s in (1, -1)]
        else:
            a, b = affine(big, position, v), affine(small, position, v)
            if a is None or b is None or (isinstance(a, float) and isinstance(b, float)):
                return None
            bound = M + abs(b if isinstance(b, float) else 0.0) / pred.scale
            conj.append(((a - b) / pred.scale, -bound, bound))
    if disj and conj:
        return None  # "speed in [lo, hi]" with both sides is fine only as pure conj
    return conj, disj




def is_speed(e: ir.Expr) -> bool:
    return isinstance(e, ir.SignalRef) and e.name == "speed"



def reads_speed(pred: ir.Predicate) -> bool:
    """Whether ``pred`` reads the speed (written by inner approximations, not exactly)."""
    return any(isinstance(e, ir.SignalRef) and e.name == "speed"
               for root in predicate_expressions(pred) for e in expressions(root))


def negated_speed_rows(pred: ir.Predicate, position: Positions, v):
    """`comparison_rows` of ``not pred`` for a ``pred`` that reads the speed; None
    (unconstrained) when there is no sound linear form.

    Negating the rows of ``pred`` (swapping its conjunctive and disjunctive rows) would
    negate an inner approximation of the speed into an outer one, so r could exceed the
    exact robustness. ``not (a >= b)`` has the robustness of ``a <= b`` (and vice versa),
    whose own rows are inner again; a negated range of speed (speed outside [lo, hi]) is
    left to the NLP."""
    if not isinstance(pred, ir.Compare):
        return None
    return comparison_rows(replace(pred, op="<=" if pred.op == ">=" else ">="), position, v)


def row_range(row, lower: np.ndarray, upper: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray] | None:
    """The least and largest value (L,) each sample's expression of the highspy ``row``
    takes over the column bounds ``lower``, ``upper`` (the model's, by column index);
    None when one is not finite."""
    lo, hi = np.empty(len(row)), np.empty(len(row))
    for k, expression in enumerate(row):
        index = np.asarray(expression.idxs, dtype=int)
        values = np.asarray(expression.vals, dtype=float)
        index, values = index[values != 0.0], values[values != 0.0]  # no 0 * inf
        if index.size and index.max() >= lower.size:
            return None
        low, high = lower[index], upper[index]
        constant = float(expression.constant or 0.0)
        lo[k] = constant + np.where(values > 0, values * low, values * high).sum()
        hi[k] = constant + np.where(values > 0, values * high, values * low).sum()
    if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
        return None
    return lo, hi
