"""The multirotor's warm start: a point-mass MILP of the whole formula on the coarsest
exact clock (docs/planner.md, "Warm start"). `stlmission plan` runs it in a forked process
(`experiments.cli.warm_start`) while the NLP's libraries load."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from types import MappingProxyType

import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.language.errors import PlanningError
from stlmission.compiler.planning.choices import Guess
from stlmission.compiler.planning.milp_encoding import (
    MARGIN_CAP,
    POSITION_BOUND,
    FrameOffset,
    MilpEncoder,
    flat,
    silent_model,
)
from stlmission.compiler.planning.milp_rows import affine
from stlmission.compiler.planning.options import PlannerOptions, planner_options
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.compiler.walk import (
    expressions,
    map_children,
    predicate_expressions,
    predicates,
    subformulas,
)

ACCELERATION_FRACTION = 0.1  # share of the vertical thrust margin the MILP may use [-]
VELOCITY_CAP = 1.0  # [m/s] per axis in the MILP
ACCELERATION_PENALTY = 1e-3  # weight of mean |a| [s^2/m] in the MILP objective
OFFSET_PENALTY = 1e-3  # weight of an arm frame's mean |offset change| per step [1/m]
YAW_SPEED = 0.02  # [m/s] below this the warm start holds its yaw
MIN_COARSE_STEPS = 15  # the MILP's clock is coarsened while it keeps this many steps
DEFAULTS = PlannerOptions()


def thrust_acceleration_margin(vehicle) -> float:
    """(sum of max rotor forces along body z - m g) / m [m/s^2]."""
    axes_z = np.array([rotor.axis[2] for rotor in vehicle.rotors])
    return float((vehicle.force_max * axes_z.sum() - vehicle.mass * vehicle.gravity)
                 / vehicle.mass)


Prefix = tuple[np.ndarray, np.ndarray]  # positions [m], velocities [m/s]: (3, j+1) each


def checked_prefix(prefix: Prefix | None, x0: np.ndarray, samples: int) -> Prefix:
    """The fixed samples 0..j as float arrays (3, j+1); without a prefix the start: p_0 from
    ``x0``, v_0 = 0. PlanningError for shapes that do not fit a grid of ``samples``."""
    if prefix is None:
        return np.asarray(x0[0:3], dtype=float)[:, None], np.zeros((3, 1))
    positions, velocities = (np.asarray(a, dtype=float) for a in prefix)
    if positions.ndim != 2 or positions.shape[0] != 3 or positions.shape != velocities.shape:
        raise PlanningError(
            f"a MILP prefix is positions and velocities of shape (3, j+1) each; got "
            f"{positions.shape} and {velocities.shape}")
    if not 1 <= positions.shape[1] <= samples:
        raise PlanningError(
            f"a MILP prefix of {positions.shape[1]} samples on a grid of {samples}")
    if not (np.isfinite(positions).all() and np.isfinite(velocities).all()):
        raise PlanningError("a MILP prefix has a value that is not finite")
    return positions, velocities


@dataclass(frozen=True)
class PointMassPath:
    """The point-mass MILP's solution: positions [m], velocities [m/s] (3, L) each (None
    without a solution), the world positions [m] (3, L) it planned for each arm frame the
    formula reads (the position plus a bounded offset), HiGHS's status, the time [s] and
    the common margin r."""

    positions: np.ndarray | None
    velocities: np.ndarray | None
    frame_points: dict[str, np.ndarray]
    status: str
    time: float
    margin: float


def milp_point_mass_guess(mission: CompiledMission, vehicle, x0: np.ndarray,
                          time_limit: float = DEFAULTS.milp_time_limit,
                          big_m: str = DEFAULTS.milp_big_m,
                          prefix: Prefix | None = None,
                          node_limit: int = DEFAULTS.milp_node_limit) -> Guess:
    """Warm start from the point-mass MILP (`point_mass_path`) on ``mission``'s own clock;
    hover if it fails."""
    path = point_mass_path(mission, vehicle, x0, time_limit, big_m, prefix, node_limit)
    if path.positions is None:
        positions, velocities = checked_prefix(prefix, x0, mission.steps + 1)
        states = _with_prefix(np.column_stack([x0] * (mission.steps + 1)), positions,
                              velocities)
        return Guess(states, "hover (MILP found no solution)", path.status, path.time,
                     float("nan"))
    states, inputs = _guess_states(vehicle, x0, path.positions, path.velocities,
                                   path.frame_points, mission.step)
    return Guess(states, "point-mass MILP", path.status, path.time, path.margin,
                 inputs=inputs)


def point_mass_path(mission: CompiledMission, vehicle, x0: np.ndarray,
                    time_limit: float = DEFAULTS.milp_time_limit,
                    big_m: str = DEFAULTS.milp_big_m,
                    prefix: Prefix | None = None,
                    node_limit: int = DEFAULTS.milp_node_limit) -> PointMassPath:
    """The point-mass MILP (docs/planner.md) on ``mission``'s own clock. ``prefix`` =
    (positions [m], velocities [m/s]), each (3, j+1): samples 0..j are fixed there (the
    past of a re-plan) and the point mass moves from sample j on, so its margin r is the
    best the model reaches given that past. Default: p_0 at the start (``x0``), v_0 = 0.

    A frame on an articulated vehicle's arm that the formula reads is the position plus
    an offset per sample within `arm_reach.reach_polytope` (an outer bound of the arm's
    reach, a level root at any yaw), the start's own at sample 0; the objective's
    `OFFSET_PENALTY` on its changes keeps the arm still unless the formula needs it to
    move."""
    started = time.perf_counter()
    a_max = ACCELERATION_FRACTION * thrust_acceleration_margin(vehicle)
    L, h = mission.steps + 1, mission.step
    positions, velocities = checked_prefix(prefix, x0, L)
    j = positions.shape[1] - 1
    model = silent_model()
    # |p|, |v|, |a| bounded per axis; samples 0..j fixed at the prefix. The fixed past is
    # data, not the point mass: no dynamics before j (a flown prefix does not obey them),
    # and the velocity cap after j widens to |v_j| so a fast prefix stays feasible.
    p_lo, p_hi = np.full((3, L), -POSITION_BOUND), np.full((3, L), POSITION_BOUND)
    p_lo[:, : j + 1] = p_hi[:, : j + 1] = positions
    cap = np.maximum(VELOCITY_CAP, np.abs(velocities[:, -1]))[:, None]
    v_lo, v_hi = np.repeat(-cap, L, axis=1), np.repeat(cap, L, axis=1)
    v_lo[:, : j + 1] = v_hi[:, : j + 1] = velocities
    a_hi = np.full((3, L - 1), float(a_max))
    a_hi[:, :j] = 0.0
    p = model.addVariables(3, L, lb=flat(p_lo), ub=flat(p_hi))
    v = model.addVariables(3, L, lb=flat(v_lo), ub=flat(v_hi))
    a = model.addVariables(3, L - 1, lb=flat(-a_hi), ub=flat(a_hi))
    effort = model.addVariables(3, L - 1, lb=0.0, ub=flat(a_hi))  # >= |a|
    offsets = frame_offsets(model, mission, vehicle, x0)
    encoder = MilpEncoder(model, mission, p, v, MARGIN_CAP, big_m=big_m,
                          frame_offsets=offsets)
    if j < L - 1:
        encoder.add(p[:, j + 1:] == p[:, j:-1] + h * v[:, j:-1] + h**2 / 2 * a[:, j:])
        encoder.add(v[:, j + 1:] == v[:, j:-1] + h * a[:, j:])
        encoder.add(effort >= a)
        encoder.add(effort >= -a)
    penalty = ACCELERATION_PENALTY / max(L - 1, 1) * effort.sum()
    for offset in offsets.values():
        change = model.addVariables(3, L - 1, lb=0.0)  # >= |d_k+1 - d_k|
        encoder.add(change >= offset.variables[:, 1:] - offset.variables[:, :-1])
        encoder.add(change >= offset.variables[:, :-1] - offset.variables[:, 1:])
        penalty = penalty + OFFSET_PENALTY / max(L - 1, 1) * change.sum()
    status = encoder.solve(penalty, time_limit, gap=0.02, node_limit=node_limit)
    elapsed = time.perf_counter() - started
    if encoder.solution is None:
        return PointMassPath(None, None, {}, status, elapsed, float("nan"))
    p, v = encoder.value(p), encoder.value(v)
    # the fixed samples exactly as given (HiGHS's values there are its bounds anyway)
    p[:, : j + 1], v[:, : j + 1] = positions, velocities
    points = {name: p + encoder.value(offset.variables) for name, offset in offsets.items()}
    return PointMassPath(p, v, points, status, elapsed, encoder.value(encoder.r))


def read_arm_points(mission: CompiledMission) -> dict[str, ir.ArmPoint]:
    """The frames on an arm whose position the mission's formula reads, by name."""
    return {e.frame.name: e.frame for pred in predicates(mission.formula)
            for root in predicate_expressions(pred) for e in expressions(root)
            if isinstance(e, ir.SignalRef) and e.name == "position"
            and isinstance(e.frame, ir.ArmPoint)}


