"""Smooth robustness of an NNF formula in CasADi (the paper's method, eq.
optimizationProblemSmooth), equal to `robustness.SmoothSemantics` on the same signals.

Algebra (paper, "Smooth approximation"; DESIGN.md): smooth min
``-(1/l) log sum exp(-l r)``, smooth max (Boltzmann mean) ``sum r e^{l r} / sum e^{l r}``,
both evaluated with a max-shift so ``exp`` never overflows (the shift cancels exactly in
value and derivatives). As in the NumPy evaluator, the min over a predicate's own
components (box faces, vector components) is the exact min: only the formula's operators
are smoothed.

Size: every subformula is built only on the samples that are ever read (`needed_columns`:
for the NLP, those that reach the root at k = 0), and wide windows are van Herk
prefix/suffix chains (`SmoothRobustness._window`), so nested windows are never expanded
into one dense expression. A ``lift`` callback sees every per-step row with the samples
read of it (and may replace it, e.g. by variables).

Rows are 1 x L with L = N + 1 + pad; signals past the last sample hold it (`hold`), as in
`robustness.evaluate`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import casadi

from stlmission.compiler import ir
from stlmission.compiler.semantics.casadi_margins import (
    Symbolic,
    exact_max,
    exact_min,
    predicate_components,
)
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.compiler.walk import read_windows

Columns = tuple[int, int]  # (first, last) sample index k, inclusive
# lift(row, first, last): a row whose entries first..last equal row's (as variables)
Lift = Callable[[Symbolic, int, int], Symbolic]
DIRECT_WINDOW = 4  # [samples] windows up to this wide are one row of shifted copies


def hold(signals: Mapping[str, Symbolic], pad: int) -> dict[str, Symbolic]:
    """Signals with their last column repeated ``pad`` times."""
    if pad == 0:
        return dict(signals)
    return {name: casadi.horzcat(value, casadi.repmat(value[:, -1], 1, pad))
            for name, value in signals.items()}


def _hull(a: Columns | None, b: Columns) -> Columns:
    return b if a is None else (min(a[0], b[0]), max(a[1], b[1]))


def needed_columns(root: ir.Formula, length: int, columns: Columns,
                   needed: dict[ir.Formula, Columns] | None = None
                   ) -> dict[ir.Formula, Columns]:
    """For every subformula of ``root``, the hull of the samples k at which its row is
    read when ``root`` is needed at ``columns``.

    An operator at k reads its arguments at k + j (j in its window, clipped to the last
    sample as `shift` does): ``always[a, b]`` needed on [s, e] reads its argument on
    [s + a, e + b]. Rows outside these hulls never reach the root's value, so the NLP
    neither lifts nor constrains them: for the handover the approach predicates (speed,
    heading) are read only while the approach can happen (k in [50, 140]), not at rest
    before it or during the hold after it.
    """
    needed = {} if needed is None else needed
    last = length - 1

    def visit(f: ir.Formula, cols: Columns) -> None:
        merged = _hull(needed.get(f), cols)
        if needed.get(f) == merged:
            return
        needed[f] = merged
        s, e = merged
        for child, lo, hi in read_windows(f):
            visit(child, (min(s + lo, last), min(e + hi, last)))

    visit(root, columns)
    return needed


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
    """Walks an NNF formula (intervals in steps) into smooth robustness rows.

    ``columns`` are the samples at which the root formula is wanted (all by default; the
    NLP wants k = 0 only). Each subformula is then built and lifted only on the samples
    its parents read (`needed_columns`); its row's other entries are whatever ``lift``
    puts there and are never read. ``heading_epsilon`` [m/s]: the heading angle's
    regularisation at rest (`casadi_margins.expr_value`; None: its default).
    """

    def __init__(self, signals: Mapping[str, Symbolic], regions: Mapping[str, ir.Region],
                 frames: Mapping[str, FramePose], smoothing: float, lift: Lift | None = None,
                 columns: Columns | None = None, component_smoothing: float | None = None,
                 heading_epsilon: float | None = None):
        self.signals = signals
        self.regions = regions
        self.frames = frames
        self.smoothing = smoothing
        self.length = next(iter(signals.values())).shape[1]
        self.lift = lift or (lambda row, first, last: row)
        self.columns = columns or (0, self.length - 1)
        self.component_smoothing = component_smoothing
        self.heading_epsilon = heading_epsilon
        self.needed: dict[ir.Formula, Columns] = {}
        self.cache: dict[ir.Formula, Symbolic] = {}

    def formula(self, f: ir.Formula) -> Symbolic:
        """The smooth robustness row (1 x L) of ``f``; shared subformulas built once."""
        if f not in self.needed:
            needed_columns(f, self.length, self.columns, self.needed)
        if f not in self.cache:
            self.cache[f] = self._build(f, self.needed[f])
        return self.cache[f]

    def _build(self, f: ir.Formula, cols: Columns) -> Symbolic:
        l = self.smoothing
        if isinstance(f, ir.TrueF | ir.FalseF):
            raise ValueError("true/false inside a formula: fold constants first")
        if isinstance(f, ir.Not):
            if self.component_smoothing and isinstance(f.arg, ir.Predicate):
                # the Boltzmann mean of the negated components (<= their max); minus the
                # log-sum-exp min would over-approximate
                comps = predicate_components(f.arg, self.signals, self.regions,
                                             self.frames, self.length, self.heading_epsilon)
                return soft_max_rows([-c for c in comps], self.component_smoothing)
            return -self.formula(f.arg)
        if isinstance(f, ir.And):
            return self.lift(soft_min_rows([self.formula(a) for a in f.args], l), *cols)
        if isinstance(f, ir.Or):
            return self.lift(soft_max_rows([self.formula(a) for a in f.args], l), *cols)
        if isinstance(f, ir.Always | ir.Eventually):
            return self._window(self.formula(f.arg), f.interval.lo, f.interval.hi,
                                isinstance(f, ir.Always), cols)
        if isinstance(f, ir.Until):
            return self._recursion(f.interval, self.formula(f.lhs), self.formula(f.rhs),
                                   True, cols)
        if isinstance(f, ir.Release):
            return self._recursion(f.interval, self.formula(f.lhs), self.formula(f.rhs),
                                   False, cols)
        if isinstance(f, ir.Next):
            return shift(self.formula(f.arg), 1)
        if isinstance(f, ir.Implies):
            raise ValueError("implication in the formula: normalise it first")
        comps = predicate_components(f, self.signals, self.regions, self.frames, self.length,
                                     self.heading_epsilon)
        if self.component_smoothing:
            return soft_min_rows(comps, self.component_smoothing)
        return exact_min(comps)

    def floor_rows(self, f: ir.Formula, cols: Columns | None = None) -> list[Symbolic]:
        """Rows (1 x n) such that every entry >= kappa implies exact robustness of ``f``
        >= kappa on ``cols`` (default: the walk's columns): the robustness floor of
        DESIGN.md, kept soundly and with the least conservatism the formula allows.

        Conjunctions and ``always`` decompose exactly into their arguments' rows at the
        samples they read, and a predicate into its components (the exact min of
        `predicate_components`); anything else (or, eventually, until, an avoided box)
        contributes its smooth row, an under-approximation of its exact robustness
        (smooth <= exact on the NNF). The paper constrains the smooth value of the whole
        formula instead, whose log-sum-exp over the n samples of an ``always`` alone
        costs up to log(n) / smoothing of margin.
        """
        s, e = cols or self.columns
        last = self.length - 1
        if isinstance(f, ir.And):
            return [row for arg in f.args for row in self.floor_rows(arg, (s, e))]
        if isinstance(f, ir.Always):
            lo, hi = f.interval.lo, f.interval.hi
            return self.floor_rows(f.arg, (min(s + lo, last), min(e + hi, last)))
        if isinstance(f, ir.Predicate):
            comps = predicate_components(f, self.signals, self.regions, self.frames,
                                         self.length, self.heading_epsilon)
            return [comp[:, s:e + 1] for comp in comps]
        return [self.formula(f)[:, s:e + 1]]

    def _recursion(self, interval: ir.StepInterval, lhs: Symbolic, rhs: Symbolic,
                   until: bool, cols: Columns) -> Symbolic:
        """Until (``until``) or release: the recursion of `algebras.window_recursion`
        and `_after_delay`, one lifted row per level, each on the samples the next level
        reads. Release uses the algebra's own max/min (not -until(-.), which would turn
        the under-approximation into an over-approximation), as the NumPy evaluator."""
        l = self.smoothing
        outer, inner = (soft_min_rows, soft_max_rows) if until else (soft_max_rows,
                                                                    soft_min_rows)
        last, width = self.length - 1, interval.hi - interval.lo
        first_out = (min(cols[0] + interval.lo, last), min(cols[1] + interval.lo, last))

        def level_cols(j: int) -> Columns:  # level j is read W - j samples later
            return (min(first_out[0] + width - j, last), min(first_out[1] + width - j, last))

        out = self.lift(outer([lhs, rhs], l), *level_cols(0))
        for j in range(1, width + 1):
            out = self.lift(outer([lhs, inner([rhs, shift(out, 1)], l)], l), *level_cols(j))
        if interval.lo == 0:
            return out
        window = self._window(lhs, 0, interval.lo - 1, until, cols)
        return self.lift(outer([window, shift(out, interval.lo)], l), *cols)

    def _window(self, row: Symbolic, lo: int, hi: int, minimum: bool,
                cols: Columns | None = None) -> Symbolic:
        """out[k] = smooth min (``minimum``) or Boltzmann max of row[min(k + j, L - 1)],
        j = lo..hi: the values of `shift(row, j)`, each counted once; needed on ``cols``.

        Windows wider than ``DIRECT_WINDOW`` are assembled as in van Herk / Gil-Werman's
        sliding-window algorithm: the held signal is cut into blocks of W = hi - lo + 1
        samples; within each block a lifted prefix chain P[i] (block start .. i) and
        suffix chain S[i] (i .. block end) each add one sample per entry, and the window
        at k is S[k] combined with P[k + W - 1] (two disjoint sets covering it). Exact,
        because log-sum-exp and the Boltzmann mean with its log-sum-exp
        (`_soft_max_pairs`) combine over disjoint sets. Every lifted entry reads two
        others that are at most W samples apart, so the KKT matrix keeps the banded
        structure of the dynamics: a direct window (W dense entries per output) or a
        sparse table of 2^p blocks (links 2^p apart, a butterfly graph) fills in MUMPS'
        factors.
        """
        l = self.smoothing
        cols = cols or (0, row.shape[1] - 1)
        width = hi - lo + 1
        if width <= DIRECT_WINDOW:
            window = [shift(row, j) for j in range(lo, hi + 1)]
            return self.lift((soft_min_rows if minimum else soft_max_rows)(window, l), *cols)
        first, last = cols
        base = shift(row, lo)
        # the held signal, long enough that the window at k exists for every k < L
        extended = casadi.horzcat(base, casadi.repmat(base[:, -1], 1, width - 1))

        def sample(i: int) -> tuple[Symbolic, Symbolic]:  # (value, log-sum-exp)
            value = extended[:, i]
            return value, value

        def join(a: tuple[Symbolic, Symbolic], b: tuple[Symbolic, Symbolic]
                 ) -> tuple[Symbolic, Symbolic]:
            if minimum:
                value = self.lift(soft_min_rows([a[0], b[0]], l), 0, 0)
                return value, value
            mean, union = _soft_max_pairs([a, b], l)
            return self.lift(mean, 0, 0), self.lift(union, 0, 0)

        prefix: dict[int, tuple[Symbolic, Symbolic]] = {}
        suffix: dict[int, tuple[Symbolic, Symbolic]] = {}
        starts = [k for k in range(first, last + 1) if k % width]
        if starts:  # prefixes needed up to k + W - 1 for the windows not block-aligned
            for i in range(starts[0] + width - 1 - (starts[0] + width - 1) % width,
                           starts[-1] + width):
                prefix[i] = sample(i) if i % width == 0 else join(prefix[i - 1], sample(i))
        end_block = last - last % width + width - 1
        for i in range(end_block, first - 1, -1):
            if i % width == width - 1 or i + 1 not in suffix:
                suffix[i] = sample(i)
            else:
                suffix[i] = join(sample(i), suffix[i + 1])
        entries = []
        for k in range(first, last + 1):
            entries.append(suffix[k][0] if k % width == 0
                           else join(suffix[k], prefix[k + width - 1])[0])
        length = row.shape[1]
        out = casadi.horzcat(casadi.DM(1, first), *entries, casadi.DM(1, length - 1 - last))
        return self.lift(out, first, last)

