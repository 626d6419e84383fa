"""The point-mass MILP warm start of the planner (steps 1-2 of `choices`' method).

The MILPs are written in HiGHS's own modelling layer (`highspy`: variable arrays with
NumPy-style expressions) and solved by HiGHS. cvxpy wrote the same big-M encoding for the
same solver, but its import (0.55 s: it loads scipy.stats) and canonicalisation (0.2 s)
were a quarter of `stlmission plan`'s wait for the warm start; highspy imports in 0.1 s.
`stlmission plan` runs this module in a forked process (`experiments.warm_start`) while
the NLP's libraries load.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import highspy
import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.planning.choices import Guess
from stlmission.compiler.semantics.geometry import deepest_margin, region_faces
from stlmission.compiler.walk import children

ACCELERATION_FRACTION = 0.1  # share of the vertical thrust margin the MILP may use [-]
VELOCITY_CAP = 1.0  # [m/s] per axis in the MILP
POSITION_BOUND = 20.0  # [m] per axis in the MILP (only for big-M constants)
MARGIN_CAP = 1.0  # the MILP's common margin is capped here (scaled units)
ACCELERATION_PENALTY = 1e-3  # weight of mean |a| [s^2/m] in the MILP objective
MILP_TIME_LIMIT = 4.0  # [s]
YAW_SPEED = 0.02  # [m/s] below this the warm start holds its yaw
MIN_COARSE_STEPS = 15  # the MILP's clock is coarsened while it keeps this many steps
AIM_TOLERANCE = 1e-7  # the MILP first asks for r >= cap - this (scaled units)
# the MILP on a kinematic vehicle's exact model: "optimal" means within 0.01 %
EXACT_MODEL_GAP = 1e-4
EXACT_MODEL_TIME_LIMIT = 30.0  # [s]



# ----------------------------------------------------------------------------- the MILP


def _affine(e: ir.Expr, p, v):
    """HiGHS expression row (length L) or float for an affine expression of
    position/velocity components; None otherwise."""
    if isinstance(e, ir.Const):
        return float(e.value)
    if isinstance(e, ir.SignalRef) and e.component is not None:
        if e.name == "position":
            return p[e.component, :]
        if e.name == "velocity":
            return v[e.component, :]
        return None
    if isinstance(e, ir.Negate):
        inner = _affine(e.arg, p, v)
        return None if inner is None else -inner
    if isinstance(e, ir.Binary):
        lhs, rhs = _affine(e.lhs, p, v), _affine(e.rhs, p, v)
        if lhs is None or rhs is None:
            return None
        if e.op == "+":
            return lhs + rhs
        if e.op == "-":
            return lhs - rhs
        if e.op == "*" and (isinstance(lhs, float) or isinstance(rhs, float)):
            return lhs * rhs
        if e.op == "/" and isinstance(rhs, float):
            return lhs / rhs
    return None


class _MilpEncoder:
    """The big-M encoding of a mission's formula into the HiGHS ``model``, over position
    and velocity expressions ``p``, ``v`` (dimension x L, highspy arrays of the same
    model); the caller adds the vehicle model."""

    def __init__(self, model: highspy.Highs, mission, p, v, cap: float = 1.0,
                 position_bounds: tuple[np.ndarray, np.ndarray] | None = None,
                 tight: bool = True):
        m = mission
        self.model = model
        self.mission = mission
        self.L = m.steps + 1
        self.step = m.step
        self.p, self.v = p, v
        self.dimension = p.shape[0]
        self.cap = cap
        # tight: the least big-M of each row (exact vehicle models); loose: one generic
        # big-M, whose point-mass paths warm-start the multirotor NLP better (handover
        # above: 42 vs 740 iterations). Both cap r and aim at the cap (`solve`).
        self.tight = tight
        if position_bounds is None:
            position_bounds = (np.full(self.dimension, -POSITION_BOUND),
                               np.full(self.dimension, POSITION_BOUND))
        self.position_bounds = position_bounds
        self.r = model.addVariable(lb=-math.inf, ub=math.inf, name="r")
        self.frames = mission.frame_poses()
        self.regions = m.regions
        self.z: dict[ir.Formula, object] = {}  # formula -> its L indicator variables
        self.times: dict[ir.Formula, set[int]] = {}
        self.solution: np.ndarray | None = None  # every column's value, after `solve`

    # -- needed times, top-down -----------------------------------------------------------
    def support(self, f: ir.Formula, times: set[int]) -> None:
        new = times - self.times.get(f, set())
        if not new:
            return
        self.times.setdefault(f, set()).update(new)
        last = self.L - 1
        if isinstance(f, ir.And | ir.Or):
            for arg in f.args:
                self.support(arg, new)
        elif isinstance(f, ir.Always | ir.Eventually):
            lo, hi = f.interval.lo, f.interval.hi
            self.support(f.arg, {min(k + j, last) for k in new for j in range(lo, hi + 1)})
        elif isinstance(f, ir.Next):
            self.support(f.arg, {min(k + 1, last) for k in new})
        elif isinstance(f, ir.Until):
            lo, hi = f.interval.lo, f.interval.hi
            self.support(f.lhs, {min(k + j, last) for k in new for j in range(0, hi + 1)})
            self.support(f.rhs, {min(k + j, last) for k in new for j in range(lo, hi + 1)})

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
            elif isinstance(f, (*ir.PREDICATE_TYPES, ir.Not)):
                self._atom(f, T, z)
            # Release, true/false and anything else: unconstrained (see docstring)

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
    def _implies(self, rows: list, T: np.ndarray, z) -> None:
        for row, lo, _ in rows:
            self.add(row[T] + (self.cap - lo) * (1 - z[T]) >= self.r)

    def _any(self, rows: list, T: np.ndarray, z) -> None:
        pick = self.indicators(len(rows), self.L, binary=True)
        self.add(pick[:, T].sum(axis=0) >= z[T])
        for i, (row, lo, _) in enumerate(rows):
            self.add(row[T] + (self.cap - lo) * (1 - pick[i, T]) >= self.r)

    def _atom(self, f: ir.Formula, T: np.ndarray, z) -> None:
        negated = isinstance(f, ir.Not)
        pred = f.arg if negated else f
        rows = self._pred_rows(pred)
        if rows is None:
            return  # not linear: unconstrained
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
        rows = self._face_rows(normals, offsets, pred.scale)
        if negated:
            return max(-lo for _, lo, _ in rows)
        return deepest_margin(normals / pred.scale, offsets / pred.scale,
                               self.position_bounds)

    def _face_rows(self, normals: np.ndarray, offsets: np.ndarray, scale: float) -> list:
        """(b - n p) / scale per face, bounded over the position box (loosely: by a
        generic bound, see `__init__`)."""
        lo, hi = self.position_bounds
        rows = []
        if not self.tight:
            M = (POSITION_BOUND * 3 + MARGIN_CAP + 10.0 + float(np.abs(offsets).max())) / scale
            return [((float(b) - n @ self.p) / scale, self.cap - M, M - self.cap)
                    for n, b in zip(normals, offsets, strict=True)]
        for n, b in zip(normals, offsets, strict=True):
            reach = np.maximum(n * lo, n * hi).sum(), np.minimum(n * lo, n * hi).sum()
            rows.append(((float(b) - n @ self.p) / scale, (float(b) - reach[0]) / scale,
                         (float(b) - reach[1]) / scale))
        return rows

    def _pred_rows(self, pred: ir.Predicate):
        """(rows that must all hold, rows of which one must hold) of a predicate, each
        row (scaled margin, lo, hi); None when not linear."""
        M = (POSITION_BOUND * 3 + MARGIN_CAP + 10.0) / pred.scale  # generic row bound
        if isinstance(pred, ir.InRegion):
            if not (isinstance(pred.expr, ir.SignalRef) and pred.expr.name == "position"
                    and pred.expr.component is None):
                return None
            normals, offsets = region_faces(self.regions[pred.region], self.frames)
            return self._face_rows(normals, offsets, pred.scale), []
        sides: list[tuple[ir.Expr, ir.Expr]] = []  # each (big, small): big >= small
        if isinstance(pred, ir.Compare):
            sides = [(pred.lhs, pred.rhs)] if pred.op == ">=" else [(pred.rhs, pred.lhs)]
        elif isinstance(pred, ir.InRange):
            sides = [(pred.expr, pred.lo), (pred.hi, pred.expr)]
        else:
            return None
        conj: list = []
        disj: list = []
        for big, small in sides:
            if _is_speed(big) and isinstance(small, ir.Const):  # speed >= c
                if disj:
                    return None
                c = small.value
                disj = [((s * self.v[i, :] - c) / pred.scale, -M, M)
                        for i in range(self.dimension) for s in (1, -1)]
            elif _is_speed(small) and isinstance(big, ir.Const):  # speed <= c
                c = big.value
                conj += [((c - np.sqrt(self.dimension) * s * self.v[i, :]) / pred.scale, -M, M)
                         for i in range(self.dimension) for s in (1, -1)]
            else:
                a, b = _affine(big, self.p, self.v), _affine(small, self.p, self.v)
                if a is None or b is None or (isinstance(a, float) and isinstance(b, float)):
                    return None
                bound = M + abs(b if isinstance(b, float) else 0.0) / pred.scale
                conj.append(((a - b) / pred.scale, -bound, bound))
        if disj and conj:
            return None  # "speed in [lo, hi]" with both sides is fine only as pure conj
        return conj, disj

    def solve(self, penalty, time_limit: float, gap: float) -> str:
        """Maximise r (<= the cap) minus ``penalty`` (a highspy expression or 0) with the
        formula true at 0, under the vehicle model the caller added; the status: "optimal"
        (within ``gap``), "feasible (<limit>)" when a limit stopped HiGHS with a solution,
        else HiGHS's model status. The solution is then in `value`.

        The cap is lowered to `robustness_bound` of the formula, and HiGHS first aims at
        it: with r >= cap - ``AIM_TOLERANCE`` fixed, bound propagation is strong and HiGHS
        finds a trajectory or proves there is none in a fraction of the optimisation's
        time; only when that fails is r optimised. On the handover's point-mass MILP
        (left/front/above) the aim takes 0.13-0.25 s; maximising r from a cap of 1 took
        1.1-2.1 s (the LP bound stays at 0.7 through four restarts). Its paths warm-started
        the NLP a little better (27/28/27 against 34/38/30 IPOPT iterations) only before
        `transcribe`'s input regulariser and MUMPS setting; with them the NLP takes
        26/26/25 iterations from the aim's paths.
        """
        self.cap = min(self.cap, self.robustness_bound(self.mission.formula))
        self.support(self.mission.formula, {0})
        self.encode()
        self.add(self.var(self.mission.formula)[0] == 1)
        model = self.model
        model.setOptionValue("time_limit", float(time_limit))
        model.setOptionValue("mip_rel_gap", float(gap))
        self.solution = None
        status = "not run"
        aims = [self.cap - AIM_TOLERANCE] if math.isfinite(self.cap) else []
        for floor in [*aims, -math.inf]:
            model.changeColBounds(self.r.index, floor, self.cap)
            model.maximize(self.r - penalty)
            status = _status(model)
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


def _silent_model() -> highspy.Highs:
    """An empty HiGHS model that prints nothing (not even its banner)."""
    model = highspy.Highs()
    model.silent()
    return model


def _status(model: highspy.Highs) -> str:
    """"optimal", "feasible (<HiGHS limit>)" with a solution short of optimal, else HiGHS's
    model status in lower case (e.g. "infeasible")."""
    status = model.getModelStatus()
    name = model.modelStatusToString(status).lower()
    if status == highspy.HighsModelStatus.kOptimal:
        return "optimal"
    if model.getInfo().primal_solution_status == 2:  # a feasible point
        return f"feasible ({name})"
    return name


def _is_speed(e: ir.Expr) -> bool:
    return isinstance(e, ir.SignalRef) and e.name == "speed"


def thrust_acceleration_margin(vehicle) -> float:
    """(sum of max rotor forces along body z - m g) / m [m/s^2]."""
    axes_z = np.array([rotor.axis[2] for rotor in vehicle.rotors])
    return float((vehicle.force_max * axes_z.sum() - vehicle.mass * vehicle.gravity)
                 / vehicle.mass)


def milp_point_mass_guess(mission: CompiledMission, vehicle, x0: np.ndarray,
                          time_limit: float = MILP_TIME_LIMIT) -> Guess:
    """Warm start from the point-mass MILP (module docstring); hover if it fails."""
    from stlmission.compiler.vehicles.dynamics import hover_state

    started = time.perf_counter()
    a_max = ACCELERATION_FRACTION * thrust_acceleration_margin(vehicle)
    L, h = mission.steps + 1, mission.step
    model = _silent_model()
    # |p|, |v|, |a| bounded per axis; p_0 at the start, v_0 = 0
    p_lo, p_hi = np.full((3, L), -POSITION_BOUND), np.full((3, L), POSITION_BOUND)
    p_lo[:, 0] = p_hi[:, 0] = np.asarray(x0[0:3], dtype=float)
    v_lo, v_hi = np.full((3, L), -VELOCITY_CAP), np.full((3, L), VELOCITY_CAP)
    v_lo[:, 0] = v_hi[:, 0] = 0.0
    p = model.addVariables(3, L, lb=_flat(p_lo), ub=_flat(p_hi))
    v = model.addVariables(3, L, lb=_flat(v_lo), ub=_flat(v_hi))
    a = model.addVariables(3, L - 1, lb=-float(a_max), ub=float(a_max))
    effort = model.addVariables(3, L - 1, lb=0.0, ub=float(a_max))  # >= |a|
    encoder = _MilpEncoder(model, mission, p, v, MARGIN_CAP, tight=False)
    encoder.add(p[:, 1:] == p[:, :-1] + h * v[:, :-1] + h**2 / 2 * a)
    encoder.add(v[:, 1:] == v[:, :-1] + h * a)
    encoder.add(effort >= a)
    encoder.add(effort >= -a)
    status = encoder.solve(ACCELERATION_PENALTY / (L - 1) * effort.sum(), time_limit, gap=0.02)
    elapsed = time.perf_counter() - started
    N = mission.steps
    if encoder.solution is None:
        states = np.column_stack([x0] * (N + 1))
        return Guess(states, "hover (MILP found no solution)", status, elapsed, float("nan"))
    p, v = encoder.value(p), encoder.value(v)
    states = np.column_stack([hover_state(vehicle, p[:, k], 0.0) for k in range(N + 1)])
    states[3:5, :] = x0[3:5, None]
    states[6:9, :] = v
    states[5, :] = _follow_course(v, float(x0[5]))
    return Guess(states, "point-mass MILP", status, elapsed, encoder.value(encoder.r))


def _flat(bounds: np.ndarray) -> list[float]:
    """Bounds of a highspy variable array (row-major, as `addVariables` lists them);
    HiGHS's infinity is inf."""
    return np.asarray(bounds, dtype=float).ravel().tolist()


