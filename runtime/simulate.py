"""Closed-loop flight of a plan: plant, tracking controller, disturbances, event monitor and
recovery replanning (the timeline of one flight, the trigger's prediction and the fallback
are described in ``docs/runtime.md``).
"""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field

import numpy as np
import pandas as pd

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.compiler.semantics.trajectory import mission_robustness
from stlmission.compiler.vehicles.multirotor import Vehicle, load_vehicle
from stlmission.runtime.config import PlantConfig, RuntimeConfig, load_runtime_config
from stlmission.runtime.controller import TrackingController
from stlmission.runtime.disturbances import Disturbances
from stlmission.runtime.envelope import Envelope
from stlmission.runtime.mission_replanner import MissionReplanner
from stlmission.runtime.monitor import Check, CriticalSet, Monitor
from stlmission.runtime.plant import Plant, PlantState, from_paper_state
from stlmission.runtime.reference import (
    Reference,
    Segment,
    Trajectory,
    hold_trajectory,
    state_columns,
    trajectory_table,
)
from stlmission.runtime.replanner import RecoveryProblem
from stlmission.runtime.worker_trigger import PoseChange, WorkerTrigger

__all__ = ["Event", "Flight", "Outcome", "recovery_problem", "record_reference", "simulate",
           "summary_json"]

_PROBLEMS: dict[tuple, RecoveryProblem] = {}


def _multirotor(mission: CompiledMission) -> Vehicle:
    """The mission's vehicle as loaded by the resolver (a kinematic one is read again, so
    that its `VehicleError` says it has no rotors)."""
    vehicle = mission.vehicle
    return vehicle if isinstance(vehicle, Vehicle) else load_vehicle(mission.vehicle_path)


def recovery_problem(mission: CompiledMission, config: RuntimeConfig) -> RecoveryProblem:
    """The mission's recovery problem, built once per (mission, replanner config) in this
    process and reused (warm-started) by every flight."""
    key = (mission.content_hash, config.replanner.__repr__())
    if key not in _PROBLEMS:
        vehicle = _multirotor(mission)
        _PROBLEMS[key] = RecoveryProblem(vehicle, CriticalSet.from_mission(mission),
                                         config.replanner)
    return _PROBLEMS[key]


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

    def describe(self) -> str:
        """One line for the terminal."""
        if self.kind == "mission":
            outcome = (f"adopted from t={self.t_start:.2f} s" if self.success else
                       f"not adopted ({self.fallback_reason}): the current plan goes on")
            return (f"t={self.time:6.2f} s  {self.reason}; mission re-plan for "
                    f"({self.pose_x:.2f}, {self.pose_y:.2f}, {self.pose_z:.2f}) m, yaw "
                    f"{math.degrees(self.pose_yaw):.0f} deg: robustness {self.robustness:.3f}, "
                    f"solve {self.solve_time:.2f} s, {outcome}")
        outcome = (f"FALLBACK ({self.fallback_reason}): hold last safe point"
                   if self.fallback else
                   f"recovery {self.t_start:.2f}->{self.t_reconnect:.2f} s, plan min rho_hat "
                   f"{self.rho_hat_after:.3f} m, reconnection error "
                   f"{self.reconnection_error:.3f} m")
        return (f"t={self.time:6.2f} s  {self.reason:<20} deviation {self.deviation:.3f} m  "
                f"rho_hat {self.rho_hat_before:.3f} m  solve {1e3 * self.solve_time:.1f} ms "
                f"({self.iterations} it, {self.status})  {outcome}")


@dataclass
class Flight:
    """A flown mission.

    Attributes:
        table: flight.parquet: per record step, t, flown state (trajectory columns), active
            reference (``ref_*``), nominal position (``nom_p_*``), ``segment`` kind,
            ``rho_hat`` [m], ``deviation`` [m] from the active reference, disturbance force
            ``f_x, f_y, f_z`` [N].
        events: The triggers, in time order.
        checks: Every monitor check.
        recoveries: The recovery trajectory of each successful event, by event index.
        nominal: The nominal plan flown (switched at each adopted mission re-plan).
        mission_plans: Each adopted mission re-plan's trajectory, by event index.
        final_frames: The frames' true poses at the flight's last sample.
        summary: status, reason and diverged_at (`Outcome`), then triggers, recoveries,
            fallbacks, min rho_hat, collisions, reconnection error, solve-time percentiles,
            tracking error (see `summarise`).
    """

    table: pd.DataFrame
    events: list[Event]
    checks: list[Check]
    recoveries: dict[int, Trajectory]
    summary: dict[str, float | int | str]
    nominal: Trajectory = field(repr=False)
    mission_plans: dict[int, Trajectory] = field(default_factory=dict, repr=False)
    final_frames: dict[str, FramePose] = field(default_factory=dict, repr=False)

    def events_table(self) -> pd.DataFrame:
        """replans.parquet: one row per event."""
        columns = list(Event.__dataclass_fields__)
        return pd.DataFrame([asdict(e) for e in self.events], columns=columns)


