"""The loop of one flight: Python at the monitor's rate only.

The flight's control periods are fixed in advance (`flight_clock`: the same float clock the
plant keeps, so the same periods and the same check instants). At each check the monitor,
the worker trigger and the replanner run in Python against the plant's and the
controller's state; the periods up to the next check are then flown in one go by a
`Stepper` from the reference sampled for all of them (`Reference.sample_many`, fixed
between checks: a recovery or a re-plan is spliced in only at a check): the compiled
step (`flight_step`, the default) or the Python plant and controller period by period
(``[plant] backend = "python"``, the reference implementation). The window's rows are
computed together (`flight_rows`), one per control period: the summary's flown numbers read
them all, flight.parquet keeps those on the ``record_step`` grid (`FlightRecord.recorded`).
The window's states are screened against the envelope.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import pandas as pd

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.compiler.vehicles.multirotor import Vehicle
from stlmission.runtime.config import RuntimeConfig
from stlmission.runtime.controller import TrackingController
from stlmission.runtime.critical_faces import FacedCriticalSet
from stlmission.runtime.disturbances import Disturbances
from stlmission.runtime.envelope import Envelope
from stlmission.runtime.flight_events import (
    Event,
    Flown,
    Track,
    replan_mission,
    replan_recovery,
    unplanned_event,
)
from stlmission.runtime.flight_inputs import period_disturbances
from stlmission.runtime.flight_rows import first_violation, flight_rows
from stlmission.runtime.flight_step import FlightStep, carried_state, parameters, restore_state
from stlmission.runtime.flight_summary import Outcome
from stlmission.runtime.mission_replanner import MissionReplanner
from stlmission.runtime.monitor import Check, Monitor
from stlmission.runtime.plant import Plant
from stlmission.runtime.reference import Reference, ReferenceSamples, Trajectory
from stlmission.runtime.replanner import RecoveryProblem
from stlmission.runtime.worker_trigger import PoseChange, WorkerTrigger

__all__ = ["Clock", "CompiledStepper", "FlightParts", "FlightRecord", "PendingReplan",
           "Progress", "PythonStepper", "Stepper", "flight_clock", "fly"]


@dataclass(frozen=True)
class Clock:
    """The start times [s] of a flight's control periods and which hold a monitor check."""

    times: np.ndarray
    checks: np.ndarray


def flight_clock(start: float, end: float, plant_step: float, substeps: int,
                 check_period: float) -> Clock:
    """The periods from ``start`` while before ``end`` [s], each ``substeps`` plant steps
    of ``plant_step`` [s] added one by one (the plant's own clock, rounding included), a
    check at the first period at or after each multiple of ``check_period`` [s]."""
    # np.add.accumulate adds one step at a time, as `Plant.step` advances its clock
    steps = int(math.ceil((end - start) / plant_step)) + 2 * substeps + 2
    clock = np.add.accumulate(np.concatenate([[start], np.full(steps, plant_step)]))
    times = clock[::substeps]
    times = times[times < end - 1e-9]
    checks = np.zeros(times.size, dtype=bool)
    next_check = start + check_period
    k = 0
    while True:
        later = np.flatnonzero(times[k:] >= next_check - 1e-9)
        if not later.size:
            break
        k += int(later[0])
        checks[k] = True
        next_check += check_period
        k += 1
    return Clock(times, checks)


class Stepper(Protocol):
    """Flies control periods from the plant's and the controller's current state."""

    def advance(self, times: np.ndarray, samples: ReferenceSamples
                ) -> tuple[np.ndarray, np.ndarray]:
        """Fly the periods starting at ``times`` [s] with the reference ``samples``; the
        paper state at each period's start (M', nx) and the disturbance force [N, world]
        (M', 3). M' < M when a period's start state left the envelope (the last row,
        flown no further); the plant and controller then hold no meaningful state."""


