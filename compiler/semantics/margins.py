"""Per-predicate margins: where does the formula need each named predicate, and by
how much does the trajectory meet it there?

The exact robustness is decided by a chain of choices: an `or` or `eventually` picks
its best operand or time, an `and` or `always` needs all of them; an `until` picks its
best time k' (and needs its left side up to k'), a `release` needs every k' of its window
and at each the better of its right side at k' and its best left-hand time up to k'.
Under a `not` (or on the left of `->`) the roles swap: a negated `and` picks its worst
operand, a negated `until` needs every k' as a `release` does. Walking the formula from
the top and following those choices (the witness) marks, for each subformula, the sample
times at which the verdict depends on it, and whether as itself or negated there.

The margin of a named definition is the smallest value it has at those times, counted in
the sense the formula needs it: its robustness where it is needed as itself, minus it
where it is needed negated (`not obs`, the `moving` of `moving -> low`). The binding
predicate has a margin equal to the formula's robustness, the others show how much slack
they keep, and a margin <= 0 means the formula fails there. A definition needed both ways
(``ho -> next ho``) shows its worst use, the smaller of the two. A definition the witness
never needs (an unchosen disjunct) has margin +inf ("not needed").
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.normalize import intervals_to_steps
from stlmission.compiler.semantics.algebras import EXACT
from stlmission.compiler.semantics.evaluator import Evaluator, hold
from stlmission.compiler.semantics.geometry import FramePose, check_pose_lengths
from stlmission.compiler.walk import formula_horizon


def witness_masks(
    formula: ir.Formula,
    signals: Mapping[str, np.ndarray],
    regions: Mapping[str, ir.Region],
    frames: Mapping[str, FramePose],
) -> dict[ir.Formula, np.ndarray]:
    """For each subformula of ``formula`` (intervals in steps), the boolean mask over
    k = 0..N of the times the exact robustness at k = 0 depends on it, following the
    best choice of every `or`, `eventually` and `until` on this trajectory (K = 1), as
    itself or negated (`witness_uses` keeps the two apart).

    These masks join both senses: a predicate p is also marked where only a `Not(p)`
    above it is needed. The discrete choice the exact planner fixes on a formula in
    negation normal form is each atom's (predicate or `Not(p)` node) first mask of
    `witness_uses`, the times it is needed as itself: with those the robustness is the
    minimum of each atom's margin over its times.
    """
    walk, length = _walk(formula, signals, regions, frames)
    return {f: _fold(m, length) for f, m in walk.masks.items()}


def witness_uses(
    formula: ir.Formula,
    signals: Mapping[str, np.ndarray],
    regions: Mapping[str, ir.Region],
    frames: Mapping[str, FramePose],
) -> dict[ir.Formula, tuple[np.ndarray, np.ndarray]]:
    """Like `witness_masks`, split by polarity: for each subformula the masks over
    k = 0..N of the times it is needed as itself and of those it is needed negated (under
    an odd number of `not`, or on the left of `->`). The robustness at 0 of any formula is
    the minimum, over its leaves (predicates, `true`, `false`), of each one's
    `signed_margin` over its two masks; every subformula's is at least the robustness."""
    walk, length = _walk(formula, signals, regions, frames)
    return {f: (_fold(positive, length), _fold(negative, length))
            for f, (positive, negative) in walk.uses.items()}


def signed_margin(trace: np.ndarray, positive: np.ndarray, negative: np.ndarray
                  ) -> np.ndarray | float:
    """The margin of a subformula of trace ``trace`` ((N+1,), or (K, N+1) for K
    realisations) needed as itself at the times ``positive`` and negated at the times
    ``negative`` (boolean over the last axis): the smallest of ``trace`` at the first and
    of ``-trace`` at the second, +inf where it is needed at neither."""
    trace = np.asarray(trace, dtype=float)
    values = np.concatenate([trace[..., positive], -trace[..., negative]], axis=-1)
    out = values.min(axis=-1, initial=np.inf)
    return float(out) if out.ndim == 0 else out


def definition_margins(
    mission: CompiledMission, signals: Mapping[str, np.ndarray],
    frames: Mapping[str, FramePose]
) -> dict[str, float]:
    """Margin of each named definition of ``mission`` on one trajectory (K = 1), the
    frames at ``frames`` (one pose each, timed or not): the smallest value the definition
    has where the spec needs it as itself, and of minus its value where the spec needs it
    negated (`not d`, the left of `d -> ...`), so that a margin <= 0 always means the
    spec fails there; one needed both ways shows the smaller (its worst use). The
    definition that decides the verdict has margin equal to the robustness; +inf: never
    needed."""
    spec = intervals_to_steps(mission.source.spec, mission.step)
    walk, _ = _walk(spec, signals, mission.regions, frames)
    margins: dict[str, float] = {}
    for definition in mission.definitions:
        formula = intervals_to_steps(definition.formula, mission.step)
        uses = walk.uses.get(formula)
        if uses is None:
            margins[definition.name] = float("inf")
            continue
        margins[definition.name] = float(signed_margin(walk.trace(formula), *uses))
    return margins


