"""The exact method's discrete choices, read on a trajectory: for every atom the times
it is needed under the witness of the exact robustness, and for an avoided region the
face per time (docs/planner.md, "Discrete choices"); and the warm-start record `Guess`."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import casadi
import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.semantics.casadi_margins import predicate_components, state_signals
from stlmission.compiler.semantics.margins import witness_uses
from stlmission.compiler.semantics.trajectory import mission_signals
from stlmission.compiler.walk import children

# components(predicate, times) -> the predicate's component rows (1 x len(times)), CasADi
Components = Callable[[ir.Predicate, np.ndarray], list]


@dataclass(frozen=True)
class AtomChoice:
    """One atom (predicate or negated predicate) with the times it is needed and, per
    time, which of its components must hold: ``component[j] = -1`` means all (a
    conjunction: predicate in NNF), ``i >= 0`` means component i (negated predicate: a
    disjunction of its negated components)."""

    atom: ir.Formula
    times: np.ndarray
    component: np.ndarray


@dataclass(frozen=True)
class Guess:
    """A warm start: states (nx, N+1) and inputs (nu, N) (None: a multirotor starts from
    zero rotor-force rates); how it was found; MILP statistics: status, time [s], its
    common margin r, and whether r is proven the largest robustness of the vehicle's model.
    """

    states: np.ndarray
    source: str
    milp_status: str = ""
    milp_time: float = math.nan
    milp_margin: float = math.nan
    inputs: np.ndarray | None = None
    global_optimum: bool = False


def atoms_of(f: ir.Formula) -> list[ir.Formula]:
    """Distinct atom nodes (predicates and negated predicates) of an NNF formula."""
    out: list[ir.Formula] = []

    def visit(g: ir.Formula) -> None:
        if isinstance(g, ir.PREDICATE_TYPES) or (
                isinstance(g, ir.Not) and isinstance(g.arg, ir.PREDICATE_TYPES)):
            if g not in out:
                out.append(g)
            return
        for child in children(g):
            visit(child)

    visit(f)
    return out


def numeric_components(atom_pred: ir.Predicate, signals: Mapping[str, casadi.DM], regions,
                       frames, length: int) -> np.ndarray:
    """Component margins (C, L) of a predicate on numeric signals (width, L)."""
    rows = predicate_components(atom_pred, signals, regions, frames, length)
    return np.vstack([np.array(casadi.DM(r)).reshape(1, -1) for r in rows])


def atom_choices(mission: CompiledMission, states: np.ndarray, trajectory,
                 signals: Mapping[str, casadi.DM] | None = None) -> list[AtomChoice]:
    """The exact decomposition's choices on a trajectory (docs/planner.md).

    ``trajectory`` is the same trajectory as a table (for `witness_uses`' signals);
    ``signals`` its NLP-side signals (default: a multirotor's, from ``states``).
    """
    if signals is None:
        signals = state_signals(casadi.DM(states), mission.rotor_count,
                                mission.force_coefficient)
    # each atom (a predicate, or a Not(p) node) where it is needed as itself: p is also
    # walked through where only a Not(p) above it is needed, and asking p >= t there too
    # would contradict -p >= t
    uses = witness_uses(mission.formula, mission_signals(mission, trajectory)[0],
                        mission.regions, mission.frame_poses())
    regions = mission.regions
    frames = mission.frame_poses()
    out = []
    for atom in atoms_of(mission.formula):
        mask = uses[atom][0] if atom in uses else None
        if mask is None or not mask.any():
            continue
        times = np.flatnonzero(mask)
        if isinstance(atom, ir.Not):
            comps = numeric_components(atom.arg, signals, regions, frames, states.shape[1])
            component = np.argmax(-comps[:, times], axis=0)
        else:
            component = np.full(times.size, -1)
        out.append(AtomChoice(atom, times, component))
    return out


def choice_margins(choices: list[AtomChoice], components: Components):
    """Every margin component the exact decomposition needs, stacked into a column (CasADi):
    all components of a predicate at its times, the chosen one of a negated predicate.
    ``components(pred, times)`` gives the predicate's component rows (1 x len(times))."""
    margins = []
    for choice in choices:
        negated = isinstance(choice.atom, ir.Not)
        pred = choice.atom.arg if negated else choice.atom
        if negated:
            for i in np.unique(choice.component):
                idx = choice.times[choice.component == i]
                margins.append(-components(pred, idx)[int(i)])
        else:
            margins += components(pred, choice.times)
    if not margins:
        return casadi.SX.zeros(0, 1)
    return casadi.horzcat(*margins).T


def sliced_components(signals, regions, frames, length: int,
                      heading_epsilon: float | None = None) -> Components:
    """`choice_margins`' components from whole-trajectory signals (width x ``length``;
    ``heading_epsilon``: `casadi_margins.expr_value`)."""
    def components(pred: ir.Predicate, times: np.ndarray) -> list:
        rows = predicate_components(pred, signals, regions, frames, length, heading_epsilon)
        return [row[:, times.tolist()] for row in rows]
    return components


def mapped_components(states, column_signals: Callable[[casadi.SX], dict], regions,
                      frames) -> Components:
    """`choice_margins`' components as one function of a single state column, mapped over
    the columns of ``states`` (CasADi MX, nx x L) at the needed times.

    ``column_signals(x)`` gives the signals (width x 1) of one state column. CasADi then
    differentiates a one-sample function per predicate instead of an SX graph over the
    whole trajectory, which builds the NLP faster.
    """
    x = casadi.SX.sym("x", states.shape[0])
    signals = column_signals(x)

    def components(pred: ir.Predicate, times: np.ndarray) -> list:
        rows = casadi.vertcat(*predicate_components(pred, signals, regions, frames, 1))
        mapped = casadi.Function("components", [x], [rows]).map(int(times.size))
        out = mapped(states[:, times.tolist()])
        return [out[i, :] for i in range(out.shape[0])]
    return components
