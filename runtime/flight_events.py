"""The events of a flight: a trigger's recovery (or fallback), a mission re-plan when the
worker moved, and the look-ahead that predicts where either starts (``docs/runtime.md``,
"One flight").
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import pandas as pd

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.planning.carried import BLEND_S, blend_weights
from stlmission.compiler.planning.multirotor_trajectory import table_states, trajectory_table
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.compiler.semantics.trajectory import mission_robustness
from stlmission.compiler.vehicles.multirotor import Vehicle
from stlmission.runtime.config import RuntimeConfig
from stlmission.runtime.controller import TrackingController
from stlmission.runtime.flight_step import FlightStep, carried_state, parameters
from stlmission.runtime.mission_replanner import MissionReplan, MissionReplanner
from stlmission.runtime.monitor import Check, CriticalSet
from stlmission.runtime.plant import Plant, PlantState, paper_state
from stlmission.runtime.reference import Reference, Segment, Trajectory, hold_trajectory
from stlmission.runtime.replanner import RecoveryProblem
from stlmission.runtime.worker_trigger import PoseChange

__all__ = ["Event", "Flown", "RigidTrack", "Track", "blend_time", "late_adoption", "predict",
           "predict_path", "replan_mission", "replan_recovery", "track_path",
           "unplanned_event"]


# the reason of a re-try from a fallback's hold at a check that did not trigger
RESUME = "resume"

@dataclass
class Event:
    """One trigger and what the replanner did about it (one row of replans.parquet).

    Times [s], distances and margins [m], solve time [s].
    """

    index: int
    time: float
    reason: str
    deviation: float
    rho_hat_before: float
    rho_hat_predicted: float
    rho_hat_after: float
    solve_time: float
    iterations: int
    status: str
    success: bool
    fallback: bool
    fallback_reason: str
    t_start: float
    t_reconnect: float
    reconnection_error: float = math.nan
    rho_hat_flown_recovery: float = math.nan
    # when a later recovery, fallback or adopted mission re-plan took over before this
    # recovery reconnected (it then has no reconnection error)
    t_superseded: float = math.nan
    # "recovery" (the paper's recovery problem) or "mission" (a mission re-plan: the worker
    # moved); a mission re-plan's frame, the pose it planned for [m, rad] and its exact
    # robustness verified against that pose
    kind: str = "recovery"
    frame: str = ""
    pose_x: float = math.nan
    pose_y: float = math.nan
    pose_z: float = math.nan
    pose_yaw: float = math.nan
    robustness: float = math.nan
    # the solve's CPU time [s] (this process); a mission re-plan's junction [s]: the sample
    # its prefix ends at (t_start is later when the solve overran t_c and it was adopted late)
    cpu_time: float = math.nan
    t_junction: float = math.nan

    def describe(self) -> str:
        """One line for the terminal."""
        if self.kind == "mission":
            late = (f" (late: its junction was t={self.t_junction:.2f} s)"
                    if self.t_start > self.t_junction + 1e-9 else "")
            outcome = (f"adopted from t={self.t_start:.2f} s{late}" if self.success else
                       f"not adopted ({self.fallback_reason}): the current plan goes on")
            verified = (f"robustness {self.robustness:.3f}" if math.isfinite(self.robustness)
                        else "no re-plan solved")
            return (f"t={self.time:6.2f} s  {self.reason}; mission re-plan for "
                    f"({self.pose_x:.2f}, {self.pose_y:.2f}, {self.pose_z:.2f}) m, yaw "
                    f"{math.degrees(self.pose_yaw):.0f} deg: {verified}, "
                    f"solve {self.solve_time:.2f} s, {outcome}")
        outcome = (f"FALLBACK ({self.fallback_reason}): hold last safe point"
                   if self.fallback else
                   f"recovery {self.t_start:.2f}->{self.t_reconnect:.2f} s, plan min rho_hat "
                   f"{self.rho_hat_after:.3f} m, reconnection error "
                   f"{self.reconnection_error:.3f} m")
        return (f"t={self.time:6.2f} s  {self.reason:<20} deviation {self.deviation:.3f} m  "
                f"rho_hat {self.rho_hat_before:.3f} m  solve {1e3 * self.solve_time:.1f} ms "
                f"({self.iterations} it, {self.status})  {outcome}")


def replan_recovery(index: int, t_l: float, x: np.ndarray, check: Check, plant: Plant,
            controller: TrackingController, predictor: Plant | FlightStep, reference: Reference,
            nominal: Trajectory, problem: RecoveryProblem, critical: CriticalSet, frames,
            config: RuntimeConfig, vehicle: Vehicle, last_safe: np.ndarray,
            in_fallback: bool) -> Event:
    t_c = config.replanner.t_c
    t0 = t_l + t_c
    force = controller.force_estimate.copy()
    x_pred = predict(plant.state, t_l, t0, controller, predictor, reference, config)
    rho_pred = critical.margin(x_pred[0:3], frames, x_pred[3:6])
    result = problem.solve(x_pred, t0, nominal, frames, config.monitor.kappa_crit, force)
    reason = check.reason if check.triggered else RESUME
    spent = result.solve_time if config.replanner.budget_clock == "wall" else result.cpu_time
    overran = spent > t_c
    fallback = overran or not result.success
    if fallback:
        why = (f"solve took {1e3 * spent:.0f} ms > t_c = {1e3 * t_c:.0f} ms"
               if overran else f"solver failed: {result.status}")
        yaw = reference.sample(t0)[0][5]
        reference.add(Segment(t0, math.inf, hold_trajectory(vehicle, last_safe, yaw, t0),
                              "fallback", index))
        rho_after = critical.margin(last_safe, frames)
        t_reconnect = math.nan
    else:
        why = ""
        reference.add(Segment(t0, result.t_g, result.trajectory, "recovery", index, force))
        rho_after = float(critical.margins_along(result.trajectory.states[1:, 0:3],
                                                 frames).min())
        t_reconnect = result.t_g
    return Event(index, t_l, reason, check.deviation, check.rho_hat, rho_pred, rho_after,
                 result.solve_time, result.iterations, result.status, result.success,
                 fallback, why, t0, t_reconnect, cpu_time=result.cpu_time)


class Track(Protocol):
    """What a mission re-plan in flight reads of the vehicle's flight and changes in it: a
    rigid multirotor's (`RigidTrack`) or an articulated one's (`arm_track.ArmTrack`); all
    states in the planner's layout (`track_path` puts them together)."""

    def flown_states(self, flown: Flown, times: np.ndarray) -> np.ndarray:
        """The flown states (len(times), nx) at ``times`` [s] before now."""
        ...

    def current_state(self) -> np.ndarray:
        """The vehicle's state (nx,) now."""
        ...

    def predicted_states(self, t_l: float, times: np.ndarray) -> np.ndarray:
        """The states (len(times), nx) predicted at the increasing ``times`` [s] after t_l
        [s] (now)."""
        ...

    def switch(self, table: pd.DataFrame, t0: float) -> None:
        """From ``t0`` [s] on, follow the re-plan ``table`` (a trajectory table)."""
        ...


