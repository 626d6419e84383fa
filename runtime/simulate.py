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
from stlmission.compiler.vehicles.multirotor import Vehicle, load_vehicle
from stlmission.runtime.config import PlantConfig, RuntimeConfig, load_runtime_config
from stlmission.runtime.controller import TrackingController
from stlmission.runtime.disturbances import Disturbances
from stlmission.runtime.envelope import Envelope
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

    def describe(self) -> str:
        """One line for the terminal."""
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

    def events_table(self) -> pd.DataFrame:
        """replans.parquet: one row per event."""
        columns = list(Event.__dataclass_fields__)
        return pd.DataFrame([asdict(e) for e in self.events], columns=columns)


def simulate(mission: CompiledMission, plan_trajectory: pd.DataFrame,
             disturbances: Disturbances | Callable[[int], Disturbances] | None = None,
             seed: int = 0, config: RuntimeConfig | None = None, *,
             replanner: RecoveryProblem | None = None, replan: bool = True) -> Flight:
    """Flies ``plan_trajectory`` in closed loop (see the module docstring).

    Args:
        mission: The `Mission` (critical formula, regions, frames, vehicle).
        plan_trajectory: The nominal plan as a trajectory table (README "Trajectory tables").
        disturbances: The disturbances, or a function of the seed making them (a random
            family); default none.
        seed: Seed for a random disturbance family; recorded in the summary.
        config: Runtime settings (default ``specs/runtime.toml``).
        replanner: A built recovery problem to reuse (default: built once per mission).
        replan: False flies the plan with monitoring only (events record no recovery).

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
            check = monitor.check(t, x[0:3], x_ref[0:3], frames, predicted)
            checks.append(check)
            if not check.triggered:
                last_safe = x[0:3].copy()
            if (check.triggered or in_fallback) and problem is not None:
                event = _replan(len(events), t, x, check, plant, controller, predictor,
                                reference, nominal, problem, critical, frames, config,
                                vehicle, last_safe, in_fallback)
                events.append(event)
                in_fallback = event.fallback
                if not event.fallback:
                    recoveries[event.index] = reference.segments[-1].trajectory
            elif check.triggered:
                events.append(_unplanned_event(len(events), t, check))
        x_ref, u_ref, kind = reference.sample(t)
        command = controller.command(x, x_ref, u_ref, period, reference.assumed_force(t))
        plant.efficiency = disturbances.efficiency(t, n)
        for impulse in disturbances.impulses_in(t, t + period):
            plant.apply_impulse(np.array(impulse.impulse), np.array(impulse.angular))
        force, torque = disturbances.wrench(t, x[6:9])
        if tick % record_every == 0:
            rho = critical.margin(x[0:3], frames)
            nominal_p = nominal.sample(t)[0][0:3]
            rows.append(np.concatenate([[t], x, x_ref, nominal_p, [rho],
                                        [np.linalg.norm(x[0:3] - x_ref[0:3])], force,
                                        [_KINDS.index(kind)]]))
        tick += 1
        plant.step(command, force if force.any() else None,
                   torque if torque.any() else None, steps=substeps)

    table = _flight_table(rows, n, vehicle)
    _fill_flown_metrics(events, table, nominal, config)
    summary = {**outcome.summary(), **summarise(events, table, checks, config)}
    summary["seed"] = seed
    summary["disturbances"] = "; ".join(disturbances.sources) or "none"
    return Flight(table, events, checks, recoveries, summary, nominal)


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
    rho_pred = critical.margin(x_pred[0:3], frames)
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


def _unplanned_event(index: int, t: float, check: Check) -> Event:
    return Event(index, t, check.reason, check.deviation, check.rho_hat, math.nan, math.nan,
                 0.0, 0, "monitor only", False, False, "", math.nan, math.nan)


def _predict(state: PlantState, t_l: float, t0: float, controller: TrackingController,
             predictor: Plant, reference: Reference, config: RuntimeConfig) -> np.ndarray:
    """The state at t0 predicted by flying copies of the plant and controller from t_l
    with the controller's external-force estimate [N, world] at t_l as the only
    disturbance (held constant; zero when the observer is off)."""
    predictor.set_state(state, t_l)
    predictor.efficiency = np.ones_like(predictor.efficiency)
    shadow = copy.deepcopy(controller)
    force = controller.force_estimate.copy()
    dt = config.replanner.predict_step
    steps = max(1, round((t0 - t_l) / dt))
    for _ in range(steps):
        t = predictor.time
        x = predictor.paper_state()
        x_ref, u_ref, _ = reference.sample(t)
        predictor.step(shadow.command(x, x_ref, u_ref, dt, reference.assumed_force(t)),
                       force if force.any() else None)
    return predictor.paper_state()


def _flight_table(rows: list[np.ndarray], n: int, vehicle: Vehicle) -> pd.DataFrame:
    states = state_columns(n)
    columns = (["t", *states, *(f"ref_{c}" for c in states), "nom_p_x", "nom_p_y", "nom_p_z",
                "rho_hat", "deviation", "f_x", "f_y", "f_z", "segment"])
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

    Keys: triggers, recoveries (successful solves within t_c), fallbacks, min_rho_hat [m]
    (whole flight), min_rho_hat_recovered [m] (flown, on each recovery after its margin
    ramp), collisions (entries into rho_hat < 0, i.e. leaving the workspace or entering a
    forbidden region), max/median reconnection_error [m], solve_time p50/p90/max [ms],
    max and median tracking error [m] (deviation from the active reference).
    """
    solved = [e for e in events if e.status != "monitor only"]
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