def simulate(mission: CompiledMission, plan_trajectory: pd.DataFrame,
             disturbances: Disturbances | Callable[[int], Disturbances] | None = None,
             seed: int = 0, config: RuntimeConfig | None = None, *,
             replanner: RecoveryProblem | None = None, replan: bool = True,
             mission_replanner: MissionReplanner | None = None) -> Flight:
    """Flies ``plan_trajectory`` in closed loop (see the module docstring).

    Args:
        mission: The `Mission` (critical formula, regions, frames, vehicle).
        plan_trajectory: The nominal plan as a trajectory table (README "Trajectory tables").
        disturbances: The disturbances, or a function of the seed making them (a random
            family); default none.
        seed: Seed for a random disturbance family; recorded in the summary.
        config: Runtime settings (default ``specs/runtime.toml``).
        replanner: A built recovery problem to reuse (default: built once per mission).
        replan: False flies the plan with monitoring only (events record no recovery and
            no mission re-plan).
        mission_replanner: The mission re-planner of the "worker moved" trigger (default:
            `MissionReplanner`, built before the flight when a frame can move: a worker
            disturbance or observation noise).

    Returns:
        The `Flight`.
    """
    config = config or load_runtime_config()
    vehicle = _multirotor(mission)
    n = vehicle.n_rotors
    if callable(disturbances):
        disturbances = disturbances(seed)
    disturbances = disturbances or Disturbances()
    disturbances.check_against(list(mission.frames), vehicle)

    nominal = Trajectory.from_table(plan_trajectory, n)
    envelope = Envelope.around(mission, nominal.states[:, 0:3], vehicle, config.envelope)
    critical = CriticalSet.from_mission(mission)
    monitor = Monitor(critical, config.monitor)
    problem = (replanner or recovery_problem(mission, config)) if replan else None
    if problem is not None:
        problem.forget()  # one flight's recoveries warm-start each other, not the next's
    start_state = nominal.states[0].copy()
    start_state[6:12] = 0.0
    plant = Plant(vehicle, config.plant, from_paper_state(start_state, n))
    plant.time = nominal.start
    controller = TrackingController(vehicle, config.controller, config.plant.rotor_time_constant)
    predictor = Plant(vehicle, PlantConfig(config.replanner.predict_step,
                                           config.plant.rotor_time_constant))
    reference = Reference(nominal)
    nominal_frames = mission.frame_poses()
    watch = WorkerTrigger(nominal_frames, config.worker, seed)
    if (mission_replanner is None and replan and config.worker.replan
            and (disturbances.workers or config.worker.position_noise
                 or config.worker.angle_noise)):
        mission_replanner = MissionReplanner(mission, config.worker)
    active_plan = plan_trajectory

    period = config.controller.period
    substeps = max(1, round(period / config.plant.step))
    record_every = max(1, round(config.simulation.record_step / period))
    t_end = nominal.end + config.simulation.tail
    next_check = nominal.start + config.monitor.T_e
    last_safe = start_state[0:3].copy()
    in_fallback = False
    events: list[Event] = []
    checks: list[Check] = []
    recoveries: dict[int, Trajectory] = {}
    mission_plans: dict[int, Trajectory] = {}
    rows: list[np.ndarray] = []
    tick = 0
    outcome = Outcome()

    while plant.time < t_end - 1e-9:
        t = plant.time
        x = plant.paper_state()
        why = envelope.violation(x)
        if why is not None:
            outcome = Outcome("diverged", why, round(t, 9))
            break
        frames = disturbances.frame_poses(t, nominal_frames)
        if t >= next_check - 1e-9:
            next_check += config.monitor.T_e
            x_ref = reference.sample(t)[0]
            ahead = np.array([reference.sample(t + s)[0][0:3]
                              for s in monitor.prediction_offsets()])
            predicted = monitor.predicted_position(x[0:3], x[6:9], x_ref[0:3], x_ref[6:9],
                                                   ahead)
            check = monitor.check(t, x[0:3], x_ref[0:3], frames, predicted, euler=x[3:6])
            checks.append(check)
            if not check.triggered:
                last_safe = x[0:3].copy()
            if (check.triggered or in_fallback) and problem is not None:
                event = _replan(len(events), t, x, check, plant, controller, predictor,
                                reference, reference.nominal, problem, critical, frames,
                                config, vehicle, last_safe, in_fallback)
                events.append(event)
                in_fallback = event.fallback
                if not event.fallback:
                    recoveries[event.index] = reference.segments[-1].trajectory
            elif check.triggered:
                events.append(_unplanned_event(len(events), t, check))
            change = watch.change(watch.observe(frames))
            if change is not None:
                flown = Flown(rows, n, reference.nominal.start)
                event, adopted = _replan_mission(
                    len(events), t, change, check, flown, plant, controller, predictor,
                    reference, mission, mission_replanner if replan else None, active_plan,
                    config)
                watch.requested_for(change)
                events.append(event)
                if adopted is not None:
                    watch.adopted(change)
                    active_plan = adopted
                    mission_plans[event.index] = Trajectory.from_table(adopted, n)
                    in_fallback = False
        x_ref, u_ref, kind = reference.sample(t)
        command = controller.command(x, x_ref, u_ref, period, reference.assumed_force(t))
        plant.efficiency = disturbances.efficiency(t, n)
        for impulse in disturbances.impulses_in(t, t + period):
            plant.apply_impulse(np.array(impulse.impulse), np.array(impulse.angular))
        force, torque = disturbances.wrench(t, x[6:9])
        if tick % record_every == 0:
            rho = critical.margin(x[0:3], frames, x[3:6])
            nominal_p = reference.nominal.sample(t)[0][0:3]
            rows.append(np.concatenate([[t], x, x_ref, nominal_p, [rho],
                                        [np.linalg.norm(x[0:3] - x_ref[0:3])], force,
                                        _pose_columns(frames, mission), [_KINDS.index(kind)]]))
        tick += 1
        plant.step(command, force if force.any() else None,
                   torque if torque.any() else None, steps=substeps)

    table = _flight_table(rows, n, vehicle, list(mission.frames))
    _fill_flown_metrics(events, table, reference.nominal, config)
    robustness = (flown_mission_robustness(mission, table, disturbances, nominal.start)
                  if outcome.status == "completed" else math.nan)
    summary = {**outcome.summary(), "mission_robustness": robustness,
               "mission_satisfied": bool(robustness > 0.0),
               **summarise(events, table, checks, config)}
    summary["seed"] = seed
    summary["disturbances"] = "; ".join(disturbances.sources) or "none"
    last = float(table["t"].iloc[-1]) if len(table) else nominal.start
    return Flight(table, events, checks, recoveries, summary, reference.nominal, mission_plans,
                  disturbances.frame_poses(last, nominal_frames))