def track_path(track: Track, flown: Flown, t_l: float, times: np.ndarray) -> np.ndarray:
    """The states (len(times), nx) at the increasing ``times`` [s]: flown before t_l [s],
    the vehicle's state at t_l (the loop records a period's row only once it is flown),
    predicted after it."""
    now = np.abs(times - t_l) <= 1e-9
    past = (times < t_l) & ~now
    ahead = ~(past | now)
    current = track.current_state()
    states = np.empty((times.size, current.size))
    if past.any():
        states[past] = track.flown_states(flown, times[past])
    states[now] = current
    if ahead.any():
        states[ahead] = track.predicted_states(t_l, times[ahead])
    return states


class RigidTrack:
    """`Track` of a rigid multirotor: its paper state is the planner's; the prediction is
    `predict_path`'s, the switch the reference's nominal plan's."""

    def __init__(self, plant: Plant, controller: TrackingController,
                 predictor: Plant | FlightStep, reference: Reference, config: RuntimeConfig):
        self.plant, self.controller, self.predictor = plant, controller, predictor
        self.reference, self.config = reference, config

    def flown_states(self, flown: Flown, times: np.ndarray) -> np.ndarray:
        return flown.states_at(times)

    def current_state(self) -> np.ndarray:
        return self.plant.paper_state()

    def predicted_states(self, t_l: float, times: np.ndarray) -> np.ndarray:
        return predict_path(self.plant.state, t_l, times, self.controller, self.predictor,
                            self.reference, self.config)

    def switch(self, table: pd.DataFrame, t0: float) -> None:
        self.reference.switch_nominal(
            Trajectory.from_table(table, self.plant.vehicle.n_rotors), t0)


