"""The exact method's discrete choices, found by the tool (no hand-made guess).

Steps 1-2 (the warm start) live in `milp`; this module has the warm-start record
(`Guess`) and steps 3-4 (the choices and their margins).

Method (documented in the README of the planner too):

1. **Point-mass MILP** (`milp.coarse_milp_guess`, HiGHS). The vehicle is a point mass
   p_{k+1} = p_k + Ts v_k + Ts^2/2 a_k, v_{k+1} = v_k + Ts a_k with |a_i| <= a_max and
   |v_i| <= v_cap, starting at rest at the mission's start. ``a_max`` is
   ``ACCELERATION_FRACTION`` of the vehicle's vertical thrust margin
   (sum of the rotors' max force along body z minus the weight, over the mass), a
   conservative share so the full dynamics can follow. The formula is encoded with the
   standard one-sided big-M encoding (Raman et al. 2014): every atom occurrence at a time
   gets a binary z (z = 1 implies its margin >= r), and/or/always/eventually/until/next
   nodes get continuous z in [0, 1] bounded by their children (z <= child for a
   conjunction, z <= sum of children for a disjunction, the until by its recursion).
   With atoms binary this is sound: a node with z > 0 is satisfied with margin r. The top
   node has z = 1; the MILP maximises the common margin r (capped at ``MARGIN_CAP``) minus
   a small L1 penalty on acceleration (smooth warm starts).
   Atoms encoded: `position in/outside region` (one binary per face for outside), affine
   comparisons of position / velocity components, and `speed` against constants
   (speed >= c as "some |v_i| >= c", speed <= c as "every |v_i| <= c / sqrt 3": inner,
   i.e. sound, polyhedral approximations). Any other atom (rotor speed, attitude,
   heading/course) is left unconstrained (treated as satisfiable): yaw is free to follow
   the course and hover rotor speeds meet the paper's band, and the exact NLP enforces
   them anyway.
2. **Warm start**: the MILP positions and velocities, yaw following the course of motion
   (held when slower than 2 cm/s), level attitude, hover rotor forces.
3. **Masks** (`atom_choices`): `margins.witness_masks` on that warm start gives, for every
   atom, the times it is needed under the best choice of every or/eventually/until; an
   outside-a-region atom also needs a face per time (the one with the largest margin on
   the warm start). The exact NLP (`transcribe`) then keeps every margin >= t.
4. After the solve, `planner.plan_mission` re-takes the masks from the verified solution and
   re-solves warm while the verified exact robustness improves.

If HiGHS finds no incumbent within its time limit the warm start is hover at the start.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import casadi
import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.semantics.casadi_margins import predicate_components, state_signals
from stlmission.compiler.semantics.margins import witness_masks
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
    """The exact decomposition's choices on a trajectory (see the module docstring).

    ``trajectory`` is the same trajectory as a table (for `witness_masks`' signals);
    ``signals`` its NLP-side signals (default: a multirotor's, from ``states``).
    """
    if signals is None:
        signals = state_signals(casadi.DM(states), mission.rotor_count,
                                mission.force_coefficient)
    masks = witness_masks(mission.formula, mission_signals(mission, trajectory)[0],
                          mission.regions, mission.frame_poses())
    regions = mission.regions
    frames = mission.frame_poses()
    out = []
    for atom in atoms_of(mission.formula):
        mask = masks.get(atom)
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
    ``heading_epsilon``: `casadi_predicates.expr_value`)."""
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
    whole trajectory: the handover NLP builds 3x faster (1.3 s -> 0.43 s), same solution.
    """
    x = casadi.SX.sym("x", states.shape[0])
    signals = column_signals(x)

    def components(pred: ir.Predicate, times: np.ndarray) -> list:
        rows = casadi.vertcat(*predicate_components(pred, signals, regions, frames, 1))
        mapped = casadi.Function("components", [x], [rows]).map(int(times.size))
        out = mapped(states[:, times.tolist()])
        return [out[i, :] for i in range(out.shape[0])]
    return components
