"""The big-M encoding of a mission's formula as a mixed-integer program in HiGHS
(`highspy`'s modelling layer; docs/planner.md, "Warm start"), shared by the point-mass
(`milp`) and the exact-model (`kinematic_milp`) warm starts."""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass

import highspy
import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.language.errors import PlanningError
from stlmission.compiler.planning.milp_release import encode_release
from stlmission.compiler.planning.milp_rows import (
    GENERIC_ROW_BOUND,
    MARGIN_CAP,
    POSITION_BOUND,
    comparison_rows,
    negated_speed_rows,
    reads_speed,
    row_range,
)
from stlmission.compiler.semantics.geometry import deepest_margin, region_faces
from stlmission.compiler.walk import read_windows

__all__ = ["MARGIN_CAP", "POSITION_BOUND", "FrameOffset", "MilpEncoder", "flat",
           "model_status", "silent_model"]

AIM_TOLERANCE = 1e-7  # the MILP first asks for r >= cap - this (scaled units)
AIM_DEPTHS = (0.05, 0.1, 0.2, 0.4, 0.8)  # its next aims: r >= cap - each (scaled units)


@dataclass(frozen=True)
class FrameOffset:
    """The offset of an arm frame's point from the planned position: highspy variables
    (3, L) and their bounds ``lower``, ``upper`` [m] (3,) (`arm_reach.reach_box`)."""

    variables: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


