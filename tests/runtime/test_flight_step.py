"""The compiled flight step flies the same flight as the Python plant and controller: one
control period to rounding, a short disturbed flight with a recovery to 1e-6 m with the
same events (the shipped disturbance files over whole flights: slow), the same divergence;
the per-period inputs and the clock are the per-period code's numbers."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlmission.compiler.vehicles.multirotor import hover_forces
from stlmission.runtime.config import RuntimeConfigError, load_runtime_config
from stlmission.runtime.controller import TrackingController
from stlmission.runtime.disturbances import (
    Disturbances,
    Gust,
    Impulse,
    RotorLoss,
    Wind,
    load_disturbances,
)
from stlmission.runtime.flight_inputs import period_disturbances
from stlmission.runtime.flight_loop import flight_clock
from stlmission.runtime.flight_step import FlightStep, Layout, control_period, parameters
from stlmission.runtime.mission_replanner import MissionReplan, MissionReplanner
from stlmission.runtime.plant import Plant, from_paper_state
from stlmission.runtime.reference import Reference, Segment, Trajectory
from stlmission.runtime.replanner import RecoveryProblem, RecoveryResult
from stlmission.runtime.simulate import (
    recovery_problem,
    simulate,
    summary_json,
)
from tests.support.paths import SPECS

DISTURBANCE_FILES = sorted((SPECS / "disturbances").glob("*.toml"))
REPLAN_SECONDS = 0.5  # [s] charged for each mission re-plan (`FixedReplanTime`)


@pytest.fixture(scope="module")
def python_config(config):
    return config.replace(plant={"backend": "python"})


class OnTime:
    """The real recovery problem, its solves counted as within t_c: whether a solve
    overran is the machine's load, not the backend's (the flights compared must take the
    same decisions)."""

    def __init__(self, problem: RecoveryProblem, t_c: float):
        self.problem, self.t_c = problem, t_c

    def forget(self) -> None:
        self.problem.forget()

    def solve(self, *args, **kwargs) -> RecoveryResult:
        result = self.problem.solve(*args, **kwargs)
        result.solve_time = min(result.solve_time, 0.5 * self.t_c)
        return result


class FixedReplanTime:
    """A `MissionReplanner` whose re-plans are charged ``seconds`` of wall clock and CPU:
    on the measured clocks a worker's re-plan is adopted at a period that depends on the
    machine's load, so two flights of one worker move need not adopt it at the same one."""

    def __init__(self, replanner: MissionReplanner, seconds: float) -> None:
        self.replanner, self.seconds = replanner, seconds

    def solve(self, *args, **kwargs) -> MissionReplan:
        return dataclasses.replace(self.replanner.solve(*args, **kwargs),
                                   solve_time=self.seconds, cpu_time=self.seconds)


def _both(mission, plan, disturbances, config, python_config, **options):
    """The flight on the compiled and on the Python backend, with the same time charged
    for each recovery and each mission re-plan."""
    replanner = OnTime(recovery_problem(mission.compiled, config), config.replanner.t_c)
    mission_replanner = FixedReplanTime(MissionReplanner(mission.compiled, config.worker),
                                        REPLAN_SECONDS)
    return tuple(simulate(mission.compiled, plan, disturbances, 0, c, replanner=replanner,
                          mission_replanner=mission_replanner, **options)
                 for c in (config, python_config))


def _same_flight(new, old) -> None:
    """Positions within 1e-6 m at every recorded sample, the same segments, the same
    events (time, reason, outcome, recovery window) and the same outcome."""
    assert len(new.table) == len(old.table)
    assert np.array_equal(new.table["t"], old.table["t"])
    positions = ["p_x", "p_y", "p_z"]
    assert np.abs(new.table[positions].to_numpy() - old.table[positions].to_numpy()).max() < 1e-6
    assert list(new.table["segment"]) == list(old.table["segment"])
    keys = ["index", "time", "reason", "kind", "status", "fallback", "t_start", "t_reconnect"]
    assert new.events_table()[keys].equals(old.events_table()[keys])
    for key in ("status", "reason", "triggers", "recoveries", "fallbacks", "collisions",
                "mission_replans_adopted"):
        assert new.summary[key] == old.summary[key]