def _follow_course(v: np.ndarray, yaw0: float) -> np.ndarray:
    """Yaw [rad] along the course of motion, held while slow, unwrapped from yaw0."""
    yaw = np.empty(v.shape[1])
    current = yaw0
    for k in range(v.shape[1]):
        if np.hypot(v[0, k], v[1, k]) > YAW_SPEED:
            course = np.arctan2(v[1, k], v[0, k])
            current = current + np.arctan2(np.sin(course - current), np.cos(course - current))
        yaw[k] = current
    return yaw


# ----------------------------------------------------------------- the MILP on a coarse grid


def coarse_mission(mission: CompiledMission, factor: int) -> CompiledMission:
    """``mission`` on a clock ``factor`` times coarser (same horizon, intervals divided)."""
    return replace(mission, source=replace(mission.source, step=mission.step * factor),
                   formula=_coarsen(mission.formula, factor), critical=None)


def _interval_bounds(f: ir.Formula) -> list[int]:
    out: list[int] = []
    if isinstance(f, ir.Always | ir.Eventually | ir.Until | ir.Release):
        out += [f.interval.lo, f.interval.hi]
    for child in children(f):
        out += _interval_bounds(child)
    return out


def coarse_factor(mission: CompiledMission, min_steps: int = MIN_COARSE_STEPS) -> int:
    """The largest divisor of N and of every interval bound that leaves at least
    ``min_steps`` coarse steps (1 when there is none): the MILP then sees the same
    formula on a coarser clock, exactly."""
    from math import gcd

    g = mission.steps
    for bound in _interval_bounds(mission.formula):
        g = gcd(g, bound)
    for factor in range(g, 0, -1):
        if g % factor == 0 and mission.steps // factor >= min_steps:
            return factor
    return 1