_KINDS = ("nominal", "recovery", "fallback")


@dataclass(frozen=True)
class Outcome:
    """How a flight ended: ``status`` "completed" (flown to the plan's end and its tail) or
    "diverged" (the state left the `Envelope`: ``reason``, one sentence, at ``diverged_at``
    [s]; the flight table stops before that sample)."""

    status: str = "completed"
    reason: str = ""
    diverged_at: float = math.nan

    def summary(self) -> dict[str, float | str]:
        """The summary's first keys: status, reason, diverged_at [s] (nan when completed)."""
        return {"status": self.status, "reason": self.reason, "diverged_at": self.diverged_at}


def _replan(index: int, t_l: float, x: np.ndarray, check: Check, plant: Plant,
            controller: TrackingController, predictor: Plant, reference: Reference,
            nominal: Trajectory, problem: RecoveryProblem, critical: CriticalSet, frames,
            config: RuntimeConfig, vehicle: Vehicle, last_safe: np.ndarray,
            in_fallback: bool) -> Event:
    t_c = config.replanner.t_c
    t0 = t_l + t_c
    force = controller.force_estimate.copy()
    x_pred = _predict(plant.state, t_l, t0, controller, predictor, reference, config)
    rho_pred = critical.margin(x_pred[0:3], frames, x_pred[3:6])
    result = problem.solve(x_pred, t0, nominal, frames, config.monitor.kappa_crit, force)
    reason = check.reason if check.triggered else "resume"
    overran = result.solve_time > t_c
    fallback = overran or not result.success
    if fallback:
        why = (f"solve took {1e3 * result.solve_time:.0f} ms > t_c = {1e3 * t_c:.0f} ms"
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
                 fallback, why, t0, t_reconnect)