class PythonStepper:
    """`TrackingController.command` and `Plant.step` period by period (the reference)."""

    def __init__(self, plant: Plant, controller: TrackingController,
                 disturbances: Disturbances, envelope: Envelope, config: RuntimeConfig):
        self.plant, self.controller = plant, controller
        self.disturbances, self.envelope = disturbances, envelope
        self.period = config.controller.period
        self.substeps = max(1, round(config.controller.period / config.plant.step))

    def advance(self, times: np.ndarray, samples: ReferenceSamples
                ) -> tuple[np.ndarray, np.ndarray]:
        plant, disturbances, n = self.plant, self.disturbances, self.plant.vehicle.n_rotors
        states, forces = [], []
        for j, t in enumerate(times):
            x = plant.paper_state()
            states.append(x)
            if j and self.envelope.violation(x) is not None:
                forces.append(np.zeros(3))
                break
            command = self.controller.command(x, samples.states[j], samples.inputs[j],
                                              self.period, samples.force[j])
            plant.efficiency = disturbances.efficiency(t, n)
            for impulse in disturbances.impulses_in(t, t + self.period):
                plant.apply_impulse(np.array(impulse.impulse), np.array(impulse.angular))
            force, torque = disturbances.wrench(t, x[6:9])
            forces.append(force)
            plant.step(command, force if force.any() else None,
                       torque if torque.any() else None, steps=self.substeps)
        return np.array(states), np.array(forces)


class CompiledStepper:
    """The compiled `FlightStep` over all the periods, then the plant's and the
    controller's state taken from its result."""

    def __init__(self, step: FlightStep, plant: Plant, controller: TrackingController,
                 disturbances: Disturbances, config: RuntimeConfig):
        self.step, self.plant, self.controller = step, plant, controller
        self.disturbances = disturbances
        self.period = config.controller.period
        self.params = parameters(config.controller, config.plant, config.controller.period,
                                 config.plant.step)

    def advance(self, times: np.ndarray, samples: ReferenceSamples
                ) -> tuple[np.ndarray, np.ndarray]:
        n = self.plant.vehicle.n_rotors
        d = period_disturbances(self.disturbances, times, self.period, n)
        inputs = np.hstack([samples.states, samples.inputs, samples.force, d.efficiency,
                            d.gust_force, d.gust_torque, d.wind_push, d.wind_drag[:, None],
                            d.impulse, d.angular_impulse])
        after, states = self.step.advance(carried_state(self.plant.state, self.controller),
                                          inputs, self.params)
        self.plant.state = restore_state(after[-1], self.controller)
        return states, d.force(states[:, 6:9])


@dataclass(frozen=True)
class FlightParts:
    """Everything one flight uses, built by `simulate.simulate`."""

    mission: CompiledMission
    vehicle: Vehicle
    config: RuntimeConfig
    disturbances: Disturbances
    envelope: Envelope
    critical: FacedCriticalSet
    monitor: Monitor
    problem: RecoveryProblem | None
    plant: Plant
    controller: TrackingController
    predictor: Plant | FlightStep
    reference: Reference
    nominal_frames: dict[str, FramePose]
    watch: WorkerTrigger
    mission_replanner: MissionReplanner | None
    plan_trajectory: pd.DataFrame
    stepper: Stepper
    replan: bool
    track: Track  # what a mission re-plan reads of the flight and switches


@dataclass(frozen=True)
class FlightRecord:
    """What the loop produced: one row per control period flown (``rows``, `flight_rows`)
    and which of them flight.parquet records (``recorded``, every ``record_step``), the
    events, checks, recoveries and adopted mission re-plans (by event index), how it ended,
    the wall time [s] of the loop alone (``simulation_time``) and the control periods
    flown (``periods``)."""

    rows: np.ndarray
    recorded: np.ndarray
    events: list[Event]
    checks: list[Check]
    recoveries: dict[int, Trajectory]
    mission_plans: dict[int, pd.DataFrame]
    outcome: Outcome
    simulation_time: float
    periods: int


