"""The warm start of a linear kinematic vehicle (the integrators): the MILP of the whole
formula on the vehicle's exact model, whose optimum is the largest exact robustness any of
its trajectories has when every predicate is linear (docs/planner.md)."""

from __future__ import annotations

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
    # x_0 fixed, the vehicle's finite state and input bounds, |position| <= POSITION_BOUND
    x_lo = np.repeat(v.state_lower[:, None], steps + 1, axis=1)
    x_hi = np.repeat(v.state_upper[:, None], steps + 1, axis=1)
    x_lo[:d], x_hi[:d] = (np.maximum(x_lo[:d], -POSITION_BOUND),
                          np.minimum(x_hi[:d], POSITION_BOUND))
    fixed = np.asarray(x0, dtype=float)[:, None] if prefix is None else np.asarray(
        prefix, dtype=float)
    if fixed.ndim != 2 or fixed.shape[0] != v.nx or not 1 <= fixed.shape[1] <= steps + 1:
        raise PlanningError(f"a MILP prefix of states has shape {fixed.shape}; expected "
                            f"({v.nx}, j+1) with j <= {steps}")
    x_lo[:, : fixed.shape[1]] = x_hi[:, : fixed.shape[1]] = fixed
    X = model.addVariables(v.nx, steps + 1, lb=flat(x_lo), ub=flat(x_hi))
    U = model.addVariables(v.nu, steps, lb=flat(np.repeat(v.input_lower[:, None], steps, 1)),
                           ub=flat(np.repeat(v.input_upper[:, None], steps, 1)))
    position = X[:d, :]
    if v.kind == "double_integrator":
        velocity = X[d:, :]
    else:  # a single integrator's velocity is its input; none after the last step
        velocity = np.concatenate([U, model.addVariables(v.nu, 1, lb=0.0, ub=0.0)], axis=1)
    bounds = (np.maximum(v.state_lower[:d], -POSITION_BOUND),
              np.minimum(v.state_upper[:d], POSITION_BOUND))
    # no margin of a point in the workspace exceeds its diagonal: a valid cap on r
    cap = float(np.linalg.norm(bounds[1] - bounds[0]))
    encoder = MilpEncoder(model, mission, position, velocity, cap, bounds)
    encoder.add(X[:, 1:] == A @ X[:, :-1] + B @ U)
    # r alone: any effort term would have to be optimised to the gap too (slow); the
    # NLP that follows trades the running cost
    status = encoder.solve(0.0, time_limit, EXACT_MODEL_GAP, node_limit)
    if encoder.solution is None:
        return None
    return Guess(encoder.value(X), "MILP on the vehicle's model", status,
                 time.perf_counter() - started, encoder.value(encoder.r),
                 inputs=encoder.value(U), global_optimum=status == "optimal")