class MilpEncoder:
    """The big-M encoding of a mission's formula into the HiGHS ``model``, over position
    and velocity expressions ``p``, ``v`` (dimension x L, highspy arrays of the same
    model); the caller adds the vehicle model. ``frame_offsets``: arm frame name -> its
    `FrameOffset`, whose position signals read p plus the offset (others read p)."""

    def __init__(self, model: highspy.Highs, mission: CompiledMission, p, v, cap: float = 1.0,
                 position_bounds: tuple[np.ndarray, np.ndarray] | None = None,
                 big_m: str = "tight",
                 frame_offsets: Mapping[str, FrameOffset] | None = None):
        m = mission
        self.model = model
        self.mission = mission
        self.L = m.steps + 1
        self.step = m.step
        self.p, self.v = p, v
        self.dimension = p.shape[0]
        self.cap = cap
        # "tight": the least big-M of each row (exact vehicle models); "loose": one generic
        # big-M (`GENERIC_ROW_BOUND`), whose point-mass paths warm-start the multirotor
        # NLP better. Both cap r and aim at the cap (`solve`).
        self.tight = big_m == "tight"
        if position_bounds is None:
            position_bounds = (np.full(self.dimension, -POSITION_BOUND),
                               np.full(self.dimension, POSITION_BOUND))
        self.position_bounds = position_bounds
        self.frame_offsets = dict(frame_offsets or {})
        self.r = model.addVariable(lb=-math.inf, ub=math.inf, name="r")
        self.frames = mission.frame_poses()
        for name, pose in self.frames.items():
            if pose.batch is not None:
                raise PlanningError(
                    f"frame '{name}' has a batch of {pose.batch} poses; the MILP plans for one")
            if pose.timed and pose.length != self.L:
                raise PlanningError(
                    f"frame '{name}' has a timed pose of {pose.length} samples; the MILP "
                    f"plans {self.L}")
        self.regions = m.regions
        self.z: dict[ir.Formula, object] = {}  # formula -> its L indicator variables
        self.times: dict[ir.Formula, set[int]] = {}
        self.solution: np.ndarray | None = None  # every column's value, after `solve`
        # why the MILP's optimum is not the formula's (an approximated or unconstrained
        # atom), filled by `encode`; empty: every atom is written exactly
        self.inexact: set[str] = set()
        self._columns: tuple[np.ndarray, np.ndarray] | None = None  # bounds, `_tight_rows`

    @property
    def exact(self) -> bool:
        """Whether every node the formula reads is written exactly (after `encode`): then,
        on the vehicle's exact model and position box, r's optimum is the largest
        robustness min(rho, cap) of any trajectory."""
        return not self.inexact

    def position(self, ref: ir.SignalRef) -> np.ndarray:
        """The rows (dimension, L) of a position signal: p, or p + its offset for an arm
        frame with a `FrameOffset`."""
        offset = self._offset(ref)
        return self.p if offset is None else self.p + offset.variables

    def position_reach(self, ref: ir.SignalRef) -> tuple[np.ndarray, np.ndarray]:
        """Per-axis bounds (lo, hi) of `position` of ``ref`` wherever the vehicle may be."""
        lo, hi = self.position_bounds
        offset = self._offset(ref)
        return (lo, hi) if offset is None else (lo + offset.lower, hi + offset.upper)

    def _offset(self, ref: ir.SignalRef) -> FrameOffset | None:
        frame = ref.frame
        return self.frame_offsets.get(frame.name) if isinstance(frame, ir.ArmPoint) else None

    # -- needed times, top-down -----------------------------------------------------------
    def support(self, f: ir.Formula, times: set[int]) -> None:
        """Record the samples at which ``f`` is needed, and, through `walk.read_windows`,
        those of its subformulas; atoms end the descent."""
        new = times - self.times.get(f, set())
        if not new:
            return
        self.times.setdefault(f, set()).update(new)
        if isinstance(f, (*ir.PREDICATE_TYPES, ir.Not)):
            return
        last = self.L - 1
        for child, lo, hi in read_windows(f):
            self.support(child, {min(k + j, last) for k in new for j in range(lo, hi + 1)})

    def var(self, f: ir.Formula):
        """The indicators of ``f`` at the L samples: binary for atoms, in [0, 1] else."""
        if f not in self.z:
            atom = isinstance(f, (*ir.PREDICATE_TYPES, ir.Not))
            self.z[f] = self.indicators(self.L, binary=atom)
        return self.z[f]

    def indicators(self, *shape: int, binary: bool = False):
        kind = highspy.HighsVarType.kInteger if binary else highspy.HighsVarType.kContinuous
        return self.model.addVariables(*shape, lb=0.0, ub=1.0, type=kind)

    def add(self, constraints) -> None:
        """Add a highspy array (or one expression) of constraints to the model."""
        if isinstance(constraints, np.ndarray):
            self.model.addConstrs(*constraints.ravel())
        else:
            self.model.addConstr(constraints)

    def clip(self, idx: np.ndarray) -> np.ndarray:
        return np.minimum(idx, self.L - 1)

    def encode(self) -> None:
        for f, times in self.times.items():
            T = np.array(sorted(times))
            z = self.var(f)
            if isinstance(f, ir.And):
                for a in f.args:
                    self.add(z[T] <= self.var(a)[T])
            elif isinstance(f, ir.Or):
                self.add(z[T] <= sum(self.var(a)[T] for a in f.args))
            elif isinstance(f, ir.Always):
                c = self.var(f.arg)
                for j in range(f.interval.lo, f.interval.hi + 1):
                    self.add(z[T] <= c[self.clip(T + j)])
            elif isinstance(f, ir.Eventually):
                c = self.var(f.arg)
                self.add(z[T] <= sum(
                    c[self.clip(T + j)] for j in range(f.interval.lo, f.interval.hi + 1)))
            elif isinstance(f, ir.Next):
                self.add(z[T] <= self.var(f.arg)[self.clip(T + 1)])
            elif isinstance(f, ir.Until):
                self._until(f, T, z)
            elif isinstance(f, ir.Release):
                encode_release(self, f, T, z)
            elif isinstance(f, (*ir.PREDICATE_TYPES, ir.Not)):
                self._atom(f, T, z)
            elif isinstance(f, ir.FalseF):
                self.add(z[T] <= 0.0)
            elif not isinstance(f, ir.TrueF):  # true: any z (its robustness is +inf)
                self.inexact.add(f"{type(f).__name__} unconstrained")

    def _until(self, f: ir.Until, T: np.ndarray, z) -> None:
        lo, hi = f.interval.lo, f.interval.hi
        lhs, rhs = self.var(f.lhs), self.var(f.rhs)
        previous = None
        for j in range(0, hi - lo + 1):  # level j: window of j remaining steps
            S = self.clip(T + hi - j)
            level = self.indicators(self.L)
            self.add(level[S] <= lhs[S])
            if previous is None:
                self.add(level[S] <= rhs[S])
            else:
                self.add(level[S] <= rhs[S] + previous[self.clip(S + 1)])
            previous = level
        self.add(z[T] <= previous[self.clip(T + lo)])
        for j in range(lo):
            self.add(z[T] <= lhs[self.clip(T + j)])

    # -- atoms: z = 1 implies margin >= r -------------------------------------------------
    # A row is (expression, lo, hi): lo <= expression <= hi wherever the vehicle may be. Its
    # big-M is cap - lo, the least that makes `row >= r - M (1 - z)` void at z = 0; tight
    # constants keep the LP relaxation (and so HiGHS's bound) close to the true optimum.
    # (lo, hi are floats, or arrays over the L samples for a region in a timed frame)
    def _implies(self, rows: list, T: np.ndarray, z) -> None:
        for row, lo, _ in rows:
            self.add(row[T] + (self.cap - _at(lo, T)) * (1 - z[T]) >= self.r)

    def _any(self, rows: list, T: np.ndarray, z) -> None:
        pick = self.indicators(len(rows), self.L, binary=True)
        self.add(pick[:, T].sum(axis=0) >= z[T])
        for i, (row, lo, _) in enumerate(rows):
            self.add(row[T] + (self.cap - _at(lo, T)) * (1 - pick[i, T]) >= self.r)

    def _atom(self, f: ir.Formula, T: np.ndarray, z) -> None:
        negated = isinstance(f, ir.Not)
        pred = f.arg if negated else f
        speed = not isinstance(pred, ir.InRegion) and reads_speed(pred)
        if negated and speed:  # the negation's own inner rows (`negated_speed_rows`)
            rows, negated = negated_speed_rows(pred, self.position, self.v), False
            rows = None if rows is None else self._tight_rows(rows)
        else:
            rows = self._pred_rows(pred)
        if rows is None:
            self.inexact.add("a predicate that is not linear is unconstrained")
            return  # not linear: unconstrained
        if speed:
            self.inexact.add("speed is written by inner polyhedral approximations")
        conj, disj = rows
        if negated:  # not(all of conj) = any of -conj; not(any of disj) = all of -disj
            conj, disj = ([(-r, -hi, -lo) for r, lo, hi in disj],
                          [(-r, -hi, -lo) for r, lo, hi in conj])
        if conj:
            self._implies(conj, T, z)
        if disj:
            self._any(disj, T, z)

    def robustness_bound(self, f: ir.Formula) -> float:
        """An upper bound on the robustness of ``f`` anywhere in the position box: the
        deepest point of a region (a small LP), the farthest of its faces for `outside`,
        min over `and`, max over `or`; unknown atoms give +inf. It caps r, and with it the
        big-Ms, so HiGHS proves an optimum as soon as it reaches, e.g., half a goal's width.
        """
        if isinstance(f, ir.And):
            return min(self.robustness_bound(a) for a in f.args)
        if isinstance(f, ir.Or):
            return max(self.robustness_bound(a) for a in f.args)
        if isinstance(f, ir.Always | ir.Eventually | ir.Next):
            return self.robustness_bound(f.arg)
        if isinstance(f, ir.Until):
            return self.robustness_bound(f.rhs)
        if isinstance(f, ir.Release):
            return max(self.robustness_bound(f.lhs), self.robustness_bound(f.rhs))
        negated = isinstance(f, ir.Not)
        pred = f.arg if negated else f
        if not (isinstance(pred, ir.InRegion) and isinstance(pred.expr, ir.SignalRef)
                and pred.expr.name == "position" and pred.expr.component is None):
            return math.inf
        normals, offsets = region_faces(self.regions[pred.region], self.frames)
        rows = self._face_rows(normals, offsets, pred.scale, pred.expr)
        if negated:
            return max(float(np.max(-lo)) for _, lo, _ in rows)
        if normals.ndim == 2:
            return deepest_margin(normals / pred.scale, offsets / pred.scale,
                                  self.position_bounds)
        # a timed frame: the deepest over its distinct poses (a move has a few)
        faces = np.unique(np.concatenate([normals.reshape(self.L, -1), offsets], axis=1),
                          axis=0)
        F = offsets.shape[1]
        return max(deepest_margin(face[: 3 * F].reshape(F, 3) / pred.scale,
                                  face[3 * F:] / pred.scale, self.position_bounds)
                   for face in faces)

    def _face_rows(self, normals: np.ndarray, offsets: np.ndarray, scale: float,
                   ref: ir.SignalRef) -> list:
        """(b - n p) / scale per face, p the position of ``ref``, bounded over the position
        box (loosely: by a generic bound, see `__init__`). Faces (F, 3), (F,) of a fixed
        region, or (L, F, 3), (L, F) of a region in a timed frame: then n, b and the bounds
        vary per sample."""
        lo, hi = self.position_reach(ref)
        point = self.position(ref)
        rows = []
        timed = normals.ndim == 3
        for f in range(normals.shape[-2]):
            n, b = normals[..., f, :], offsets[..., f]
            # n . p per sample: (3,) @ (3, L), or (L, 3) against (3, L) column by column
            n_p = (n.T * point).sum(axis=0) if timed else n @ point
            b = b if timed else float(b)
            if not self.tight:
                M = (GENERIC_ROW_BOUND + float(np.abs(offsets).max())) / scale
                rows.append(((b - n_p) / scale, self.cap - M, M - self.cap))
                continue
            reach = (np.maximum(n * lo, n * hi).sum(axis=-1),
                     np.minimum(n * lo, n * hi).sum(axis=-1))
            rows.append(((b - n_p) / scale, (b - reach[0]) / scale, (b - reach[1]) / scale))
        return rows

    def _pred_rows(self, pred: ir.Predicate):
        """(rows that must all hold, rows of which one must hold) of a predicate, each
        row (scaled margin, lo, hi); None when not linear."""
        if isinstance(pred, ir.InRegion):
            if not (isinstance(pred.expr, ir.SignalRef) and pred.expr.name == "position"
                    and pred.expr.component is None):
                return None
            normals, offsets = region_faces(self.regions[pred.region], self.frames)
            return self._face_rows(normals, offsets, pred.scale, pred.expr), []
        rows = comparison_rows(pred, self.position, self.v)
        return None if rows is None else self._tight_rows(rows)

    def _tight_rows(self, rows):
        """(conj, disj) comparison rows with, for the tight big-M, the least and largest
        value of each row over the model's column bounds (`milp_rows.row_range`) in place
        of the generic ones, which need not hold for a vehicle with large bounds; a row
        with an unbounded column keeps the generic bound and makes the encoding inexact."""
        if not self.tight:
            return rows
        if self._columns is None:
            lp = self.model.getLp()
            self._columns = (np.asarray(lp.col_lower_, dtype=float),
                             np.asarray(lp.col_upper_, dtype=float))
        out = []
        for part in rows:
            tight = []
            for row, lo, hi in part:
                bounds = row_range(row, *self._columns)
                if bounds is None:
                    self.inexact.add("a comparison over unbounded columns")
                    tight.append((row, lo, hi))
                else:
                    tight.append((row, *bounds))
            out.append(tight)
        return tuple(out)

    def solve(self, penalty, time_limit: float, gap: float, node_limit: int = 0) -> str:
        """Maximise r (<= the cap) minus ``penalty`` (a highspy expression or 0) with the
        formula true at 0, under the vehicle model the caller added; the status: "optimal"
        (within ``gap``), "feasible (<limit>)" when a limit stopped HiGHS with a solution,
        else HiGHS's model status. The solution is then in `value`.

        The cap is lowered to `robustness_bound` of the formula, and HiGHS first aims at
        it: with r >= cap - ``AIM_TOLERANCE`` fixed, bound propagation is strong and HiGHS
        finds a trajectory or proves there is none much faster than by optimising r. When
        the aim fails it aims lower, at cap - each of `AIM_DEPTHS` in turn (those solves
        share one ``time_limit``), and optimises r (from the first level it reaches up to
        the optimum); only when none is reached does it optimise r free, as a last solve.
        ``node_limit`` > 0 also stops each solve after that many branch-and-bound nodes.
        Above the optimum a level is usually proven out at once (the conflict that caps r
        is linear: two conjuncts on one coordinate); below it the floor keeps propagation
        strong: on specs/handover_arm.stl the free solve took 9 s, the levels 1-2 s.
        """
        self.cap = min(self.cap, self.robustness_bound(self.mission.formula))
        self.support(self.mission.formula, {0})
        self.encode()
        self.add(self.var(self.mission.formula)[0] == 1)
        model = self.model
        model.setOptionValue("mip_rel_gap", float(gap))
        if node_limit > 0:
            model.setOptionValue("mip_max_nodes", int(node_limit))
        self.solution = None
        status = "not run"
        aims = [self.cap - AIM_TOLERANCE] if math.isfinite(self.cap) else []
        levels = [self.cap - depth for depth in AIM_DEPTHS] if aims else []
        deadline = None
        for floor in [*aims, *levels, -math.inf]:
            limit = float(time_limit)
            if floor in levels:
                deadline = deadline or time.perf_counter() + limit
                limit = deadline - time.perf_counter()
                if limit <= 0.0:
                    continue
            model.setOptionValue("time_limit", limit)
            model.changeColBounds(self.r.index, floor, self.cap)
            model.maximize(self.r - penalty)
            status = model_status(model)
            if status == "optimal" or status.startswith("feasible"):
                self.solution = np.asarray(model.getSolution().col_value)
                break
        return status

    def value(self, variables) -> np.ndarray | float | None:
        """The solution's values of highspy variables (an array or one); None without one."""
        if self.solution is None:
            return None
        if isinstance(variables, np.ndarray):
            index = np.vectorize(lambda x: x.index, otypes=[int])(variables)
            return self.solution[index]
        return float(self.solution[variables.index])



def _at(bound, T: np.ndarray):
    """A row bound at the samples T: a float as it is, an array (L,) indexed."""
    return bound[T] if isinstance(bound, np.ndarray) else bound


def silent_model() -> highspy.Highs:
    """An empty HiGHS model that prints nothing (not even its banner)."""
    model = highspy.Highs()
    model.silent()
    return model


def model_status(model: highspy.Highs) -> str:
    """"optimal", "feasible (<HiGHS limit>)" with a solution short of optimal, else HiGHS's
    model status in lower case (e.g. "infeasible")."""
    status = model.getModelStatus()
    name = model.modelStatusToString(status).lower()
    if status == highspy.HighsModelStatus.kOptimal:
        return "optimal"
    if status == highspy.HighsModelStatus.kSolutionLimit:
        # HiGHS's "solution limit" covers its node limit, the only such limit set here
        name = "node limit reached"
    if model.getInfo().primal_solution_status == 2:  # a feasible point
        return f"feasible ({name})"
    return name


def flat(bounds: np.ndarray) -> list[float]:
    """Bounds of a highspy variable array (row-major, as `addVariables` lists them);
    HiGHS's infinity is inf."""
    return np.asarray(bounds, dtype=float).ravel().tolist()
