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
DIRECT_WINDOW = 4  # [samples] windows up to this wide are one row of shifted copies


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


def _soft_max_pairs(pairs: list[tuple[Symbolic, Symbolic]], smoothing: float
                    ) -> tuple[Symbolic, Symbolic]:
    """Boltzmann mean of a union of sets from each set's (mean m, log-sum-exp max s).

    With ``s = (1/l) log sum e^{l r}`` the union's s is the log-sum-exp of the parts'
    and its mean ``sum_i e^{l (s_i - s)} m_i``: exact, so a window's Boltzmann mean can
    be assembled from those of its blocks.
    """
    if len(pairs) == 1:
        return pairs[0]
    means, sums = [m for m, _ in pairs], [s for _, s in pairs]
    high = exact_max(sums)
    total = 0
    for value in sums:
        total = total + casadi.exp(smoothing * (value - high))
    union = high + casadi.log(total) / smoothing
    mean = 0
    for m, value in zip(means, sums, strict=True):
        mean = mean + casadi.exp(smoothing * (value - union)) * m
    return mean, union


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
            return self._window(self.formula(f.arg), f.interval.lo, f.interval.hi,
                                isinstance(f, ir.Always))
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
            window = self._window(lhs, 0, interval.lo - 1, True)
            out = self.lift(soft_min_rows([window, shift(out, interval.lo)], l))
        return out

    def _window(self, row: Symbolic, lo: int, hi: int, minimum: bool) -> Symbolic:
        """out[k] = smooth min (``minimum``) or Boltzmann max of row[min(k + j, L - 1)],
        j = lo..hi: the values of `shift(row, j)`, each counted once.

        Windows wider than ``DIRECT_WINDOW`` are assembled from lifted blocks of 2^p
        consecutive samples (a sparse table: level p combines two blocks of level p-1),
        exact because log-sum-exp and the Boltzmann mean (with its log-sum-exp, see
        `_soft_max_pairs`) combine over disjoint sets. Each lifted entry then reads two
        others, where a direct window row reads all W of its samples: the NLP's Jacobian
        gets O(L log W) entries instead of O(L W) dense triangles, whose fill made every
        factorisation of the KKT matrix cost seconds.
        """
        l = self.smoothing
        width = hi - lo + 1
        if width <= DIRECT_WINDOW:
            window = [shift(row, j) for j in range(lo, hi + 1)]
            return self.lift((soft_min_rows if minimum else soft_max_rows)(window, l))
        length = row.shape[1]
        base = shift(row, lo)
        # the held signal, long enough that block [k, k + width) exists for every k < L
        extended = casadi.horzcat(base, casadi.repmat(base[:, -1], 1, width - 1))
        levels = [(extended, extended)]  # level p: (value, log-sum-exp) of 2^p samples
        while 2 ** len(levels) <= width:
            value, lse = levels[-1]
            half, size = 2 ** (len(levels) - 1), value.shape[1] - 2 ** (len(levels) - 1)
            if minimum:
                block = self.lift(soft_min_rows([value[:, :size], value[:, half:]], l))
                levels.append((block, block))
            else:
                mean, union = _soft_max_pairs([(value[:, :size], lse[:, :size]),
                                               (value[:, half:], lse[:, half:])], l)
                levels.append((self.lift(mean), self.lift(union)))
        parts, start = [], 0
        for p in reversed(range(len(levels))):
            if width & (1 << p):
                value, lse = levels[p]
                parts.append((value[:, start:start + length], lse[:, start:start + length]))
                start += 1 << p
        if minimum:
            return self.lift(soft_min_rows([value for value, _ in parts], l))
        return self.lift(_soft_max_pairs(parts, l)[0])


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