def replan_mission(index: int, t_l: float, change: PoseChange, frames: dict[str, FramePose],
                   check: Check, flown: Flown, track: Track, reference: Reference,
                   mission: CompiledMission, replanner: MissionReplanner | None,
                   active: tuple[pd.DataFrame, dict[str, FramePose]], config: RuntimeConfig,
                   solver_free: float = -math.inf
                   ) -> tuple[Event, pd.DataFrame | None, float]:
    """The mission re-planned for ``frames`` (timed poses: where the worker was believed
    to be before t_l, ``change.observed`` from t_l on) from the mission sample t0 at or
    after t_l + t_c (``[worker] t_c``): the prefix is the flown states at the samples
    before t_l, the state at t_l and the predicted ones after (up to t0; `track_path`);
    warm from ``active`` (the plan that will be in force when the solve starts, and the
    poses it ends in). The solve starts at t_l or, when the re-planner is still busy with
    an earlier request, at ``solver_free`` [s] (requests queue: one solver); it is ready
    at that start plus its time on the ``[replanner] budget_clock``. When it verifies it
    is adopted at the first sample at or after both t0 and ready: the track switches to
    it there. Adopted late (after t0), the vehicle has flown the old plan up to there: the
    re-plan is blended in from the state predicted there (`late_adoption`) and adopted
    only if that verifies at kappa. Returns the event, the adopted plan's table (None if
    not) and the time [s] the re-planner is free again (``solver_free`` if nothing was
    solved)."""
    start, step = reference.nominal.start, mission.step
    j = math.ceil((t_l + config.worker.t_c - start) / step - 1e-9)
    t0 = start + j * step
    pose = change.observed[change.frame]
    rotation = np.asarray(pose.rotation)
    position = np.asarray(pose.position, dtype=float)

    def event(status: str, why: str = "", result: MissionReplan | None = None,
              robustness: float = math.nan, t_start: float = t0) -> Event:
        return Event(index, t_l, change.describe(), check.deviation, check.rho_hat,
                     math.nan, math.nan, 0.0 if result is None else result.solve_time,
                     0 if result is None else result.iterations,
                     status, not why, False, why, t_start, math.nan, kind="mission",
                     frame=change.frame, pose_x=float(position[0]),
                     pose_y=float(position[1]), pose_z=float(position[2]),
                     pose_yaw=math.atan2(rotation[1, 0], rotation[0, 0]),
                     robustness=robustness,
                     cpu_time=math.nan if result is None else result.cpu_time, t_junction=t0)

    if replanner is None:
        return event("monitor only", "mission re-planning is off"), None, solver_free
    if j >= mission.steps:
        return (event("too late", f"t0 = {t0:.2f} s leaves no mission sample to plan"),
                None, solver_free)

    def path(last: int) -> np.ndarray:
        """The flown (up to t_l) and predicted states at the mission's samples 0..last."""
        return track_path(track, flown, t_l, start + step * np.arange(last + 1))

    warm, warm_poses = active
    result = replanner.solve(frames, path(j), warm, warm_poses=warm_poses)
    clock = config.replanner.budget_clock
    spent = result.solve_time if clock == "wall" else result.cpu_time
    queued = max(t_l, solver_free)  # the solve starts once the earlier one is done
    ready = queued + spent
    if not result.success or result.trajectory is None:
        return (event("not verified", result.message or "the re-plan did not verify",
                      result, result.robustness), None, ready)
    took = (f"the solve took {spent:.2f} s ({clock} clock"
            + (f", queued until t = {queued:.2f} s" if queued > t_l + 1e-9 else "") + ")")
    j_adopt = max(j, math.ceil((ready - start) / step - 1e-9))
    t_adopt = start + j_adopt * step
    table, robustness = result.trajectory, result.robustness
    if j_adopt >= mission.steps:
        # adopted at the last sample (or after), nothing of the re-plan would be flown
        last = start + mission.steps * step
        where = ("after the mission's last sample" if ready > last + 1e-9
                 else f"it could take over only at the mission's last sample (t = "
                      f"{last:.2f} s), leaving nothing of it to fly")
        return (event("too late", f"{took}: ready at t = {ready:.2f} s, {where}", result,
                      robustness), None, ready)
    if j_adopt > j:
        table = late_adoption(mission, table, path(j_adopt), config.controller.position_gain)
        robustness = float(mission_robustness(mission, table, frames=frames))
        if robustness < mission.plan.kappa:
            return event("too late", f"{took} > t_c "
                         f"{config.worker.t_c:g} s: adopted at t = {t_adopt:.2f} s from the "
                         f"old plan's path, it verifies at "
                         f"{robustness:.4f} < kappa {mission.plan.kappa:g} (the re-plan "
                         f"from t0 = {t0:.2f} s verified at {result.robustness:.4f})",
                         result, robustness, t_adopt), None, ready
    track.switch(table, t_adopt)
    return event("adopted", "", result, robustness, t_adopt), table, ready