@dataclass(frozen=True)
class PendingReplan:
    """An adopted mission re-plan not yet in force: its ``table``, the ``change`` it was
    made for (every frame's observed pose), the poses it ends in (``poses``), its
    adoption time ``t_adopt`` [s] (the reference switches to it there) and the index of
    its event (-1: none recorded)."""

    table: pd.DataFrame
    change: PoseChange
    poses: dict[str, FramePose]
    t_adopt: float
    event: int = -1


@dataclass
class Progress:
    """The flight so far, as the loop updates it: the last safe position [m] (the
    fallback's hold), whether it holds it, the plan in force (a table), the adopted
    re-plans not yet in force (in adoption order), the time [s] the mission re-planner is
    free again, the events, checks, recoveries, adopted re-plans, the blocks of rows (one
    per period) and which rows flight.parquet records."""

    last_safe: np.ndarray
    active_plan: pd.DataFrame
    in_fallback: bool = False
    pending: list[PendingReplan] = field(default_factory=list)
    solver_free: float = -math.inf
    events: list[Event] = field(default_factory=list)
    checks: list[Check] = field(default_factory=list)
    recoveries: dict[int, Trajectory] = field(default_factory=dict)
    mission_plans: dict[int, pd.DataFrame] = field(default_factory=dict)
    blocks: list[np.ndarray] = field(default_factory=list)
    recorded: list[np.ndarray] = field(default_factory=list)


def fly(parts: FlightParts) -> FlightRecord:
    """Flies the flight of ``parts`` (see the module docstring)."""
    p, config = parts, parts.config
    nominal = p.reference.nominal
    period = config.controller.period
    # the period starting at end + tail is flown too: the flight's last row is the plan's
    # end plus the tail (with no tail, the plan's last sample)
    clock = flight_clock(nominal.start, nominal.end + config.simulation.tail + 0.5 * period,
                         config.plant.step, max(1, round(period / config.plant.step)),
                         config.monitor.T_e)
    check_ticks = np.flatnonzero(clock.checks)
    started = time.perf_counter()
    progress = Progress(nominal.states[0, 0:3].copy(), p.plan_trajectory)
    outcome = Outcome()
    k, count = 0, clock.times.size
    while k < count:
        t = float(clock.times[k])
        x = p.plant.paper_state()
        why = p.envelope.violation(x)
        if why is not None:
            outcome = Outcome("diverged", why, round(t, 9))
            break
        if clock.checks[k]:
            _check(p, progress, t, x)
        later = check_ticks[check_ticks > k]
        end = int(later[0]) if later.size else count
        k, diverged = _fly_window(p, progress, clock.times, k, end)
        if diverged is not None:
            outcome = diverged
            break
    last = outcome.diverged_at if outcome.status == "diverged" else float(clock.times[-1])
    _unflown_adoptions(progress, last)
    rows = np.vstack(progress.blocks) if progress.blocks else np.zeros((0, 0))
    recorded = (np.concatenate(progress.recorded) if progress.recorded
                else np.zeros(0, dtype=bool))
    return FlightRecord(rows, recorded, progress.events, progress.checks, progress.recoveries,
                        progress.mission_plans, outcome, time.perf_counter() - started, k)