def _walk(formula: ir.Formula, signals: Mapping[str, np.ndarray],
          regions: Mapping[str, ir.Region], frames: Mapping[str, FramePose]
          ) -> tuple[_Witness, int]:
    """The witness of ``formula`` at k = 0 on held signals (masks over the N+1 samples
    and the held ones past them), and N+1."""
    length = next(iter(signals.values())).shape[2]
    check_pose_lengths(frames, length)
    pad = formula_horizon(formula, 1.0)
    padded = {k: hold(v, pad) for k, v in signals.items()}
    walk = _Witness(Evaluator(padded, dict(regions), dict(frames), EXACT))
    walk.visit(formula, np.eye(1, length + pad, 0, dtype=bool)[0], positive=True)
    return walk, length


def _fold(mask: np.ndarray, length: int) -> np.ndarray:
    """A mask over the held samples too as one over the N+1 samples: times past the end
    (held last sample) count as the last sample."""
    out = mask[:length].copy()
    if mask[length:].any():
        out[-1] = True
    return out


class _Witness:
    """Top-down walk marking the times each subformula is needed at, and in which sense:
    ``masks[f]`` all of them, ``uses[f]`` = (needed as itself, needed negated)."""

    def __init__(self, evaluator: Evaluator):
        self.evaluator = evaluator
        self.masks: dict[ir.Formula, np.ndarray] = {}
        self.uses: dict[ir.Formula, tuple[np.ndarray, np.ndarray]] = {}
        self.cache: dict[ir.Formula, np.ndarray] = {}

    def trace(self, f: ir.Formula) -> np.ndarray:
        if f not in self.cache:
            self.cache[f] = self.evaluator.formula(f)[0]
        return self.cache[f]

    def visit(self, f: ir.Formula, times: np.ndarray, positive: bool) -> None:
        """``times``: where f is needed; ``positive``: f counts as itself (not negated)."""
        if not times.any():
            return
        previous = self.masks.get(f)
        self.masks[f] = times.copy() if previous is None else previous | times
        if f not in self.uses:
            self.uses[f] = (np.zeros_like(times), np.zeros_like(times))
        self.uses[f][0 if positive else 1][times] = True
        if isinstance(f, ir.Not):
            self.visit(f.arg, times, not positive)
        elif isinstance(f, ir.Implies):
            self.visit(ir.Or((ir.Not(f.lhs), f.rhs)), times, positive)
        elif isinstance(f, ir.And | ir.Or):
            all_needed = isinstance(f, ir.And) == positive
            if all_needed:
                for arg in f.args:
                    self.visit(arg, times, positive)
            else:
                values = np.stack([self.trace(a) for a in f.args])
                best = values.argmax(axis=0) if positive else values.argmin(axis=0)
                for i, arg in enumerate(f.args):
                    self.visit(arg, times & (best == i), positive)
        elif isinstance(f, ir.Always | ir.Eventually):
            lo, hi = f.interval.lo, f.interval.hi
            all_needed = isinstance(f, ir.Always) == positive
            self.visit(f.arg, self._window(f.arg, times, lo, hi, all_needed, positive),
                       positive)
        elif isinstance(f, ir.Next):
            self.visit(f.arg, np.roll(times, 1) & (np.arange(times.size) > 0), positive)
        elif isinstance(f, ir.Until | ir.Release):
            self._until(f, times, positive)

    def _window(self, arg, times, lo, hi, all_needed, positive) -> np.ndarray:
        out = np.zeros_like(times)
        last = times.size - 1
        trace = self.trace(arg) if not all_needed else None
        for k in np.flatnonzero(times):
            a, b = min(k + lo, last), min(k + hi, last)
            if all_needed:
                out[a : b + 1] = True
            else:
                window = trace[a : b + 1]
                out[a + (window.argmax() if positive else window.argmin())] = True
        return out

    def _until(self, f: ir.Until | ir.Release, times: np.ndarray, positive: bool) -> None:
        """Counted in the sense f is needed in (l, r: its sides' traces, negated under a
        `not`), an until or a negated release is the disjunction max over k' in
        [k+a, k+b] of min(r(k'), min over [k, k'] of l): the best k' decides, with r at
        k' and l at every time up to it; a release or a negated until is the conjunction
        min over k' of max(r(k'), max over [k, k'] of l): every k' counts, each through
        the larger of r(k') and l at its best time in [k, k'] (the sides keep f's
        polarity: `not (a until b)` is `(not a) release (not b)`)."""
        sign = 1.0 if positive else -1.0
        lhs, rhs = sign * self.trace(f.lhs), sign * self.trace(f.rhs)
        conjunctive = isinstance(f, ir.Release) == positive
        lhs_times = np.zeros_like(times)
        rhs_times = np.zeros_like(times)
        last = times.size - 1
        for k in np.flatnonzero(times):
            first, stop = min(k + f.interval.lo, last), min(k + f.interval.hi, last)
            window = slice(first - k, stop - k + 1)
            side = lhs[k : stop + 1]
            if conjunctive:
                # the best left-hand value on [k, k'] and where it is (first of equals)
                running = np.maximum.accumulate(side)
                rises = np.concatenate([[True], side[1:] > running[:-1]])
                where = np.maximum.accumulate(np.where(rises, np.arange(side.size), 0))
                by_rhs = rhs[first : stop + 1] >= running[window]
                rhs_times[first : stop + 1] |= by_rhs
                lhs_times[k + where[window][~by_rhs]] = True
            else:
                candidates = np.minimum(rhs[first : stop + 1],
                                        np.minimum.accumulate(side)[window])
                choice = first + int(np.argmax(candidates))
                rhs_times[choice] = True
                lhs_times[k : choice + 1] = True
        self.visit(f.lhs, lhs_times, positive)
        self.visit(f.rhs, rhs_times, positive)