def late_adoption(mission: CompiledMission, table: pd.DataFrame, path: np.ndarray,
                  position_gain: float) -> pd.DataFrame:
    """The re-plan ``table`` as the vehicle can fly it when adopted at sample a (after its
    junction): samples 0..a the flown and predicted ``path`` (a+1, nx), then the re-plan
    shifted to the path's state at a, the shift fading out (C1) over `blend_time`. The
    position (and an arm's joint angle) gap fades as the cubic Hermite from the gap and
    the velocity (joint rate) gap at a to zero and zero slope, and the velocities (joint
    rates) are its derivative, so they are consistent with the positions throughout; the
    other gaps (attitude, body rates, rotor forces) fade with the smoothstep. The rotor-
    force rates (inputs) are the blended forces' forward differences, as in the
    planner's model; an arm's joint accelerations are the joint rates' differences
    everywhere, since its reference torques come from them."""
    layout = mission.vehicle.layout
    states, inputs = table_states(mission, table)
    a = path.shape[0] - 1
    out = states.copy()
    out[:, : a + 1] = path.T
    shift = path[a] - states[:, a]
    shift[5] = math.atan2(math.sin(shift[5]), math.cos(shift[5]))  # the nearer turn of yaw
    seconds = blend_time(float(np.linalg.norm(shift[layout.position])), position_gain,
                         mission.plan.kappa / 2.0,
                         float(np.linalg.norm(shift[layout.velocity])))
    steps = max(1, round(seconds / mission.step))
    span = steps * mission.step  # [s]
    s = np.clip(np.arange(states.shape[1] - a) / steps, 0.0, 1.0)
    fade = 1.0 - blend_weights(s.size, steps)  # Hermite h00: 1 -> 0, zero slopes
    fade_rate = -6.0 * s * (1.0 - s) / span  # d fade / dt [1/s]
    carry = span * s * (1.0 - s) ** 2  # [s] Hermite h10 T: 0 -> 0, slope 1 -> 0
    carry_rate = (1.0 - s) * (1.0 - 3.0 * s)  # d carry / dt
    out[:, a:] = states[:, a:] + fade * shift[:, None]
    for angle, rate in ((layout.position, layout.velocity),
                        (layout.joint_angles, layout.joint_rates)):
        out[angle, a:] += carry * shift[rate, None]
        out[rate, a:] = (states[rate, a:] + fade_rate * shift[angle, None]
                         + carry_rate * shift[rate, None])
    out_inputs = inputs.copy()
    out_inputs[layout.rotor_force_rates] = np.diff(
        out[layout.rotor_forces], axis=1) / mission.step
    out_inputs[layout.joint_accelerations] = np.diff(
        out[layout.joint_rates], axis=1) / mission.step
    return trajectory_table(mission, out, out_inputs)


def blend_time(gap: float, position_gain: float, tolerance: float,
               velocity_gap: float = 0.0) -> float:
    """[s] over which a position ``gap`` [m] and a velocity gap ``velocity_gap`` [m/s]
    fade out of a reference (`late_adoption`'s Hermite): at least `carried.BLEND_S`, and
    long enough that the blend's peak acceleration, at most 6 gap / T^2 + 4 velocity_gap
    / T, leaves a tracking error (about that acceleration / ``position_gain`` [1/s^2])
    within ``tolerance`` [m]: the positive root of K tol T^2 - 4 dv T - 6 gap = 0."""
    stiffness = position_gain * tolerance  # [m/s^2]
    root = (4.0 * velocity_gap + math.sqrt(16.0 * velocity_gap ** 2
                                           + 24.0 * stiffness * gap)) / (2.0 * stiffness)
    return max(BLEND_S, root)