def _replan_mission(index: int, t_l: float, change: PoseChange, check: Check, flown: Flown,
                    plant: Plant, controller: TrackingController, predictor: Plant,
                    reference: Reference, mission: CompiledMission,
                    replanner: MissionReplanner | None, active_plan: pd.DataFrame,
                    config: RuntimeConfig) -> tuple[Event, pd.DataFrame | None]:
    """The mission re-planned for ``change.observed`` from the mission sample t0 at or
    after t_l + t_c: the prefix is the flown states at the samples up to t_l and the
    predicted ones after (up to t0). Adopted (the reference's nominal plan switches at t0)
    when it verifies; returns the event and the adopted plan's table (None if not)."""
    start, step = reference.nominal.start, mission.step
    j = math.ceil((t_l + config.replanner.t_c - start) / step - 1e-9)
    t0 = start + j * step
    pose = change.observed[change.frame]
    rotation = np.asarray(pose.rotation)
    position = np.asarray(pose.position, dtype=float)

    def event(status: str, why: str = "", solve_time: float = 0.0,
              robustness: float = math.nan) -> Event:
        return Event(index, t_l, change.describe(), check.deviation, check.rho_hat,
                     math.nan, math.nan, solve_time, 0, status, not why, False, why, t0,
                     math.nan, kind="mission", frame=change.frame, pose_x=float(position[0]),
                     pose_y=float(position[1]), pose_z=float(position[2]),
                     pose_yaw=math.atan2(rotation[1, 0], rotation[0, 0]),
                     robustness=robustness)

    if replanner is None:
        return event("monitor only", "mission re-planning is off"), None
    if j >= mission.steps:
        return event("too late", f"t0 = {t0:.2f} s leaves no mission sample to plan"), None
    times = start + step * np.arange(j + 1)
    past = times <= t_l + 1e-9
    prefix = np.empty((j + 1, plant.paper_state().size))
    prefix[past] = flown.states_at(times[past])
    prefix[~past] = _predict_path(plant.state, t_l, times[~past], controller, predictor,
                                  reference, config)
    result = replanner.solve(change.observed, prefix, active_plan)
    if not result.success or result.trajectory is None:
        return event("not verified", result.message or "the re-plan did not verify",
                     result.solve_time, result.robustness), None
    reference.switch_nominal(Trajectory.from_table(result.trajectory, prefix.shape[1] - 12), t0)
    return event("adopted", "", result.solve_time, result.robustness), result.trajectory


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


def flown_mission_robustness(mission: CompiledMission, table: pd.DataFrame,
                             disturbances: Disturbances, start: float) -> float:
    """The exact robustness of the flown trajectory (flight table ``table``) sampled at the
    mission's step from ``start`` [s], against each frame's true pose at each sample (the
    worker where they really were); nan when the flight did not cover the mission."""
    times = start + mission.step * np.arange(mission.steps + 1)
    t = table["t"].to_numpy()
    if not t.size or t[-1] < times[-1] - 1e-6:
        return math.nan
    vehicle = _multirotor(mission)
    columns = state_columns(vehicle.n_rotors)
    flown = np.array(table[columns], dtype=float)
    flown[:, 5] = np.unwrap(flown[:, 5])
    states = np.column_stack([np.interp(times, t, column) for column in flown.T])
    inputs = np.zeros((times.size, vehicle.n_rotors))
    inputs[:-1] = np.diff(states[:, 12:], axis=0) / mission.step
    sampled = trajectory_table(times, states, inputs, vehicle.c_f)
    nominal = mission.frame_poses()
    poses = [disturbances.frame_poses(float(tk), nominal) for tk in times]
    frames = {name: FramePose(np.stack([np.asarray(p[name].position, dtype=float)
                                        for p in poses]),
                              np.stack([np.asarray(p[name].rotation, dtype=float)
                                        for p in poses]), timed=True)
              for name in mission.frames}
    return float(mission_robustness(mission, sampled, frames=frames))


