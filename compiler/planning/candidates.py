"""The margin rows any discrete choice of a formula may select, and the selector values of
one choice set (docs/planner.md, "Re-planning"): the exact NLP is built once over these
rows, and a choice set only changes its selector parameters."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.planning.choices import AtomChoice, atoms_of
from stlmission.compiler.walk import read_windows


@dataclass(frozen=True)
class AtomCandidates:
    """One atom's candidate rows: the times (sorted) it may be needed at from k = 0, and
    its predicate's component count. A predicate has ``components`` rows per time (all
    must hold when the time is selected); a negated predicate one row per time, the
    selected component's (-margin)."""

    atom: ir.Formula
    times: np.ndarray
    components: int

    @property
    def negated(self) -> bool:
        return isinstance(self.atom, ir.Not)

    @property
    def rows(self) -> int:
        return self.times.size * (1 if self.negated else self.components)


def reachable_masks(formula: ir.Formula, length: int) -> dict[ir.Formula, np.ndarray]:
    """For each subformula of an NNF ``formula`` (intervals in steps), the (length,) mask
    of the samples its value may be read at from k = 0 under any choice of every or,
    eventually and until (times past the end read the last sample, as the witness does)."""
    masks: dict[ir.Formula, np.ndarray] = {formula: np.eye(1, length, 0, dtype=bool)[0]}
    order = [formula]
    last = length - 1
    while order:  # parents before children: a child's mask is final when it is popped
        f = order.pop(0)
        for child, lo, hi in read_windows(f):
            read = np.zeros(length, dtype=bool)
            for k in np.flatnonzero(masks[f]):
                read[min(k + lo, last): min(k + hi, last) + 1] = True
            if child in masks:
                if not (read & ~masks[child]).any():
                    continue
                masks[child] = masks[child] | read
            else:
                masks[child] = read
            order.append(child)
    return masks


def atom_candidates(formula: ir.Formula, length: int,
                    component_count: dict[ir.Formula, int]) -> tuple[AtomCandidates, ...]:
    """Every atom of ``formula`` with the times it may be needed at; ``component_count``:
    atom -> its predicate's component count."""
    masks = reachable_masks(formula, length)
    return tuple(AtomCandidates(atom, np.flatnonzero(masks[atom]), component_count[atom])
                 for atom in atoms_of(formula) if masks.get(atom) is not None
                 and masks[atom].any())


def selectors(candidates: tuple[AtomCandidates, ...], choices: tuple[AtomChoice, ...]
              ) -> tuple[np.ndarray, np.ndarray]:
    """(row selector (R,), component selectors (R x C flattened, per negated row)) of one
    choice set: a candidate row is selected (1) when its atom is needed at its time; a
    negated row's component selector is one-hot on the chosen component. ValueError for a
    choice outside the candidates (a bug: the witness reads only reachable samples)."""
    by_atom = {c.atom: c for c in choices}
    active, pick = [], []
    for cand in candidates:
        chosen = by_atom.pop(cand.atom, None)
        on = np.zeros(cand.times.size)
        which = np.zeros((cand.times.size, cand.components))
        if chosen is not None:
            index = np.searchsorted(cand.times, chosen.times)
            if (index >= cand.times.size).any() or \
                    (cand.times[np.minimum(index, cand.times.size - 1)] != chosen.times).any():
                raise ValueError(f"a choice of {cand.atom} needs samples outside the ones "
                                 f"its formula can read")
            on[index] = 1.0
            if cand.negated:
                which[index, chosen.component.astype(int)] = 1.0
        if cand.negated:
            active.append(on)
            pick.append(which.ravel())
        else:
            active.append(np.repeat(on, cand.components))
    if by_atom:
        raise ValueError(f"choices for atoms the formula does not have: {list(by_atom)}")
    empty = np.zeros(0)
    return (np.concatenate(active) if active else empty,
            np.concatenate(pick) if pick else empty)
