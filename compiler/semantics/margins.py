"""Per-predicate margins: where does the formula need each named predicate, and by
how much does the trajectory meet it there?

The exact robustness is decided by a chain of choices: an `or` or `eventually` picks
its best operand or time, an `and` or `always` needs all of them. Walking the formula
from the top and following those choices (the witness) marks, for each subformula, the
sample times at which the verdict depends on it. The margin of a named definition is
the smallest robustness it has at those times: the binding predicate has a margin equal
to the formula's robustness, the others show how much slack they keep. A definition the
witness never needs (an unchosen disjunct) has margin +inf ("not needed").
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
    best choice of every `or`, `eventually` and `until` on this trajectory (K = 1).

    On a formula in negation normal form this is the discrete choice the exact planner
    fixes: with it, the robustness is the minimum of each predicate's margin over its
    mask (a `Not(p)` node: of -p's margin).
    """
    length = next(iter(signals.values())).shape[2]
    check_pose_lengths(frames, length)
    pad = formula_horizon(formula, 1.0)
    padded = {k: hold(v, pad) for k, v in signals.items()}
    evaluator = Evaluator(padded, dict(regions), dict(frames), EXACT)
    walk = _Witness(evaluator)
    walk.visit(formula, np.eye(1, length + pad, 0, dtype=bool)[0], positive=True)
    return {f: m[:length] | _tail(m, length)
            for f, m in walk.masks.items()}


def _tail(mask: np.ndarray, length: int) -> np.ndarray:
    """Times past the end (held last sample) count as the last sample."""
    out = np.zeros(length, dtype=bool)
    if mask[length:].any():
        out[-1] = True
    return out


def definition_margins(
    mission: CompiledMission, signals: Mapping[str, np.ndarray],
    frames: Mapping[str, FramePose]
) -> dict[str, float]:
    """Margin of each named definition of ``mission`` on one trajectory (K = 1), the
    frames at ``frames`` (one pose each, timed or not)."""
    spec = intervals_to_steps(mission.source.spec, mission.step)
    length = next(iter(signals.values())).shape[2]
    check_pose_lengths(frames, length)
    pad = formula_horizon(spec, 1.0)
    padded = {k: hold(v, pad) for k, v in signals.items()}
    evaluator = Evaluator(padded, dict(mission.regions), dict(frames), EXACT)
    walk = _Witness(evaluator)
    walk.visit(spec, np.eye(1, length + pad, 0, dtype=bool)[0], positive=True)
    margins: dict[str, float] = {}
    for definition in mission.definitions:
        formula = intervals_to_steps(definition.formula, mission.step)
        mask = walk.mask_of(formula)
        if mask is None or not mask.any():
            margins[definition.name] = float("inf")
            continue
        trace = evaluator.formula(formula)[0]
        margins[definition.name] = float(trace[mask].min())
    return margins


class _Witness:
    """Top-down walk marking the times each subformula is needed at."""

    def __init__(self, evaluator: Evaluator):
        self.evaluator = evaluator
        self.masks: dict[ir.Formula, np.ndarray] = {}
        self.cache: dict[ir.Formula, np.ndarray] = {}

    def trace(self, f: ir.Formula) -> np.ndarray:
        if f not in self.cache:
            self.cache[f] = self.evaluator.formula(f)[0]
        return self.cache[f]

    def mask_of(self, f: ir.Formula) -> np.ndarray | None:
        return self.masks.get(f)

    def visit(self, f: ir.Formula, times: np.ndarray, positive: bool) -> None:
        """``times``: where f is needed; ``positive``: f counts as itself (not negated)."""
        if not times.any():
            return
        previous = self.masks.get(f)
        self.masks[f] = times.copy() if previous is None else previous | times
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

    def _until(self, f, times, positive) -> None:
        lhs, rhs = self.trace(f.lhs), self.trace(f.rhs)
        if isinstance(f, ir.Release):
            lhs, rhs = -lhs, -rhs
            positive = not positive
        lhs_times = np.zeros_like(times)
        rhs_times = np.zeros_like(times)
        last = times.size - 1
        for k in np.flatnonzero(times):
            candidates = []
            for kp in range(min(k + f.interval.lo, last), min(k + f.interval.hi, last) + 1):
                candidates.append(min(rhs[kp], lhs[k : kp + 1].min()))
            choice = min(k + f.interval.lo, last) + (
                int(np.argmax(candidates)) if positive else int(np.argmin(candidates))
            )
            rhs_times[choice] = True
            lhs_times[k : choice + 1] = True
        self.visit(f.lhs, lhs_times, positive if not isinstance(f, ir.Release) else not positive)
        self.visit(f.rhs, rhs_times, positive if not isinstance(f, ir.Release) else not positive)