def _unplanned_event(index: int, t: float, check: Check) -> Event:
    return Event(index, t, check.reason, check.deviation, check.rho_hat, math.nan, math.nan,
                 0.0, 0, "monitor only", False, False, "", math.nan, math.nan)


def _predict(state: PlantState, t_l: float, t0: float, controller: TrackingController,
             predictor: Plant, reference: Reference, config: RuntimeConfig) -> np.ndarray:
    """The state at t0 predicted by flying copies of the plant and controller from t_l
    with the controller's external-force estimate [N, world] at t_l as the only
    disturbance (held constant; zero when the observer is off)."""
    return _predict_path(state, t_l, np.array([t0]), controller, predictor, reference,
                         config)[-1]


def _predict_path(state: PlantState, t_l: float, times: np.ndarray,
                  controller: TrackingController, predictor: Plant, reference: Reference,
                  config: RuntimeConfig) -> np.ndarray:
    """The states (len(times), nx) predicted as `_predict` does at each of the increasing
    ``times`` [s] after t_l."""
    predictor.set_state(state, t_l)
    predictor.efficiency = np.ones_like(predictor.efficiency)
    shadow = copy.deepcopy(controller)
    force = controller.force_estimate.copy()
    dt = config.replanner.predict_step
    out = []
    done = 0
    for target in times:
        steps = max(1, round((float(target) - t_l) / dt))
        for _ in range(steps - done):
            t = predictor.time
            x = predictor.paper_state()
            x_ref, u_ref, _ = reference.sample(t)
            predictor.step(shadow.command(x, x_ref, u_ref, dt, reference.assumed_force(t)),
                           force if force.any() else None)
        done = max(done, steps)
        out.append(predictor.paper_state())
    return np.array(out)


def _pose_columns(frames: Mapping[str, FramePose], mission: CompiledMission) -> np.ndarray:
    """Each mission frame's true position [m] and yaw [rad] (the flight table's
    ``frame_<name>_*`` columns)."""
    values = []
    for name in mission.frames:
        pose = frames[name]
        rotation = np.asarray(pose.rotation)
        values += [*np.asarray(pose.position, dtype=float),
                   math.atan2(rotation[1, 0], rotation[0, 0])]
    return np.array(values)


def _flight_table(rows: list[np.ndarray], n: int, vehicle: Vehicle,
                  frames: list[str]) -> pd.DataFrame:
    states = state_columns(n)
    poses = [f"frame_{name}_{axis}" for name in frames for axis in ("x", "y", "z", "yaw")]
    columns = (["t", *states, *(f"ref_{c}" for c in states), "nom_p_x", "nom_p_y", "nom_p_z",
                "rho_hat", "deviation", "f_x", "f_y", "f_z", *poses, "segment"])
    data = np.array(rows).reshape(len(rows), len(columns))
    table = pd.DataFrame(data, columns=columns)
    table["segment"] = [_KINDS[int(k)] for k in data[:, -1]]
    for i in range(n):
        table[f"rotor_speed_{i + 1}"] = np.sqrt(np.maximum(table[f"xi_{i + 1}"], 0.0) / vehicle.c_f)
    return table


def _fill_flown_metrics(events: list[Event], table: pd.DataFrame, nominal: Trajectory,
                        config: RuntimeConfig) -> None:
    t = table["t"].to_numpy()
    positions = table[["p_x", "p_y", "p_z"]].to_numpy()
    rho = table["rho_hat"].to_numpy()
    if not t.size:
        return
    for event in events:
        if event.fallback or not event.success or math.isnan(event.t_reconnect):
            continue
        if event.t_reconnect <= t[-1]:
            flown = np.array([np.interp(event.t_reconnect, t, positions[:, i]) for i in range(3)])
            event.reconnection_error = float(
                np.linalg.norm(flown - nominal.sample(event.t_reconnect)[0][0:3]))
        window = (t >= event.t_start + config.replanner.margin_ramp_time) & (
            t <= event.t_reconnect)
        if window.any():
            event.rho_hat_flown_recovery = float(rho[window].min())