def frame_offsets(model, mission: CompiledMission, vehicle, x0: np.ndarray
                  ) -> dict[str, FrameOffset]:
    """An offset variable (3, L) per arm frame the formula reads (`read_arm_points`),
    within the arm's `reach_box` and `reach_polytope`, fixed at sample 0 to the start's
    offset."""
    points = read_arm_points(mission)
    if not points:
        return {}
    from stlmission.compiler.vehicles.arm_reach import (
        arm_offsets,
        chain_limits,
        reach_box,
        reach_polytope,
    )

    layout = vehicle.layout
    L = mission.steps + 1
    angles = dict(zip(layout.joints, x0[layout.joint_angles], strict=True))
    out = {}
    for name, point in points.items():
        lower, upper = reach_box(point, chain_limits(vehicle))
        start = arm_offsets(point, angles, x0[layout.euler])[:, 0]
        lo, hi = np.repeat(lower[:, None], L, axis=1), np.repeat(upper[:, None], L, axis=1)
        lo[:, 0] = hi[:, 0] = start
        variables = model.addVariables(3, L, lb=flat(lo), ub=flat(hi))
        normals, bounds = reach_polytope(point, chain_limits(vehicle))
        for normal, bound in zip(normals, bounds, strict=True):
            # zero coefficients dropped: HiGHS rejects a row that lists them
            row = sum(float(c) * variables[i, 1:] for i, c in enumerate(normal)
                      if abs(c) > 1e-12)
            model.addConstrs(*(row <= float(bound)))
        out[name] = FrameOffset(variables, np.minimum(lower, start), np.maximum(upper, start))
    return out


