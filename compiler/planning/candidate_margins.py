"""The margin rows of an exact NLP over candidate atoms and times (`candidates`): each
atom's rows one one-sample CasADi function of (state, poses[, component selector]),
mapped over its candidate times; shared by the whole-horizon NLP (`exact_nlp`) and the
windowed re-plan's (`window_nlp`)."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import casadi
import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.planning.candidates import AtomCandidates
from stlmission.compiler.planning.choices import atoms_of
from stlmission.compiler.semantics.casadi_margins import (
    POSE_ROWS,
    SymbolicPose,
    predicate_components,
    state_signals,
)

# atom -> its predicate's component count, to the candidate atoms and times
CandidatesOf = Callable[[dict[ir.Formula, int]], tuple[AtomCandidates, ...]]


def margin_rows(mission: CompiledMission, frame_names: Sequence[str], X: casadi.MX,
                poses: dict[str, casadi.MX], candidates_of: CandidatesOf
                ) -> tuple[tuple[AtomCandidates, ...], casadi.MX, casadi.MX]:
    """(the candidate atoms, the component selector parameters, the margin of every
    candidate row) over the columns of ``X`` (nx x L) and ``poses`` (name -> 12 x L); a
    candidate time is a column of ``X``. A negated predicate's row is the selected
    component's -margin."""
    nx = int(X.shape[0])
    x = casadi.SX.sym("x", nx)
    pose_symbols = [casadi.SX.sym(f"pose_{name}", POSE_ROWS) for name in frame_names]
    signals = state_signals(x, mission.rotor_count, mission.force_coefficient,
                            mission.vehicle.layout)
    frames = {name: SymbolicPose(symbol)
              for name, symbol in zip(frame_names, pose_symbols, strict=True)}
    components = {}
    for atom in atoms_of(mission.formula):
        pred = atom.arg if isinstance(atom, ir.Not) else atom
        components[atom] = casadi.vertcat(*predicate_components(
            pred, signals, mission.regions, frames, 1))
    candidates = candidates_of({a: int(rows.shape[0]) for a, rows in components.items()})
    pick_count = sum(c.times.size * c.components for c in candidates if c.negated)
    pick = casadi.MX.sym("pick", pick_count)
    blocks, offset = [], 0
    for cand in candidates:
        rows, times = components[cand.atom], cand.times.tolist()
        inputs = [X[:, times], *(poses[name][:, times] for name in frame_names)]
        if cand.negated:  # the selected component's -margin, one row per time
            chosen = casadi.SX.sym("chosen", cand.components)
            column = casadi.Function("atom_row", [x, *pose_symbols, chosen],
                                     [-casadi.dot(chosen, rows)])
            size = cand.times.size * cand.components
            inputs.append(casadi.reshape(pick[offset: offset + size], cand.components,
                                         cand.times.size))
            offset += size
        else:
            column = casadi.Function("atom_rows", [x, *pose_symbols], [rows])
        blocks.append(casadi.vec(column.map(len(times))(*inputs)))
    margins = casadi.vertcat(*blocks) if blocks else casadi.MX(0, 1)
    return candidates, pick, margins


def row_times(candidates: tuple[AtomCandidates, ...]) -> np.ndarray:
    """The sample (column) each margin row reads, in the order of `candidates.selectors`."""
    if not candidates:
        return np.zeros(0, int)
    return np.concatenate([c.times if c.negated else np.repeat(c.times, c.components)
                           for c in candidates])
