"""Closed-loop flight of a plan: plant, tracking controller, disturbances, event monitor and
recovery replanning (the timeline of one flight, the trigger's prediction and the fallback
are described in ``docs/runtime.md``). `simulate` builds a flight's parts and flies them
(`flight_loop.fly`); the events are in `flight_events`, the table and summary in
`flight_summary`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np
import pandas as pd

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.compiler.semantics.trajectory import mission_robustness
from stlmission.compiler.vehicles.articulated import ArticulatedVehicle
from stlmission.compiler.vehicles.multirotor import Vehicle, load_vehicle
from stlmission.runtime.arm_controller import ArmController
from stlmission.runtime.arm_critical import arm_critical_set
from stlmission.runtime.arm_flight import arm_flight, arm_summary, rigid_view
from stlmission.runtime.arm_track import ArmTrack
from stlmission.runtime.articulated_plant import ArticulatedPlant
from stlmission.runtime.config import PlantConfig, RuntimeConfig, load_runtime_config
from stlmission.runtime.controller import TrackingController
from stlmission.runtime.critical_faces import FacedCriticalSet
from stlmission.runtime.disturbances import Disturbances
from stlmission.runtime.envelope import Envelope
from stlmission.runtime.flight_events import Event, RigidTrack, Track
from stlmission.runtime.flight_loop import (
    CompiledStepper,
    FlightParts,
    PythonStepper,
    Stepper,
    fly,
)
from stlmission.runtime.flight_rows import arm_columns
from stlmission.runtime.flight_step import flight_step
from stlmission.runtime.flight_summary import (
    Outcome,
    fill_flown_metrics,
    flight_table,
    summarise,
    summary_json,
)
from stlmission.runtime.joint_reference import joint_columns
from stlmission.runtime.mission_replanner import MissionReplanner
from stlmission.runtime.monitor import Check, CriticalSet, Monitor
from stlmission.runtime.plant import Plant, from_paper_state
from stlmission.runtime.reference import Reference, Trajectory, state_columns, trajectory_table
from stlmission.runtime.replanner import RecoveryProblem
from stlmission.runtime.worker_trigger import WorkerTrigger

__all__ = ["Event", "Flight", "Outcome", "flown_mission_robustness", "recovery_problem",
           "record_reference", "simulate", "summarise", "summary_json"]

_PROBLEMS: dict[tuple, RecoveryProblem] = {}


def _multirotor(mission: CompiledMission) -> Vehicle:
    """The mission's vehicle as loaded by the resolver (a kinematic one is read again, so
    that its `VehicleError` says it has no rotors); an articulated one's rigid view
    (`arm_flight.rigid_view`)."""
    vehicle = mission.vehicle
    if isinstance(vehicle, ArticulatedVehicle):
        return rigid_view(vehicle)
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
class Flight:
    """A flown mission.

    Attributes:
        table: flight.parquet: per record step, t, flown state (trajectory columns), active
            reference (``ref_*``), nominal position (``nom_p_*``), ``segment`` kind,
            ``rho_hat`` [m], ``deviation`` [m] from the active reference, disturbance force
            ``f_x, f_y, f_z`` [N]; for an articulated vehicle also the arm's flown and
            reference joint columns (`flight_rows.arm_columns`).
        events: The triggers, in time order.
        checks: Every monitor check.
        recoveries: The recovery trajectory of each successful event, by event index.
        nominal: The nominal plan flown (switched at each adopted mission re-plan).
        mission_plans: Each adopted mission re-plan's trajectory table (README "Trajectory
            tables": an arm's joint columns too), by event index.
        final_frames: The frames' true poses at the flight's last sample.
        summary: status, reason and diverged_at (`Outcome`), then triggers, recoveries,
            fallbacks, min rho_hat, collisions, reconnection error, solve-time percentiles,
            tracking error (see `summarise`), simulation_time_s.
        simulation_time: Wall time [s] of the flight loop alone (no start-up, no
            compilation; the replanner's solves included).
    """

    table: pd.DataFrame
    events: list[Event]
    checks: list[Check]
    recoveries: dict[int, Trajectory]
    summary: dict[str, float | int | str]
    nominal: Trajectory = field(repr=False)
    mission_plans: dict[int, pd.DataFrame] = field(default_factory=dict, repr=False)
    final_frames: dict[str, FramePose] = field(default_factory=dict, repr=False)
    simulation_time: float = math.nan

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
    articulated = mission.vehicle if isinstance(mission.vehicle, ArticulatedVehicle) else None
    if articulated is not None:  # what the flight of an arm cannot do yet (arm_flight)
        config = config.replace(plant={"backend": "python"})
    n = vehicle.n_rotors
    if callable(disturbances):
        disturbances = disturbances(seed)
    disturbances = disturbances or Disturbances()
    disturbances.check_against(list(mission.frames), vehicle, plan_trajectory, config)

    nominal = Trajectory.from_table(plan_trajectory, n)
    envelope = Envelope.around(mission, nominal.states[:, 0:3], vehicle, config.envelope)
    arm_critical = arm_critical_set(mission) if articulated is not None else None
    critical = FacedCriticalSet(arm_critical.critical if arm_critical is not None
                                else CriticalSet.from_mission(mission))
    monitor = Monitor(critical, config.monitor)
    # the recovery problem models a rigid multirotor: an arm's flight has none
    problem = (replanner or recovery_problem(mission, config)) \
        if replan and articulated is None else None
    if problem is not None:
        problem.forget()  # one flight's recoveries warm-start each other, not the next's
    start_state = nominal.states[0].copy()
    start_state[6:12] = 0.0
    compiled = config.plant.backend == "compiled"
    reference = Reference(nominal)
    arm = (arm_flight(articulated, plan_trajectory, start_state, nominal.start, reference,
                      disturbances, envelope, config) if articulated is not None else None)
    plant: Plant | ArticulatedPlant
    controller: TrackingController | ArmController
    if arm is not None:
        plant, controller = arm.plant, arm.controller
    else:
        plant = Plant(vehicle, config.plant, from_paper_state(start_state, n))
        plant.time = nominal.start
        controller = TrackingController(vehicle, config.controller,
                                        config.plant.rotor_time_constant)
    # the look-ahead of a re-plan: one plant step per period (built only when one can come)
    predictor = (flight_step(vehicle, 1) if compiled and replan else
                 Plant(vehicle, PlantConfig(config.replanner.predict_step,
                                            config.plant.rotor_time_constant)))
    track: Track = (ArmTrack(arm.stepper, config) if arm is not None else
                    RigidTrack(plant, controller, predictor, reference, config))
    nominal_frames = mission.frame_poses()
    watch = WorkerTrigger(nominal_frames, config.worker, seed)
    if (mission_replanner is None and replan and config.worker.replan
            and (disturbances.workers or config.worker.position_noise
                 or config.worker.angle_noise)):
        mission_replanner = MissionReplanner(mission, config.worker)

    stepper: Stepper
    if arm is not None:
        stepper = arm.stepper
    elif compiled:
        stepper = CompiledStepper(flight_step(vehicle, max(1, round(config.controller.period
                                                                    / config.plant.step))),
                                  plant, controller, disturbances, config)
    else:
        stepper = PythonStepper(plant, controller, disturbances, envelope, config)
    record = fly(FlightParts(mission, vehicle, config, disturbances, envelope, critical,
                             monitor, problem, plant, controller, predictor, reference,
                             nominal_frames, watch, mission_replanner, plan_trajectory,
                             stepper, replan, track))
    events, outcome = record.events, record.outcome
    # every control period's row: the summary reads these, flight.parquet keeps the
    # record_step grid
    periods = flight_table(record.rows, n, vehicle, list(mission.frames))
    if arm is not None:  # the arm's reference as flown: switched by adopted re-plans
        periods = arm_columns(periods, arm.stepper.arm_rows, arm.stepper.joints)
    table = periods[record.recorded].reset_index(drop=True)
    fill_flown_metrics(events, periods, reference, config)
    robustness = (flown_mission_robustness(mission, periods, disturbances, nominal.start)
                  if outcome.status == "completed" else math.nan)
    summary = {**outcome.summary(), "mission_robustness": robustness,
               "mission_satisfied": bool(robustness > 0.0),
               **summarise(events, periods, record.checks, config)}
    if arm is not None:
        summary.update(arm_summary(periods, arm.stepper.joints,
                                   arm_critical.skipped if arm_critical else ()))
    summary["seed"] = seed
    summary["disturbances"] = "; ".join(disturbances.sources) or "none"
    last = float(periods["t"].iloc[-1]) if len(periods) else nominal.start
    summary["simulation_time_s"] = record.simulation_time
    flown = record.periods * config.controller.period  # [s] of flight simulated
    summary["real_time_factor"] = (flown / record.simulation_time
                                   if record.simulation_time > 0 else math.nan)
    return Flight(table, events, record.checks, record.recoveries, summary, reference.nominal,
                  record.mission_plans, disturbances.frame_poses(last, nominal_frames),
                  record.simulation_time)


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
    if isinstance(mission.vehicle, ArticulatedVehicle):  # the arm's flown columns too
        names = tuple(joint.name for joint in mission.vehicle.joints)
        sampled = sampled.assign(**{c: np.interp(times, t, table[c].to_numpy())
                                    for c in joint_columns(names)})
    nominal = mission.frame_poses()
    poses = [disturbances.frame_poses(float(tk), nominal) for tk in times]
    frames = {name: FramePose(np.stack([np.asarray(p[name].position, dtype=float)
                                        for p in poses]),
                              np.stack([np.asarray(p[name].rotation, dtype=float)
                                        for p in poses]), timed=True)
              for name in mission.frames}
    return float(mission_robustness(mission, sampled, frames=frames))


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