def _coarsen(f: ir.Formula, factor: int) -> ir.Formula:

    if isinstance(f, ir.Always | ir.Eventually | ir.Until | ir.Release):
        f = replace(f, interval=ir.StepInterval(f.interval.lo // factor,
                                                f.interval.hi // factor))
    if isinstance(f, ir.And | ir.Or):
        return type(f)(tuple(_coarsen(a, factor) for a in f.args))
    if isinstance(f, ir.Not | ir.Next | ir.Always | ir.Eventually):
        return replace(f, arg=_coarsen(f.arg, factor))
    if isinstance(f, ir.Until | ir.Release):
        return replace(f, lhs=_coarsen(f.lhs, factor), rhs=_coarsen(f.rhs, factor))
    return f


def multirotor_warm_start(mission: CompiledMission) -> Guess:
    """`coarse_milp_guess` for a multirotor mission, from its vehicle file and start."""
    from stlmission.compiler.vehicles.dynamics import initial_state
    from stlmission.compiler.vehicles.multirotor import load_vehicle

    vehicle = load_vehicle(mission.vehicle_path)
    return coarse_milp_guess(mission, vehicle, initial_state(mission, vehicle))


def coarse_milp_guess(mission: CompiledMission, vehicle, x0: np.ndarray,
                      time_limit: float = MILP_TIME_LIMIT) -> Guess:
    """The point-mass MILP on the coarsest exact clock (`coarse_factor`), its positions
    and velocities interpolated back to the mission's samples; yaw follows the course."""
    from stlmission.compiler.vehicles.dynamics import hover_state

    factor = coarse_factor(mission)
    coarse = milp_point_mass_guess(coarse_mission(mission, factor), vehicle, x0, time_limit)
    if factor == 1 or coarse.source.startswith("hover"):
        if coarse.source.startswith("hover"):
            N = mission.steps
            return Guess(np.column_stack([x0] * (N + 1)), coarse.source, coarse.milp_status,
                         coarse.milp_time, coarse.milp_margin)
        return coarse
    N = mission.steps
    fine = np.arange(N + 1) / factor
    coarse_t = np.arange(coarse.states.shape[1])
    p = np.vstack([np.interp(fine, coarse_t, coarse.states[i]) for i in range(3)])
    v = np.gradient(p, mission.step, axis=1)
    v[:, 0] = 0.0
    states = np.column_stack([hover_state(vehicle, p[:, k], 0.0) for k in range(N + 1)])
    states[3:5, :] = x0[3:5, None]
    states[6:9, :] = v
    states[5, :] = _follow_course(v, float(x0[5]))
    return Guess(states, f"point-mass MILP on a {factor}x coarser clock", coarse.milp_status,
                 coarse.milp_time, coarse.milp_margin)


def linear_vehicle_guess(mission: CompiledMission, vehicle, x0: np.ndarray, step: float, steps: int
                         ) -> Guess | None:
    """The MILP of the formula on a linear kinematic vehicle's exact model
    (`kinematic_planner`); None when HiGHS finds no trajectory."""
    started = time.perf_counter()
    v = vehicle
    A, B = v.linear_model(step)
    d = v.dimension
    model = _silent_model()
    # x_0 fixed, the vehicle's finite state and input bounds, |position| <= POSITION_BOUND
    x_lo = np.repeat(v.state_lower[:, None], steps + 1, axis=1)
    x_hi = np.repeat(v.state_upper[:, None], steps + 1, axis=1)
    x_lo[:d], x_hi[:d] = (np.maximum(x_lo[:d], -POSITION_BOUND),
                          np.minimum(x_hi[:d], POSITION_BOUND))
    x_lo[:, 0] = x_hi[:, 0] = x0
    X = model.addVariables(v.nx, steps + 1, lb=_flat(x_lo), ub=_flat(x_hi))
    U = model.addVariables(v.nu, steps, lb=_flat(np.repeat(v.input_lower[:, None], steps, 1)),
                           ub=_flat(np.repeat(v.input_upper[:, None], steps, 1)))
    position = X[:d, :]
    if v.kind == "double_integrator":
        velocity = X[d:, :]
    else:  # a single integrator's velocity is its input; none after the last step
        velocity = np.concatenate([U, model.addVariables(v.nu, 1, lb=0.0, ub=0.0)], axis=1)
    bounds = (np.maximum(v.state_lower[:d], -POSITION_BOUND),
              np.minimum(v.state_upper[:d], POSITION_BOUND))
    # no margin of a point in the workspace exceeds its diagonal: a valid cap on r
    cap = float(np.linalg.norm(bounds[1] - bounds[0]))
    encoder = _MilpEncoder(model, mission, position, velocity, cap, bounds)
    encoder.add(X[:, 1:] == A @ X[:, :-1] + B @ U)
    # r alone: any effort term would have to be optimised to the gap too (slow); the
    # NLP that follows trades the running cost
    status = encoder.solve(0.0, EXACT_MODEL_TIME_LIMIT, EXACT_MODEL_GAP)
    if encoder.solution is None:
        return None
    return Guess(encoder.value(X), "MILP on the vehicle's model", status,
                 time.perf_counter() - started, encoder.value(encoder.r),
                 inputs=encoder.value(U), global_optimum=status == "optimal")