def _guess_states(vehicle, x0: np.ndarray, p: np.ndarray, v: np.ndarray,
                  frame_points: dict[str, np.ndarray], step: float
                  ) -> tuple[np.ndarray, np.ndarray | None]:
    """States (nx, L) hovering along positions ``p`` with velocities ``v``, x_0's roll and
    pitch, yaw along the course; for an arm whose frames the MILP planned, the joints and
    inputs of `arm_guess.arm_guess` (inputs None otherwise)."""
    from stlmission.compiler.vehicles.dynamics import hover_state

    states = np.column_stack([hover_state(vehicle, p[:, k], 0.0) for k in range(p.shape[1])])
    states[3:5, :] = x0[3:5, None]
    states[6:9, :] = v
    states[5, :] = _follow_course(v, float(x0[5]))
    if not frame_points:
        return states, None
    from stlmission.compiler.planning.arm_guess import arm_guess

    states[:, 0] = x0
    return arm_guess(vehicle, states, frame_points, step)


def _with_prefix(states: np.ndarray, positions: np.ndarray, velocities: np.ndarray
                 ) -> np.ndarray:
    """Hover states (nx, N+1) that follow the prefix on 0..j and hold its last position."""
    j = positions.shape[1] - 1
    states = states.copy()
    states[0:3, : j + 1], states[6:9, : j + 1] = positions, velocities
    states[0:3, j + 1:] = positions[:, -1:]
    return states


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
    """``mission`` on a clock ``factor`` times coarser (same horizon, intervals divided,
    timed poses at every factor-th sample)."""
    for name, pose in mission.poses.items():
        if pose.timed and pose.length != mission.steps + 1:
            raise PlanningError(f"frame '{name}' has a timed pose of {pose.length} samples; "
                                f"the MILP plans {mission.steps + 1}")
    poses = {name: pose if not pose.timed else FramePose(
        pose.position[..., ::factor, :], pose.rotation[..., ::factor, :, :], timed=True)
        for name, pose in mission.poses.items()}
    return replace(mission, source=replace(mission.source, step=mission.step * factor),
                   formula=_coarsen(mission.formula, factor), critical=None,
                   poses=MappingProxyType(poses))


