"""Smooth robustness of an NNF formula in CasADi (the paper's method, eq.
optimizationProblemSmooth), equal to `robustness.SmoothSemantics` on the same signals.

Algebra (paper, "Smooth approximation"; DESIGN.md): smooth min
``-(1/l) log sum exp(-l r)``, smooth max (Boltzmann mean) ``sum r e^{l r} / sum e^{l r}``,
both evaluated with a max-shift so ``exp`` never overflows (the shift cancels exactly in
value and derivatives). As in the NumPy evaluator, the min over a predicate's own
components (box faces, vector components) is the exact min: only the formula's operators
are smoothed.

Size: every per-step row of a temporal subformula (always, eventually, each level of the
until recursion, next) and of every and/or can be *lifted* into an auxiliary decision
variable y with the equality ``y == row`` (callback ``lift``). A window then reads W
lifted values per step, so the whole expression has O(|formula| x N x W) nodes with W the
largest window, and the Hessian stays sparse; nested windows are never expanded into one
dense expression. Without ``lift`` (evaluation, tests) the same rows are built directly.

Rows are 1 x L with L = N + 1 + pad; signals past the last sample hold it (`hold`), as in
`robustness.evaluate`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import casadi

from . import ir
from .casadi_predicates import Symbolic, exact_max, exact_min, predicate_components
from .geometry import FramePose

Lift = Callable[[Symbolic], Symbolic]


def hold(signals: Mapping[str, Symbolic], pad: int) -> dict[str, Symbolic]:
    """Signals with their last column repeated ``pad`` times."""
    if pad == 0:
        return dict(signals)
    return {name: casadi.horzcat(value, casadi.repmat(value[:, -1], 1, pad))
            for name, value in signals.items()}


def _stack(rows: list[Symbolic]) -> Symbolic:
    return casadi.vertcat(*rows)


def soft_min_rows(rows: list[Symbolic], smoothing: float) -> Symbolic:
    """Column-wise log-sum-exp min of rows (1 x L each)."""
    if len(rows) == 1:
        return rows[0]
    low = exact_min(rows)
    total = 0
    for row in rows:
        total = total + casadi.exp(-smoothing * (row - low))
    return low - casadi.log(total) / smoothing


def soft_max_rows(rows: list[Symbolic], smoothing: float) -> Symbolic:
    """Column-wise Boltzmann mean of rows (1 x L each)."""
    if len(rows) == 1:
        return rows[0]
    high = exact_max(rows)
    weights = [casadi.exp(smoothing * (row - high)) for row in rows]
    numerator = 0
    denominator = 0
    for row, weight in zip(rows, weights, strict=True):
        numerator = numerator + row * weight
        denominator = denominator + weight
    return numerator / denominator


def shift(row: Symbolic, lo: int) -> Symbolic:
    """out[k] = row[min(k + lo, L - 1)]."""
    if lo == 0:
        return row
    length = row.shape[1]
    if lo >= length:
        return casadi.repmat(row[:, -1], 1, length)
    return casadi.horzcat(row[:, lo:], casadi.repmat(row[:, -1], 1, lo))


class SmoothRobustness:
    """Walks an NNF formula (intervals in steps) into smooth robustness rows."""

    def __init__(self, signals: Mapping[str, Symbolic], regions: Mapping[str, ir.Region],
                 frames: Mapping[str, FramePose], smoothing: float, lift: Lift | None = None):
        self.signals = signals
        self.regions = regions
        self.frames = frames
        self.smoothing = smoothing
        self.length = next(iter(signals.values())).shape[1]
        self.lift = lift or (lambda row: row)
        self.cache: dict[ir.Formula, Symbolic] = {}

    def formula(self, f: ir.Formula) -> Symbolic:
        """The smooth robustness row (1 x L) of ``f``; shared subformulas built once."""
        if f not in self.cache:
            self.cache[f] = self._build(f)
        return self.cache[f]

    def _build(self, f: ir.Formula) -> Symbolic:
        l = self.smoothing
        if isinstance(f, ir.TrueF | ir.FalseF):
            raise ValueError("true/false inside a formula: fold constants first")
        if isinstance(f, ir.Not):
            return -self.formula(f.arg)
        if isinstance(f, ir.And):
            return self.lift(soft_min_rows([self.formula(a) for a in f.args], l))
        if isinstance(f, ir.Or):
            return self.lift(soft_max_rows([self.formula(a) for a in f.args], l))
        if isinstance(f, ir.Always | ir.Eventually):
            row = self.formula(f.arg)
            window = [shift(row, j) for j in range(f.interval.lo, f.interval.hi + 1)]
            combine = soft_min_rows if isinstance(f, ir.Always) else soft_max_rows
            return self.lift(combine(window, l))
        if isinstance(f, ir.Until):
            return self._until(f.interval, self.formula(f.lhs), self.formula(f.rhs))
        if isinstance(f, ir.Release):
            return -self._until(f.interval, -self.formula(f.lhs), -self.formula(f.rhs))
        if isinstance(f, ir.Next):
            return shift(self.formula(f.arg), 1)
        if isinstance(f, ir.Implies):
            raise ValueError("implication in the formula: normalise it first")
        comps = predicate_components(f, self.signals, self.regions, self.frames, self.length)
        return exact_min(comps)

    def _until(self, interval: ir.StepInterval, lhs: Symbolic, rhs: Symbolic) -> Symbolic:
        """The recursion of `robustness._Evaluator._until`, one lifted row per level."""
        l = self.smoothing
        out = self.lift(soft_min_rows([lhs, rhs], l))
        for _ in range(interval.hi - interval.lo):
            inner = soft_max_rows([rhs, shift(out, 1)], l)
            out = self.lift(soft_min_rows([lhs, inner], l))
        if interval.lo > 0:
            window = [shift(lhs, j) for j in range(0, interval.lo)]
            out = self.lift(soft_min_rows([soft_min_rows(window, l), shift(out, interval.lo)],
                                          l))
        return out


def smooth_robustness_function(formula: ir.Formula, rotor_count: int, force_coefficient: float,
                               steps: int, pad: int, regions, frames, smoothing: float
                               ) -> casadi.Function:
    """``rho(X) -> smooth robustness at k = 0`` for a state matrix X (12+N_p) x (N+1).

    No lifting: for evaluation and tests (the NLP lifts, see `transcribe`).
    """
    from .casadi_predicates import state_signals

    states = casadi.SX.sym("X", 12 + rotor_count, steps + 1)
    signals = hold(state_signals(states, rotor_count, force_coefficient), pad)
    walk = SmoothRobustness(signals, {r.name: r for r in regions}, frames, smoothing)
    return casadi.Function("smooth_rho", [states], [walk.formula(formula)[0, 0]])