def test_one_control_period_is_the_python_controller_and_plant(mission, config):
    """From a tilted, spinning, moving state, with a rotor loss, a gust, wind drag and an
    impulse: 20 periods of the step equal `TrackingController.command` + `Plant.step`."""
    vehicle = mission.compiled.vehicle
    n = vehicle.n_rotors
    rng = np.random.default_rng(7)
    x0 = np.concatenate([[0.5, -0.2, 1.0], [0.2, -0.1, 0.7], [0.4, 0.1, -0.3],
                         [0.5, -0.3, 0.2], hover_forces(vehicle) + 0.3])
    plant = Plant(vehicle, config.plant, from_paper_state(x0, n))
    controller = TrackingController(vehicle, config.controller, config.plant.rotor_time_constant)
    period = control_period(vehicle, round(config.controller.period / config.plant.step))
    p = parameters(config.controller, config.plant, config.controller.period, config.plant.step)
    s = np.concatenate([plant.state.q, plant.state.v, plant.state.xi, np.zeros(16)])
    efficiency = np.ones(n)
    efficiency[2] = 0.6
    for k in range(20):
        x_ref = x0 + 0.05 * rng.normal(size=x0.size)
        u_ref, assumed = rng.normal(size=n), rng.normal(size=3)
        gust, torque, push = 5 * rng.normal(size=3), 0.1 * rng.normal(size=3), rng.normal(size=3)
        kick = np.array([1.0, -0.5, 0.2]) if k == 3 else np.zeros(3)
        spin = np.array([0.01, 0.0, -0.02]) if k == 3 else np.zeros(3)
        w = np.concatenate([x_ref, u_ref, assumed, efficiency, gust, torque, push, [0.5],
                            kick, spin])
        s_next, x = (out.full().ravel() for out in period(s, w, p))
        measured = plant.paper_state()
        assert np.abs(x - measured).max() < 1e-12
        command = controller.command(measured, x_ref, u_ref, config.controller.period, assumed)
        plant.efficiency = efficiency
        plant.apply_impulse(kick, spin)
        plant.step(command, gust + push - 0.5 * measured[6:9], torque,
                   steps=round(config.controller.period / config.plant.step))
        s = s_next
        assert np.abs(s[0:3] - plant.state.q[0:3]).max() < 1e-12
        assert np.abs(s[7:13] - plant.state.v).max() < 1e-12
        assert np.abs(s[13:13 + n] - plant.state.xi).max() < 1e-12
        assert np.abs(s[13 + n:16 + n] - controller.integral).max() < 1e-15
        assert np.abs(s[16 + n:19 + n] - controller.force_estimate).max() < 1e-10


def test_without_a_compiler_the_same_function_runs_in_the_virtual_machine(
        monkeypatch, mission, config):
    vehicle = mission.compiled.vehicle
    layout = Layout(vehicle.n_rotors)
    compiled = FlightStep(vehicle, 5)
    monkeypatch.setenv("STLMISSION_NO_COMPILE", "1")
    interpreted = FlightStep(vehicle, 5)
    assert compiled.compiled and not interpreted.compiled
    state = from_paper_state(np.r_[0.0, 0.0, 1.0, np.zeros(9), hover_forces(vehicle)],
                             vehicle.n_rotors)
    carried = np.concatenate([state.q, state.v, state.xi, np.zeros(16)])
    inputs = np.zeros((70, layout.inputs))  # more than one chunk: the padded tail too
    inputs[:, :layout.nx] = np.r_[0.2, 0.0, 1.0, np.zeros(9), hover_forces(vehicle)]
    efficiency = layout.nx + vehicle.n_rotors + 3
    inputs[:, efficiency:efficiency + vehicle.n_rotors] = 1.0
    p = parameters(config.controller, config.plant, config.controller.period,
                   config.plant.step)
    a, b = compiled.advance(carried, inputs, p), interpreted.advance(carried, inputs, p)
    assert a[0].shape == (70, layout.carried) and a[1].shape == (70, layout.nx)
    assert np.abs(a[0] - b[0]).max() < 1e-12 and np.abs(a[1] - b[1]).max() < 1e-12
    assert a[1][-1, 0] > 0.01  # it flew toward the reference 0.2 m ahead


def test_a_short_gusty_flight_is_the_same_flight(mission, reference, config, python_config):
    """3 s of the handover reference with the shipped gust toward the obstacle (a
    recovery at 0.5 s), a wind, a kick and a weakening rotor: both backends fly it alike."""
    short = reference[reference["t"] <= 3.0].reset_index(drop=True)
    disturbances = load_disturbances(SPECS / "disturbances" / "gust_toward_obstacle.toml") + \
        Disturbances(winds=[Wind((1.0, 0.5, 0.0), 0.5, (0.5, 0.0, 0.0), 0.3, 0.1, 1.2)],
                     impulses=[Impulse((0.5, -0.5, 0.0), 1.7, (0.0, 0.0, 0.01))],
                     rotor_losses=[RotorLoss(2, 0.8, 2.0, 0.3)],
                     gusts=[Gust((0.0, 3.0, 0.0), 2.2, 0.5, (0.0, 0.0, 0.05), "smooth")])
    new, old = _both(mission, short, disturbances, config.replace(simulation={"tail": 0.2}),
                     python_config.replace(simulation={"tail": 0.2}))
    assert [e.reason for e in new.events][:1] == ["predicted"]
    assert new.summary["recoveries"] >= 1
    _same_flight(new, old)
    assert new.summary["simulation_time_s"] == new.simulation_time > 0.0
    assert new.summary["real_time_factor"] == pytest.approx(
        len(new.table) * config.simulation.record_step / new.simulation_time, rel=0.01)
    assert json.loads(summary_json(new.summary))["simulation_time_s"] > 0.0


