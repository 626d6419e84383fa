"""The point-mass MILP warm start of the planner (steps 1-2 of `choices`' method).

The only module of the planner that imports cvxpy, so that `stlmission plan` can run it
in a forked process (`experiments.warm_start`) while the NLP's libraries load.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
from scipy.optimize import linprog

from . import ir
from .choices import Guess, _children
from .geometry import region_faces

ACCELERATION_FRACTION = 0.1  # share of the vertical thrust margin the MILP may use [-]
VELOCITY_CAP = 1.0  # [m/s] per axis in the MILP
POSITION_BOUND = 20.0  # [m] per axis in the MILP (only for big-M constants)
MARGIN_CAP = 1.0  # the MILP's common margin is capped here (scaled units)
ACCELERATION_PENALTY = 1e-3  # weight of mean |a| [s^2/m] in the MILP objective
MILP_TIME_LIMIT = 4.0  # [s]
YAW_SPEED = 0.02  # [m/s] below this the warm start holds its yaw
MIN_COARSE_STEPS = 15  # the MILP's clock is coarsened while it keeps this many steps
AIM_TOLERANCE = 1e-7  # the MILP first asks for r >= cap - this (scaled units)
UNBOUNDED_MARGIN = 1e6  # "no floor" on r (scaled units)
# the MILP on a kinematic vehicle's exact model: "optimal" means within 0.01 %
EXACT_MODEL_GAP = 1e-4
EXACT_MODEL_TIME_LIMIT = 30.0  # [s]



# ----------------------------------------------------------------------------- the MILP


def _affine(e: ir.Expr, p, v):
    """cvxpy row (length L) or float for an affine expression of position/velocity
    components; None otherwise."""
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
    """The big-M encoding of a mission's formula over position and velocity expressions
    ``p``, ``v`` (dimension x L, cvxpy); the caller adds the vehicle model."""

    def __init__(self, mission, p, v, cap: float = 1.0,
                 position_bounds: tuple[np.ndarray, np.ndarray] | None = None,
                 tight: bool = True):
        m = mission.ir
        self.mission = mission
        self.L = m.steps + 1
        self.step = m.step
        self.p, self.v = p, v
        self.dimension = p.shape[0]
        self.cap = cap
        # tight: least big-Ms, the robustness cap and the aim at it (exact vehicle models);
        # loose: one generic big-M and the given cap, whose arbitrary optimal point-mass
        # paths warm-start the multirotor NLP better (handover above: 42 vs 740 iterations)
        self.tight = tight
        if position_bounds is None:
            position_bounds = (np.full(self.dimension, -POSITION_BOUND),
                               np.full(self.dimension, POSITION_BOUND))
        self.position_bounds = position_bounds
        self.r = cp.Variable()
        self.frames = mission.frame_poses()
        self.regions = {r.name: r for r in m.regions}
        self.constraints: list = []
        self.z: dict[ir.Formula, cp.Variable] = {}
        self.times: dict[ir.Formula, set[int]] = {}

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

    def var(self, f: ir.Formula) -> cp.Variable:
        if f not in self.z:
            atom = isinstance(f, (*ir.PREDICATE_TYPES, ir.Not))
            self.z[f] = cp.Variable(self.L, boolean=atom)
            if not atom:
                self.constraints += [self.z[f] >= 0, self.z[f] <= 1]
        return self.z[f]

    def clip(self, idx: np.ndarray) -> np.ndarray:
        return np.minimum(idx, self.L - 1)

    def encode(self) -> None:
        for f, times in self.times.items():
            T = np.array(sorted(times))
            z = self.var(f)
            if isinstance(f, ir.And):
                self.constraints += [z[T] <= self.var(a)[T] for a in f.args]
            elif isinstance(f, ir.Or):
                self.constraints.append(z[T] <= sum(self.var(a)[T] for a in f.args))
            elif isinstance(f, ir.Always):
                c = self.var(f.arg)
                self.constraints += [z[T] <= c[self.clip(T + j)]
                                     for j in range(f.interval.lo, f.interval.hi + 1)]
            elif isinstance(f, ir.Eventually):
                c = self.var(f.arg)
                self.constraints.append(z[T] <= sum(
                    c[self.clip(T + j)] for j in range(f.interval.lo, f.interval.hi + 1)))
            elif isinstance(f, ir.Next):
                self.constraints.append(z[T] <= self.var(f.arg)[self.clip(T + 1)])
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
            level = cp.Variable(self.L)
            self.constraints += [level >= 0, level <= 1, level[S] <= lhs[S]]
            if previous is None:
                self.constraints.append(level[S] <= rhs[S])
            else:
                self.constraints.append(level[S] <= rhs[S] + previous[self.clip(S + 1)])
            previous = level
        self.constraints.append(z[T] <= previous[self.clip(T + lo)])
        for j in range(lo):
            self.constraints.append(z[T] <= lhs[self.clip(T + j)])

    # -- atoms: z = 1 implies margin >= r -------------------------------------------------
    # A row is (expression, lo, hi): lo <= expression <= hi wherever the vehicle may be. Its
    # big-M is cap - lo, the least that makes `row >= r - M (1 - z)` void at z = 0; tight
    # constants keep the LP relaxation (and so HiGHS's bound) close to the true optimum.
    def _implies(self, rows: list, T: np.ndarray, z) -> None:
        for row, lo, _ in rows:
            self.constraints.append(row[T] >= self.r - (self.cap - lo) * (1 - z[T]))

    def _any(self, rows: list, T: np.ndarray, z) -> None:
        pick = cp.Variable((len(rows), self.L), boolean=True)
        self.constraints.append(cp.sum(pick[:, T], axis=0) >= z[T])
        for i, (row, lo, _) in enumerate(rows):
            self.constraints.append(row[T] >= self.r - (self.cap - lo) * (1 - pick[i, T]))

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
        return _deepest_margin(normals / pred.scale, offsets / pred.scale,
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

    def solve(self, model: list, penalty, time_limit: float, gap: float) -> str:
        """Maximise r (<= the cap) minus ``penalty`` with the formula true at 0 under the
        ``model`` constraints; the cvxpy status (or the solver error).

        First aims at the cap itself (a feasibility problem: HiGHS stops at the first
        trajectory with r >= cap - ``AIM_TOLERANCE``, or proves there is none, typically in
        a fraction of the optimisation's time); only when that fails is r optimised.
        """
        if self.tight:
            self.cap = min(self.cap, self.robustness_bound(self.mission.formula))
        self.support(self.mission.formula, {0})
        self.encode()
        self.constraints.append(self.var(self.mission.formula)[0] == 1)
        floor = cp.Parameter()
        problem = cp.Problem(cp.Maximize(self.r - penalty), self.constraints + model + [
            self.r <= self.cap, self.r >= floor])
        status = "not run"
        # a bounded floor: cvxpy parameters take no infinities
        aims = [self.cap - AIM_TOLERANCE] if self.tight and math.isfinite(self.cap) else []
        for value in [*aims, -UNBOUNDED_MARGIN]:
            floor.value = value
            try:
                problem.solve(solver=cp.HIGHS, time_limit=time_limit, mip_rel_gap=gap)
            except cp.error.SolverError as error:
                status = f"solver error: {error}"
                continue
            status = str(problem.status)
            if self.r.value is not None and status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
                break
        return status


def _deepest_margin(normals: np.ndarray, offsets: np.ndarray,
                    bounds: tuple[np.ndarray, np.ndarray]) -> float:
    """max over lo <= p <= hi of min_i (b_i - n_i p): an LP in (p, s)."""
    d = normals.shape[1]
    cost = np.zeros(d + 1)
    cost[-1] = -1.0
    rows = np.hstack([normals, np.ones((normals.shape[0], 1))])  # n p + s <= b
    box = [(float(lo), float(hi)) for lo, hi in zip(*bounds, strict=True)] + [(None, None)]
    result = linprog(cost, A_ub=rows, b_ub=offsets, bounds=box, method="highs")
    return float(-result.fun) if result.status == 0 else math.inf


def _is_speed(e: ir.Expr) -> bool:
    return isinstance(e, ir.SignalRef) and e.name == "speed"


def thrust_acceleration_margin(vehicle) -> float:
    """(sum of max rotor forces along body z - m g) / m [m/s^2]."""
    axes_z = np.array([rotor.axis[2] for rotor in vehicle.rotors])
    return float((vehicle.force_max * axes_z.sum() - vehicle.mass * vehicle.gravity)
                 / vehicle.mass)


def milp_point_mass_guess(mission, vehicle, x0: np.ndarray, time_limit: float = MILP_TIME_LIMIT
                     ) -> Guess:
    """Warm start from the point-mass MILP (module docstring); hover if it fails."""
    from .dynamics import hover_state

    started = time.perf_counter()
    a_max = ACCELERATION_FRACTION * thrust_acceleration_margin(vehicle)
    L, h = mission.ir.steps + 1, mission.ir.step
    p, v, a = cp.Variable((3, L)), cp.Variable((3, L)), cp.Variable((3, L - 1))
    encoder = _MilpEncoder(mission, p, v, MARGIN_CAP, tight=False)
    model = [
        p[:, 0] == np.asarray(x0[0:3], dtype=float), v[:, 0] == 0,
        p[:, 1:] == p[:, :-1] + h * v[:, :-1] + h**2 / 2 * a,
        v[:, 1:] == v[:, :-1] + h * a,
        cp.abs(a) <= a_max, cp.abs(v) <= VELOCITY_CAP, cp.abs(p) <= POSITION_BOUND,
    ]
    status = encoder.solve(model, ACCELERATION_PENALTY * cp.sum(cp.abs(a)) / (L - 1),
                           time_limit, gap=0.02)
    elapsed = time.perf_counter() - started
    N = mission.ir.steps
    if encoder.p.value is None:
        states = np.column_stack([x0] * (N + 1))
        return Guess(states, "hover (MILP found no solution)", status, elapsed, float("nan"))
    p, v = encoder.p.value, encoder.v.value
    states = np.column_stack([hover_state(vehicle, p[:, k], 0.0) for k in range(N + 1)])
    states[3:5, :] = x0[3:5, None]
    states[6:9, :] = v
    states[5, :] = _follow_course(v, float(x0[5]))
    return Guess(states, "point-mass MILP", status, elapsed, float(encoder.r.value))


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


@dataclass(frozen=True)
class _CoarseIR:
    steps: int
    step: float
    regions: tuple


class _CoarseMission:
    """The parts of a mission the MILP reads, on a grid ``factor`` times coarser."""

    def __init__(self, mission, factor: int):
        self.ir = _CoarseIR(mission.ir.steps // factor, mission.ir.step * factor,
                            mission.ir.regions)
        self.formula = _coarsen(mission.formula, factor)
        self.frame_poses = mission.frame_poses


def _interval_bounds(f: ir.Formula) -> list[int]:
    out: list[int] = []
    if isinstance(f, ir.Always | ir.Eventually | ir.Until | ir.Release):
        out += [f.interval.lo, f.interval.hi]
    for child in _children(f):
        out += _interval_bounds(child)
    return out


def coarse_factor(mission, min_steps: int = MIN_COARSE_STEPS) -> int:
    """The largest divisor of N and of every interval bound that leaves at least
    ``min_steps`` coarse steps (1 when there is none): the MILP then sees the same
    formula on a coarser clock, exactly."""
    from math import gcd

    g = mission.ir.steps
    for bound in _interval_bounds(mission.formula):
        g = gcd(g, bound)
    for factor in range(g, 0, -1):
        if g % factor == 0 and mission.ir.steps // factor >= min_steps:
            return factor
    return 1


def _coarsen(f: ir.Formula, factor: int) -> ir.Formula:
    from dataclasses import replace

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


def multirotor_warm_start(mission) -> Guess:
    """`coarse_milp_guess` for a multirotor mission, from its vehicle file and start."""
    from .dynamics import initial_state
    from .vehicle import load_vehicle

    vehicle = load_vehicle(mission.vehicle_path)
    return coarse_milp_guess(mission, vehicle, initial_state(mission, vehicle))


def coarse_milp_guess(mission, vehicle, x0: np.ndarray, time_limit: float = MILP_TIME_LIMIT
                      ) -> Guess:
    """The point-mass MILP on the coarsest exact clock (`coarse_factor`), its positions
    and velocities interpolated back to the mission's samples; yaw follows the course."""
    from .dynamics import hover_state

    factor = coarse_factor(mission)
    coarse = milp_point_mass_guess(_CoarseMission(mission, factor), vehicle, x0, time_limit)
    if factor == 1 or coarse.source.startswith("hover"):
        if coarse.source.startswith("hover"):
            N = mission.ir.steps
            return Guess(np.column_stack([x0] * (N + 1)), coarse.source, coarse.milp_status,
                         coarse.milp_time, coarse.milp_margin)
        return coarse
    N = mission.ir.steps
    fine = np.arange(N + 1) / factor
    coarse_t = np.arange(coarse.states.shape[1])
    p = np.vstack([np.interp(fine, coarse_t, coarse.states[i]) for i in range(3)])
    v = np.gradient(p, mission.ir.step, axis=1)
    v[:, 0] = 0.0
    states = np.column_stack([hover_state(vehicle, p[:, k], 0.0) for k in range(N + 1)])
    states[3:5, :] = x0[3:5, None]
    states[6:9, :] = v
    states[5, :] = _follow_course(v, float(x0[5]))
    return Guess(states, f"point-mass MILP on a {factor}x coarser clock", coarse.milp_status,
                 coarse.milp_time, coarse.milp_margin)


def linear_vehicle_guess(mission, vehicle, x0: np.ndarray, step: float, steps: int
                         ) -> Guess | None:
    """The MILP of the formula on a linear kinematic vehicle's exact model
    (`kinematic_planner`); None when HiGHS finds no trajectory."""
    started = time.perf_counter()
    v = vehicle
    A, B = v.linear_model(step)
    X = cp.Variable((v.nx, steps + 1))
    U = cp.Variable((v.nu, steps))
    d = v.dimension
    position = X[:d, :]
    velocity = (X[d:, :] if v.kind == "double_integrator"
                else cp.hstack([U, np.zeros((v.nu, 1))]))
    model = [X[:, 0] == x0, X[:, 1:] == A @ X[:, :-1] + B @ U,
             cp.abs(position) <= POSITION_BOUND]
    model += _box(X[:, 1:], v.state_lower, v.state_upper)
    model += _box(U, v.input_lower, v.input_upper)
    bounds = (np.maximum(v.state_lower[:d], -POSITION_BOUND),
              np.minimum(v.state_upper[:d], POSITION_BOUND))
    # no margin of a point in the workspace exceeds its diagonal: a valid cap on r
    cap = float(np.linalg.norm(bounds[1] - bounds[0]))
    encoder = _MilpEncoder(mission, position, velocity, cap, bounds)
    # r alone: any effort term would have to be optimised to the gap too (slow); the
    # NLP that follows trades the running cost
    status = encoder.solve(model, 0.0, EXACT_MODEL_TIME_LIMIT, EXACT_MODEL_GAP)
    if X.value is None:
        return None
    return Guess(np.array(X.value), "MILP on the vehicle's model", status,
                 time.perf_counter() - started, float(encoder.r.value),
                 inputs=np.array(U.value), global_optimum=status == "optimal")


def _box(x, lower: np.ndarray, upper: np.ndarray) -> list:
    """cvxpy row bounds for the finite entries of lower <= x <= upper (per row)."""
    out = []
    for i in range(lower.size):
        if np.isfinite(lower[i]):
            out.append(x[i, :] >= lower[i])
        if np.isfinite(upper[i]):
            out.append(x[i, :] <= upper[i])
    return out