def summarise(events: list[Event], table: pd.DataFrame, checks: list[Check],
              config: RuntimeConfig) -> dict[str, float | int | str]:
    """The flight's summary numbers.

    Keys: triggers (of every kind), recoveries (successful solves within t_c), fallbacks,
    min_rho_hat [m]
    (whole flight), min_rho_hat_recovered [m] (flown, on each recovery after its margin
    ramp), collisions (entries into rho_hat < 0, i.e. leaving the workspace or entering a
    forbidden region), max/median reconnection_error [m], solve_time p50/p90/max [ms],
    max and median tracking error [m] (deviation from the active reference), mission re-plans
    (the worker moved) requested and adopted, their largest wall-clock solve time [s].
    """
    solved = [e for e in events if e.kind == "recovery" and e.status != "monitor only"]
    mission_replans = [e for e in events if e.kind == "mission"]
    replan_times = [e.solve_time for e in mission_replans if e.status != "monitor only"]
    times = np.array([e.solve_time for e in solved]) * 1e3
    errors = np.array([e.reconnection_error for e in events
                       if not math.isnan(e.reconnection_error)])
    recovered = np.array([e.rho_hat_flown_recovery for e in events
                          if not math.isnan(e.rho_hat_flown_recovery)])
    rho = table["rho_hat"].to_numpy()
    below = rho < 0.0
    collisions = int(below[:1].sum()) + int(np.sum(below[1:] & ~below[:-1]))
    nan = math.nan
    deviation = table["deviation"]
    return {
        "triggers": len(events),
        "recoveries": sum(1 for e in solved if not e.fallback),
        "fallbacks": sum(1 for e in solved if e.fallback),
        "min_rho_hat": float(rho.min()) if rho.size else nan,
        "min_rho_hat_recovered": float(recovered.min()) if recovered.size else nan,
        "collisions": collisions,
        "reconnection_error_max": float(errors.max()) if errors.size else nan,
        "reconnection_error_median": float(np.median(errors)) if errors.size else nan,
        "solve_time_p50_ms": float(np.percentile(times, 50)) if times.size else nan,
        "solve_time_p90_ms": float(np.percentile(times, 90)) if times.size else nan,
        "solve_time_max_ms": float(times.max()) if times.size else nan,
        "tracking_error_max": float(deviation.max()) if len(deviation) else nan,
        "tracking_error_median": float(deviation.median()) if len(deviation) else nan,
        "mission_replans": len(mission_replans),
        "mission_replans_adopted": sum(e.status == "adopted" for e in mission_replans),
        "mission_replan_time_max_s": max(replan_times) if replan_times else nan,
        "kappa_crit": config.monitor.kappa_crit,
        "zeta": config.monitor.zeta,
    }


def summary_json(summary: Mapping[str, object]) -> str:
    """summary.json: strict JSON (a nan or infinite number, "not measured", is null)."""
    def strict(value: object) -> object:
        if isinstance(value, float | np.floating) and not math.isfinite(value):
            return None
        if isinstance(value, np.integer | np.bool_):
            return value.item()
        return value

    return json.dumps({k: strict(v) for k, v in summary.items()}, indent=2, allow_nan=False,
                      default=str)


def nominal_start(table: pd.DataFrame) -> float:
    """First time [s] of a trajectory table."""
    return float(table["t"].iloc[0])


def record_reference(mission: CompiledMission, table: pd.DataFrame,
                     config: RuntimeConfig | None = None,
                     step: float | None = None) -> pd.DataFrame:
    """A dynamically consistent stand-in for a plan: flies ``table`` (any trajectory table,
    e.g. a hand-made path) with the tracking controller, without disturbances or
    replanning, and records the flown states every ``step`` [s] (default the mission's
    step) with ``u`` the finite differences of the rotor forces."""
    config = config or load_runtime_config()
    flight = simulate(mission, table, None, 0, config.replace(simulation={"tail": 0.0}),
                      replan=False)
    vehicle = _multirotor(mission)
    n = vehicle.n_rotors
    step = step or mission.step
    times = nominal_start(table) + step * np.arange(
        round((table["t"].iloc[-1] - nominal_start(table)) / step) + 1)
    flown = flight.table
    states = np.column_stack([np.interp(times, flown["t"], flown[c])
                              for c in state_columns(n)])
    inputs = np.zeros((times.size, n))
    inputs[:-1] = np.diff(states[:, 12:], axis=0) / step
    return trajectory_table(times, states, inputs, vehicle.c_f)
