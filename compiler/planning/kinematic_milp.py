"""The warm start of a linear kinematic vehicle (the integrators): the MILP of the whole
formula on the vehicle's exact model, whose optimum is the largest exact robustness any of
its trajectories has when every atom is written exactly (docs/planner.md)."""

from __future__ import annotations

import math
import time

import numpy as np

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.language.errors import PlanningError
from stlmission.compiler.planning.choices import Guess
from stlmission.compiler.planning.milp_encoding import (
    POSITION_BOUND,
    MilpEncoder,
    flat,
    silent_model,
)
from stlmission.compiler.planning.options import PlannerOptions
from stlmission.compiler.vehicles.kinematic import KinematicVehicle

# "optimal" means within 0.01 % of the best robustness
EXACT_MODEL_GAP = 1e-4
# [m] a vehicle without position bounds gets the box it can reach from its start, unless
# that is wider than this; then +-POSITION_BOUND (and the MILP proves no optimum)
REACH_LIMIT = 1000.0


def reach_box(A: np.ndarray, B: np.ndarray, lower: np.ndarray, upper: np.ndarray,
              u_lower: np.ndarray, u_upper: np.ndarray, fixed: np.ndarray, steps: int
              ) -> tuple[np.ndarray, np.ndarray]:
    """Per state, the least and largest value (nx,) over samples 0..``steps`` of any
    trajectory x+ = A x + B u from the ``fixed`` states (nx, j+1) within the state bounds
    ``lower``, ``upper`` and the input bounds: interval arithmetic, so an outer bound
    (inf where unbounded)."""
    lo, hi = fixed[:, -1].copy(), fixed[:, -1].copy()
    box_lo, box_hi = fixed.min(axis=1), fixed.max(axis=1)

    def extremes(M: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # no 0 * inf: a zero coefficient reads nothing
        low = np.where(M > 0, M * a, np.where(M < 0, M * b, 0.0))
        high = np.where(M > 0, M * b, np.where(M < 0, M * a, 0.0))
        return low.sum(axis=1), high.sum(axis=1)

    with np.errstate(invalid="ignore"):
        for _ in range(fixed.shape[1] - 1, steps):
            ax_lo, ax_hi = extremes(A, lo, hi)
            bu_lo, bu_hi = extremes(B, u_lower, u_upper)
            lo = np.maximum(ax_lo + bu_lo, lower)
            hi = np.minimum(ax_hi + bu_hi, upper)
            box_lo, box_hi = np.minimum(box_lo, lo), np.maximum(box_hi, hi)
    return box_lo, box_hi


def position_box(vehicle: KinematicVehicle, A: np.ndarray, B: np.ndarray, fixed: np.ndarray,
                 steps: int) -> tuple[np.ndarray, np.ndarray, bool]:
    """(lower, upper) position bounds [m] (d,) of the MILP and whether they are the
    vehicle's own: a finite bound of the vehicle's within +-POSITION_BOUND as it is; an
    infinite one replaced by `reach_box` (every trajectory keeps it) when that is within
    +-REACH_LIMIT; otherwise clamped to +-POSITION_BOUND, which excludes trajectories."""
    v = vehicle
    d = v.dimension
    own_lo, own_hi = v.state_lower[:d], v.state_upper[:d]
    reach_lo, reach_hi = reach_box(A, B, v.state_lower, v.state_upper, v.input_lower,
                                   v.input_upper, fixed, steps)
    lo = np.where(np.isfinite(own_lo), own_lo, reach_lo[:d])
    hi = np.where(np.isfinite(own_hi), own_hi, reach_hi[:d])
    reached = np.isfinite(own_lo) | (np.abs(lo) <= REACH_LIMIT)
    reached &= np.isfinite(own_hi) | (np.abs(hi) <= REACH_LIMIT)
    lo = np.where(reached, lo, -POSITION_BOUND)
    hi = np.where(reached, hi, POSITION_BOUND)
    clamped = (np.where(np.isfinite(own_lo), np.maximum(lo, -POSITION_BOUND), lo),
               np.where(np.isfinite(own_hi), np.minimum(hi, POSITION_BOUND), hi))
    exact = bool(reached.all() and np.array_equal(clamped[0], lo)
                 and np.array_equal(clamped[1], hi))
    return clamped[0], clamped[1], exact


def linear_vehicle_guess(mission: CompiledMission, vehicle: KinematicVehicle, x0: np.ndarray,
                         step: float, steps: int,
                         time_limit: float = PlannerOptions().exact_milp_time_limit,
                         prefix: np.ndarray | None = None,
                         node_limit: int = PlannerOptions().milp_node_limit) -> Guess | None:
    """The MILP of the formula on a linear kinematic vehicle's exact model
    (`kinematic_planner`); None when HiGHS finds no trajectory. ``prefix``: states
    (nx, j+1) fixed at samples 0..j (default: x_0 alone), e.g. a previous plan's; the model
    holds on every step, so a prefix the vehicle cannot fly has no trajectory, and an
    optimum is the largest exact robustness of the model's trajectories with that prefix."""
    started = time.perf_counter()
    v = vehicle
    A, B = v.linear_model(step)
    d = v.dimension
    model = silent_model()
    fixed = np.asarray(x0, dtype=float)[:, None] if prefix is None else np.asarray(
        prefix, dtype=float)
    if fixed.ndim != 2 or fixed.shape[0] != v.nx or not 1 <= fixed.shape[1] <= steps + 1:
        raise PlanningError(f"a MILP prefix of states has shape {fixed.shape}; expected "
                            f"({v.nx}, j+1) with j <= {steps}")
    # x_0 fixed, the vehicle's finite state and input bounds, the positions in
    # `position_box` (big-M constants need a bounded box)
    bounds = position_box(v, A, B, fixed, steps)
    own_box = bounds[2]
    x_lo = np.repeat(v.state_lower[:, None], steps + 1, axis=1)
    x_hi = np.repeat(v.state_upper[:, None], steps + 1, axis=1)
    x_lo[:d], x_hi[:d] = bounds[0][:, None], bounds[1][:, None]
    x_lo[:, : fixed.shape[1]] = x_hi[:, : fixed.shape[1]] = fixed
    X = model.addVariables(v.nx, steps + 1, lb=flat(x_lo), ub=flat(x_hi))
    U = model.addVariables(v.nu, steps, lb=flat(np.repeat(v.input_lower[:, None], steps, 1)),
                           ub=flat(np.repeat(v.input_upper[:, None], steps, 1)))
    position = X[:d, :]
    if v.kind == "double_integrator":
        velocity = X[d:, :]
    else:  # a single integrator's velocity is its input; none after the last step
        velocity = np.concatenate([U, model.addVariables(v.nu, 1, lb=0.0, ub=0.0)], axis=1)
    box = (bounds[0], bounds[1])
    # the cap on r: the formula's `robustness_bound` over the box (in the predicates'
    # scaled units) when it has one; else the box's diagonal, no bound of a scaled or
    # velocity margin, so an optimum at it proves nothing
    cap = float(np.linalg.norm(box[1] - box[0]))
    encoder = MilpEncoder(model, mission, position, velocity, cap, box)
    bound = encoder.robustness_bound(mission.formula)
    cap_is_bound = math.isfinite(bound)
    if cap_is_bound:
        encoder.cap = bound
    encoder.add(X[:, 1:] == A @ X[:, :-1] + B @ U)
    # r alone: any effort term would have to be optimised to the gap too (slow); the
    # NLP that follows trades the running cost
    status = encoder.solve(0.0, time_limit, EXACT_MODEL_GAP, node_limit)
    if encoder.solution is None:
        return None
    r = encoder.value(encoder.r)
    # a proof only when the MILP is the problem itself: every atom exact, the positions in
    # a box every trajectory keeps, and r's cap a valid bound or not reached
    below_cap = r < encoder.cap - max(1e-6, 10 * EXACT_MODEL_GAP * abs(encoder.cap))
    proven = (status == "optimal" and encoder.exact and own_box
              and (cap_is_bound or below_cap))
    return Guess(encoder.value(X), "MILP on the vehicle's model", status,
                 time.perf_counter() - started, r, inputs=encoder.value(U),
                 global_optimum=proven)