def test_a_diverging_flight_diverges_at_the_same_period(mission, reference, config,
                                                         python_config):
    weight = mission.compiled.vehicle.mass * mission.compiled.vehicle.gravity
    gust = Disturbances(gusts=[Gust((0.0, 0.0, 9.0 * weight), 1.0, 5.0)], sources=["test"])
    new, old = _both(mission, reference, gust, config, python_config, replan=False)
    assert new.summary["status"] == "diverged"
    assert new.summary["diverged_at"] == old.summary["diverged_at"]
    assert new.summary["reason"] == old.summary["reason"]
    _same_flight(new, old)


@pytest.mark.slow  # whole flights, the Python backend at a few times real time
@pytest.mark.parametrize("path", DISTURBANCE_FILES, ids=lambda p: p.stem)
def test_every_shipped_disturbance_file_flies_the_same_flight(mission, config,
                                                               python_config, path):
    plan = mission.plan().trajectory
    disturbances = load_disturbances(path)
    new, old = _both(mission, plan, disturbances, config, python_config)
    _same_flight(new, old)
    if disturbances.workers:  # the re-plan for the worker's move is part of both flights
        assert new.summary["mission_replans_adopted"] >= 1


def test_the_clock_is_the_plants_clock(mission, config):
    """The periods' start times are a `Plant`'s clock after each period's steps, and a
    check falls on every T_e = 100 periods."""
    plant = Plant(mission.compiled.vehicle, config.plant)
    plant.time = 0.3
    times = []
    while plant.time < 2.3 - 1e-9:
        times.append(plant.time)
        plant.step(np.zeros(6), steps=5)
    clock = flight_clock(0.3, 2.3, 0.001, 5, 0.5)
    assert np.array_equal(clock.times, np.array(times))
    assert list(np.flatnonzero(clock.checks)) == [100, 200, 300]


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-1.0, 5.0), min_size=1, max_size=30))
def test_reference_samples_are_the_per_time_samples(times):
    rng = np.random.default_rng(len(times))
    knots = np.array([0.0, 0.5, 1.0, 2.0, 3.0])
    nominal = Trajectory(knots, rng.normal(size=(5, 18)), rng.normal(size=(5, 6)))
    reference = Reference(nominal)
    recovery = Trajectory(knots[1:4] + 0.25, rng.normal(size=(3, 18)), rng.normal(size=(3, 6)))
    reference.add(Segment(0.75, 2.25, recovery, "recovery", 0, np.array([1.0, 2.0, 3.0])))
    reference.add(Segment(2.0, math.inf, Trajectory(np.array([2.0]), rng.normal(size=(1, 18)),
                                                    np.zeros((1, 6))), "fallback", 1))
    t = np.array([*times, 0.0, 0.5, 3.0, 0.75, 2.0, 2.25])
    samples = reference.sample_many(t)
    for i, ti in enumerate(t):
        x, u, kind = reference.sample(float(ti))
        assert np.array_equal(samples.states[i], x) and np.array_equal(samples.inputs[i], u)
        assert ("nominal", "recovery", "fallback")[samples.kind[i]] == kind
        assert np.array_equal(samples.force[i], reference.assumed_force(float(ti)))


@settings(max_examples=30, deadline=None)
@given(st.floats(0.0, 3.0), st.floats(0.05, 2.0), st.floats(0.0, 1.0), st.booleans())
def test_period_disturbances_are_the_per_period_disturbances(start, duration, ramp, smooth):
    disturbances = Disturbances(
        gusts=[Gust((3.0, -2.0, 1.0), start, duration, (0.1, 0.0, -0.1),
                    "smooth" if smooth else "step")],
        winds=[Wind((2.0, 1.0, 0.0), 0.4, (1.0, 0.0, 0.5), 0.7, 0.3, start, duration)],
        rotor_losses=[RotorLoss(3, 0.7, start, ramp)],
        impulses=[Impulse((1.0, 2.0, 0.0), start + 0.0126, (0.0, 0.01, 0.0))])
    times = 0.005 * np.arange(800)
    d = period_disturbances(disturbances, times, 0.005, 6)
    velocity = np.column_stack([np.sin(times), np.cos(times), 0.1 * times])
    forces = d.force(velocity)
    for k, t in enumerate(times):
        force, torque = disturbances.wrench(float(t), velocity[k])
        assert np.abs(forces[k] - force).max() < 1e-12
        assert np.abs(d.gust_torque[k] - torque).max() < 1e-15
        assert np.array_equal(d.efficiency[k], disturbances.efficiency(float(t), 6))
        kicks = disturbances.impulses_in(float(t), float(t) + 0.005)
        assert np.array_equal(d.impulse[k], sum((np.array(i.impulse) for i in kicks),
                                                np.zeros(3)))
    assert np.count_nonzero(d.impulse.any(axis=1)) == 1


def test_an_unknown_backend_is_refused():
    with pytest.raises(RuntimeConfigError,
                       match=r"plant.backend=fast: expected one of \['compiled', 'python'\], "
                             r"got 'fast'"):
        load_runtime_config(overrides={"plant.backend": "fast"})