def _check(p: FlightParts, progress: Progress, t: float, x: np.ndarray) -> None:
    """The monitor's check at t [s] from the measured paper state x: a recovery (or a
    fallback, or a resume) on a trigger, a mission re-plan when the worker moved."""
    reference, config, n = p.reference, p.config, p.vehicle.n_rotors
    _adopt_due(p, progress, t)
    frames = p.disturbances.frame_poses(t, p.nominal_frames)
    x_ref = reference.sample(t)[0]
    ahead = reference.sample_many(t + p.monitor.prediction_offsets()).states[:, 0:3]
    predicted = p.monitor.predicted_position(x[0:3], x[6:9], x_ref[0:3], x_ref[6:9], ahead)
    check = p.monitor.check(t, x[0:3], x_ref[0:3], frames, predicted, euler=x[3:6])
    progress.checks.append(check)
    events = progress.events
    if not check.triggered:
        progress.last_safe = x[0:3].copy()
    if (check.triggered or progress.in_fallback) and p.problem is not None:
        event = replan_recovery(len(events), t, x, check, p.plant, p.controller, p.predictor,
                                reference, reference.nominal, p.problem, p.critical, frames,
                                config, p.vehicle, progress.last_safe, progress.in_fallback)
        events.append(event)
        progress.in_fallback = event.fallback
        if not event.fallback:
            progress.recoveries[event.index] = reference.segments[-1].trajectory
    elif check.triggered:
        events.append(unplanned_event(len(events), t, check))
    observed = p.watch.observe(frames)
    change = p.watch.change(observed)
    if change is None:
        p.watch.seen(observed, t)
        return
    flown = Flown(list(np.vstack(progress.blocks)) if progress.blocks else [], n,
                  reference.nominal.start)
    grid = reference.nominal.start + p.mission.step * np.arange(p.mission.steps + 1)
    # a request queues behind an earlier solve; when it starts, the latest adopted re-plan
    # is known and is the plan the reference will follow: its warm start
    latest = progress.pending[-1] if progress.pending else None
    warm = ((progress.active_plan, dict(p.watch.planned)) if latest is None
            else (latest.table, latest.poses))
    event, adopted, progress.solver_free = replan_mission(
        len(events), t, change, p.watch.timed_poses(grid, t, change.observed), check, flown,
        p.track, reference, p.mission, p.mission_replanner if p.replan else None,
        warm, config, progress.solver_free)
    p.watch.requested_for(change, t)
    events.append(event)
    if adopted is not None:
        progress.mission_plans[event.index] = adopted
        progress.pending.append(PendingReplan(adopted, change, {**warm[1], **change.observed},
                                              event.t_start, event.index))
        _adopt_due(p, progress, t)  # in force at once only with t_c = 0


def _unflown_adoptions(progress: Progress, end: float) -> None:
    """The re-plans adopted for a time after the flight's ``end`` [s] (it diverged first)
    were never flown: their events say so and they are no mission plan of the flight."""
    for pending in progress.pending:
        if pending.t_adopt <= end + 1e-9 or pending.event < 0:
            continue
        event = progress.events[pending.event]
        event.status, event.success = "not flown", False
        event.fallback_reason = (f"adopted from t = {pending.t_adopt:.2f} s, but the flight "
                                 f"ended at t = {end:.2f} s")
        progress.mission_plans.pop(pending.event, None)


def _adopt_due(p: FlightParts, progress: Progress, t: float) -> None:
    """Puts in force the pending re-plans adopted at or before t [s]: the trigger compares
    with their poses from now on, and a fallback hold ends with the adoption (the switch
    cut it) unless a later fallback still holds."""
    while progress.pending and progress.pending[0].t_adopt <= t + 1e-9:
        adopted = progress.pending.pop(0)
        p.watch.adopted(adopted.change)
        progress.active_plan = adopted.table
        segment = p.reference.active(t)
        progress.in_fallback = segment is not None and segment.kind == "fallback"


def _fly_window(p: FlightParts, progress: Progress, clock: np.ndarray, k: int, end: int
                ) -> tuple[int, Outcome | None]:
    """Flies the periods k .. end - 1 (starting at ``clock`` [s]) and keeps their rows,
    marking those on the ``record_step`` grid; the next period, and the outcome when one of
    them left the envelope (the flight stops before it)."""
    config, reference = p.config, p.reference
    record_every = max(1, round(config.simulation.record_step / config.controller.period))
    times = clock[k:end]
    samples = reference.sample_many(times)
    states, forces = p.stepper.advance(times, samples)
    violation = first_violation(p.envelope, states[1:])
    flown = len(states) if violation is None else violation[0] + 1
    progress.blocks.append(flight_rows(times[:flown], states[:flown], samples.head(flown),
                                       forces[:flown], reference, p.critical,
                                       p.disturbances, p.nominal_frames, p.mission))
    progress.recorded.append(np.arange(k, k + flown) % record_every == 0)
    if violation is None:
        return end, None
    return k + flown, Outcome("diverged", violation[1], round(float(times[flown]), 9))