def _interval_bounds(f: ir.Formula) -> list[int]:
    return [bound for g in subformulas(f)
            if isinstance(g, ir.Always | ir.Eventually | ir.Until | ir.Release)
            for bound in (g.interval.lo, g.interval.hi)]


def coarse_factor(mission: CompiledMission, min_steps: int = MIN_COARSE_STEPS) -> int:
    """The largest divisor of N and of every interval bound that leaves at least
    ``min_steps`` coarse steps (1 when there is none): the MILP then sees the same
    formula on a coarser clock, exactly. A ``next`` reads the following sample, one
    mission step, which no coarser clock has: 1 unless its argument is
    `_concave_in_position` (`_coarsen` then under-approximates it soundly)."""
    from math import gcd

    if any(isinstance(g, ir.Next) and not _concave_in_position(g.arg, mission)
           for g in subformulas(mission.formula)):
        return 1
    g = mission.steps
    for bound in _interval_bounds(mission.formula):
        g = gcd(g, bound)
    for factor in range(g, 0, -1):
        if g % factor == 0 and mission.steps // factor >= min_steps:
            return factor
    return 1


def _coarsen(f: ir.Formula, factor: int) -> ir.Formula:
    """``f`` on the clock ``factor`` times coarser: intervals divided; ``next phi`` (the
    mission step after a coarse sample k, between k and k + 1 on the interpolated path)
    becomes ``phi and next phi`` on the coarse clock, which, phi being
    `_concave_in_position`, bounds phi anywhere on the segment from below."""
    if isinstance(f, ir.Always | ir.Eventually | ir.Until | ir.Release):
        f = replace(f, interval=ir.StepInterval(f.interval.lo // factor,
                                                f.interval.hi // factor))
    if isinstance(f, ir.Next) and factor > 1:
        return ir.And((f.arg, f))  # phi has no interval to divide (`coarse_factor`)
    return map_children(f, lambda child: _coarsen(child, factor))


def _concave_in_position(f: ir.Formula, mission: CompiledMission) -> bool:
    """Whether the robustness of ``f`` is a concave function of the vehicle's position
    alone (a conjunction of: position in a region of a fixed pose, an affine comparison or
    range of position components, a negated affine comparison), so that its value
    anywhere on a straight segment is at least the smaller of its ends'."""
    if isinstance(f, ir.And):
        return all(_concave_in_position(a, mission) for a in f.args)
    if isinstance(f, ir.InRegion):
        region = mission.regions.get(f.region)
        pose = None if region is None or region.frame is None else mission.poses.get(
            region.frame)
        return (region is not None and _plain_position(f.expr) and f.expr.component is None
                and (pose is None or not (pose.timed or pose.batch is not None)))
    if isinstance(f, ir.Not):
        return isinstance(f.arg, ir.Compare) and _concave_in_position(f.arg, mission)
    if isinstance(f, ir.Compare | ir.InRange):
        roots = predicate_expressions(f)
        signals = [e for root in roots for e in expressions(root)
                   if isinstance(e, ir.SignalRef)]
        zeros = np.zeros((3, 1))
        return (all(_plain_position(e) and e.component is not None for e in signals)
                and all(affine(root, lambda ref: zeros, zeros) is not None
                        or isinstance(root, ir.Const) for root in roots))
    return False


def _plain_position(e: ir.Expr) -> bool:
    return isinstance(e, ir.SignalRef) and e.name == "position" and e.frame is None


def multirotor_warm_start(mission: CompiledMission,
                          options: PlannerOptions | None = None) -> Guess:
    """`coarse_milp_guess` for a multirotor mission, from its vehicle and start, with
    ``options`` (default: its plan block's)."""
    from stlmission.compiler.vehicles.dynamics import initial_state

    options = options or planner_options(getattr(mission.plan, "options", ()))
    vehicle = mission.vehicle
    return coarse_milp_guess(mission, vehicle, initial_state(mission, vehicle),
                             options.milp_time_limit, options.milp_big_m,
                             node_limit=options.milp_node_limit)


def coarse_milp_guess(mission: CompiledMission, vehicle, x0: np.ndarray,
                      time_limit: float = DEFAULTS.milp_time_limit,
                      big_m: str = DEFAULTS.milp_big_m,
                      prefix: Prefix | None = None,
                      node_limit: int = DEFAULTS.milp_node_limit) -> Guess:
    """The point-mass MILP on the coarsest exact clock (`coarse_factor`), its positions
    and velocities interpolated back to the mission's samples; yaw follows the course.

    ``prefix`` = (positions [m], velocities [m/s]), each (3, j+1) on the mission's grid,
    fixes samples 0..j (a re-plan from sample j, in the mission's ``poses``). The coarse
    MILP fixes the prefix's coarse samples 0, f, ..., c f (c = floor(j / f), f the coarse
    factor) and moves the point mass from c f; like every fine sample between coarse ones,
    the prefix's samples after c f are not seen by it. The guess is the prefix exactly on
    0..j, then runs from the prefix's sample j to the coarse samples after it. Its margin
    r is the best the point mass reaches on the coarse clock given the fixed samples."""
    N = mission.steps
    positions, velocities = checked_prefix(prefix, x0, N + 1)
    j = positions.shape[1] - 1
    factor = coarse_factor(mission)
    if factor == 1:
        return milp_point_mass_guess(mission, vehicle, x0, time_limit, big_m, prefix,
                                     node_limit)
    coarse_prefix = None if prefix is None else (positions[:, ::factor],
                                                 velocities[:, ::factor])
    coarse = point_mass_path(coarse_mission(mission, factor), vehicle, x0, time_limit,
                             big_m, coarse_prefix, node_limit)
    if coarse.positions is None:
        states = _with_prefix(np.column_stack([x0] * (N + 1)), positions, velocities)
        return Guess(states, "hover (MILP found no solution)", coarse.status, coarse.time,
                     float("nan"))
    # knots: the prefix's last sample, then the coarse samples after it
    coarse_k = np.arange(coarse.positions.shape[1]) * factor
    after = coarse_k > j
    knots_k = np.concatenate([[j], coarse_k[after]])
    p = np.empty((3, N + 1))
    p[:, : j + 1] = positions
    for i in range(3):
        knots_p = np.concatenate([[positions[i, -1]], coarse.positions[i, after]])
        p[i, j + 1:] = np.interp(np.arange(j + 1, N + 1), knots_k, knots_p)
    v = np.gradient(p, mission.step, axis=1)
    v[:, : j + 1] = velocities
    # an arm frame's planned offsets, interpolated between the coarse samples
    fine = np.arange(N + 1)
    points = {name: p + np.vstack([np.interp(fine, coarse_k, row)
                                   for row in point - coarse.positions])
              for name, point in coarse.frame_points.items()}
    states, inputs = _guess_states(vehicle, x0, p, v, points, mission.step)
    return Guess(states, f"point-mass MILP on a {factor}x coarser clock", coarse.status,
                 coarse.time, coarse.margin, inputs=inputs)
