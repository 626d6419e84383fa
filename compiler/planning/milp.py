"""The multirotor's warm start: a point-mass MILP of the whole formula on the coarsest
exact clock (docs/planner.md, "Warm start"). `stlmission plan` runs it in a forked process
(`experiments.cli.warm_start`) while the NLP's libraries load."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.planning.choices import Guess
from stlmission.compiler.planning.milp_encoding import (
    MARGIN_CAP,
    POSITION_BOUND,
    MilpEncoder,
    flat,
    silent_model,
)
from stlmission.compiler.planning.options import PlannerOptions, planner_options
from stlmission.compiler.walk import map_children, subformulas

ACCELERATION_FRACTION = 0.1  # share of the vertical thrust margin the MILP may use [-]
VELOCITY_CAP = 1.0  # [m/s] per axis in the MILP
ACCELERATION_PENALTY = 1e-3  # weight of mean |a| [s^2/m] in the MILP objective
YAW_SPEED = 0.02  # [m/s] below this the warm start holds its yaw
MIN_COARSE_STEPS = 15  # the MILP's clock is coarsened while it keeps this many steps
DEFAULTS = PlannerOptions()


def thrust_acceleration_margin(vehicle) -> float:
    """(sum of max rotor forces along body z - m g) / m [m/s^2]."""
    axes_z = np.array([rotor.axis[2] for rotor in vehicle.rotors])
    return float((vehicle.force_max * axes_z.sum() - vehicle.mass * vehicle.gravity)
                 / vehicle.mass)


def milp_point_mass_guess(mission: CompiledMission, vehicle, x0: np.ndarray,
                          time_limit: float = DEFAULTS.milp_time_limit,
                          big_m: str = DEFAULTS.milp_big_m) -> Guess:
    """Warm start from the point-mass MILP (docs/planner.md); hover if it fails."""
    from stlmission.compiler.vehicles.dynamics import hover_state

    started = time.perf_counter()
    a_max = ACCELERATION_FRACTION * thrust_acceleration_margin(vehicle)
    L, h = mission.steps + 1, mission.step
    model = silent_model()
    # |p|, |v|, |a| bounded per axis; p_0 at the start, v_0 = 0
    p_lo, p_hi = np.full((3, L), -POSITION_BOUND), np.full((3, L), POSITION_BOUND)
    p_lo[:, 0] = p_hi[:, 0] = np.asarray(x0[0:3], dtype=float)
    v_lo, v_hi = np.full((3, L), -VELOCITY_CAP), np.full((3, L), VELOCITY_CAP)
    v_lo[:, 0] = v_hi[:, 0] = 0.0
    p = model.addVariables(3, L, lb=flat(p_lo), ub=flat(p_hi))
    v = model.addVariables(3, L, lb=flat(v_lo), ub=flat(v_hi))
    a = model.addVariables(3, L - 1, lb=-float(a_max), ub=float(a_max))
    effort = model.addVariables(3, L - 1, lb=0.0, ub=float(a_max))  # >= |a|
    encoder = MilpEncoder(model, mission, p, v, MARGIN_CAP, big_m=big_m)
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
    return [bound for g in subformulas(f)
            if isinstance(g, ir.Always | ir.Eventually | ir.Until | ir.Release)
            for bound in (g.interval.lo, g.interval.hi)]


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
    return map_children(f, lambda child: _coarsen(child, factor))


def multirotor_warm_start(mission: CompiledMission,
                          options: PlannerOptions | None = None) -> Guess:
    """`coarse_milp_guess` for a multirotor mission, from its vehicle and start, with
    ``options`` (default: its plan block's)."""
    from stlmission.compiler.vehicles.dynamics import initial_state

    options = options or planner_options(getattr(mission.plan, "options", ()))
    vehicle = mission.vehicle
    return coarse_milp_guess(mission, vehicle, initial_state(mission, vehicle),
                             options.milp_time_limit, options.milp_big_m)


def coarse_milp_guess(mission: CompiledMission, vehicle, x0: np.ndarray,
                      time_limit: float = DEFAULTS.milp_time_limit,
                      big_m: str = DEFAULTS.milp_big_m) -> Guess:
    """The point-mass MILP on the coarsest exact clock (`coarse_factor`), its positions
    and velocities interpolated back to the mission's samples; yaw follows the course."""
    from stlmission.compiler.vehicles.dynamics import hover_state

    factor = coarse_factor(mission)
    coarse = milp_point_mass_guess(coarse_mission(mission, factor), vehicle, x0, time_limit,
                                   big_m)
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
