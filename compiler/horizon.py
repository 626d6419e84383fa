"""How many sample steps ahead a formula looks (its horizon)."""

from __future__ import annotations

from stlmission.compiler import ir


def formula_horizon(formula: ir.Formula, step: float) -> int:
    """Steps beyond k that the robustness at k depends on."""

    def steps(interval: ir.Interval) -> int:
        if isinstance(interval, ir.StepInterval):
            return interval.hi
        return round(interval.hi / step)

    def walk(f: ir.Formula) -> int:
        if isinstance(f, ir.And | ir.Or):
            return max(walk(a) for a in f.args)
        if isinstance(f, ir.Not):
            return walk(f.arg)
        if isinstance(f, ir.Implies):
            return max(walk(f.lhs), walk(f.rhs))
        if isinstance(f, ir.Always | ir.Eventually):
            return steps(f.interval) + walk(f.arg)
        if isinstance(f, ir.Until | ir.Release):
            return steps(f.interval) + max(walk(f.lhs), walk(f.rhs))
        if isinstance(f, ir.Next):
            return 1 + walk(f.arg)
        return 0

    return walk(formula)