class Flown:
    """The flight so far: its recorded rows (time, paper state, ...) as states at any time.

    Args:
        rows: The flight table's rows recorded so far.
        n_rotors: Rotor count (the state has 12 + n_rotors entries).
        start: The plan's first time [s].
    """

    def __init__(self, rows: list[np.ndarray], n_rotors: int, start: float):
        data = np.array(rows)
        self.times = data[:, 0] if len(rows) else np.array([start])
        self.states = data[:, 1:13 + n_rotors].copy() if len(rows) else None
        if self.states is not None:
            self.states[:, 5] = np.unwrap(self.states[:, 5])

    def states_at(self, times: np.ndarray) -> np.ndarray:
        """The flown states (len(times), nx) at ``times`` [s], linearly interpolated."""
        return np.column_stack([np.interp(times, self.times, column)
                                for column in self.states.T])


def unplanned_event(index: int, t: float, check: Check) -> Event:
    return Event(index, t, check.reason, check.deviation, check.rho_hat, math.nan, math.nan,
                 0.0, 0, "monitor only", False, False, "", math.nan, math.nan)


def predict(state: PlantState, t_l: float, t0: float, controller: TrackingController,
            predictor: Plant | FlightStep, reference: Reference, config: RuntimeConfig
            ) -> np.ndarray:
    """The state at t0 predicted by flying copies of the plant and controller from t_l
    with the controller's external-force estimate [N, world] at t_l as the only
    disturbance (held constant; zero when the observer is off)."""
    return predict_path(state, t_l, np.array([t0]), controller, predictor, reference,
                        config)[-1]


def predict_path(state: PlantState, t_l: float, times: np.ndarray,
                 controller: TrackingController, predictor: Plant | FlightStep,
                 reference: Reference, config: RuntimeConfig) -> np.ndarray:
    """The states (len(times), nx) predicted as `predict` does at each of the increasing
    ``times`` [s] after t_l, by the Python plant and a copy of the controller step by
    step, or by the compiled step (`FlightStep` of one plant step per period) in one go."""
    dt = config.replanner.predict_step
    counts = [max(1, round((float(target) - t_l) / dt)) for target in times]
    force = controller.force_estimate.copy()
    if isinstance(predictor, FlightStep):
        return _predict_compiled(state, t_l, counts, controller, predictor, reference,
                                 config, force)
    predictor.set_state(state, t_l)
    predictor.efficiency = np.ones_like(predictor.efficiency)
    shadow = copy.deepcopy(controller)
    out = []
    done = 0
    for steps in counts:
        for _ in range(steps - done):
            t = predictor.time
            x = predictor.paper_state()
            x_ref, u_ref, _ = reference.sample(t)
            predictor.step(shadow.command(x, x_ref, u_ref, dt, reference.assumed_force(t)),
                           force if force.any() else None)
        done = max(done, steps)
        out.append(predictor.paper_state())
    return np.array(out)


def _predict_compiled(state: PlantState, t_l: float, counts: list[int],
                      controller: TrackingController, step: FlightStep,
                      reference: Reference, config: RuntimeConfig, force: np.ndarray
                      ) -> np.ndarray:
    """`predict_path` by the compiled step: the same clock (one ``predict_step`` added per
    step), reference and held force; the state after ``counts[i]`` steps for each i."""
    dt = config.replanner.predict_step
    n = state.xi.size
    total = max(counts)
    times = np.add.accumulate(np.concatenate([[t_l], np.full(total - 1, dt)]))
    samples = reference.sample_many(times)
    rest = np.zeros((total, n + 3 + 3 + 3 + 1 + 3 + 3))
    rest[:, 0:n] = 1.0  # healthy rotors
    rest[:, n:n + 3] = force  # the held estimate, as a gust
    inputs = np.hstack([samples.states, samples.inputs, samples.force, rest])
    after, _ = step.advance(carried_state(state, controller), inputs,
                            parameters(config.controller, config.plant, dt, dt))
    return np.array([paper_state(PlantState(after[c - 1, 0:7], after[c - 1, 7:13],
                                            after[c - 1, 13:13 + n])) for c in counts])
