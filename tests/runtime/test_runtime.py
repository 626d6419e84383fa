"""Closed-loop runtime: plant physics, tracking, monitor, disturbances, replanner, fallback."""

from __future__ import annotations

import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from stlmission.compiler.vehicles.dynamics import hover_state
from stlmission.compiler.vehicles.multirotor import load_vehicle
from stlmission.runtime.config import RuntimeConfigError, load_runtime_config
from stlmission.runtime.controller import TrackingController, tilted_attitude
from stlmission.runtime.disturbance_families import random_gusts, random_worker
from stlmission.runtime.disturbances import (
    DisturbanceError,
    Disturbances,
    Gust,
    load_disturbances,
)
from stlmission.runtime.monitor import CriticalSet
from stlmission.runtime.plant import Plant, from_paper_state, rotation_from_euler
from stlmission.runtime.reference import Trajectory
from stlmission.runtime.replanner import RecoveryProblem
from stlmission.runtime.simulate import recovery_problem, simulate
from tests.support.paths import ROOT

SPECS = ROOT / "specs"


@pytest.fixture(scope="module")
def vehicle(mission):
    return load_vehicle(mission.vehicle_path)


def test_free_fall_follows_gravity(vehicle, config):
    plant = Plant(vehicle, config.plant, from_paper_state(hover_state(vehicle, np.zeros(3)), 6))
    plant.state.xi[:] = 0.0
    plant.step(np.zeros(6), steps=1000)  # commands clip to force_min: subtract that thrust
    x = plant.paper_state()
    assert x[8] < 0
    # with rotors at force_min the net acceleration is -g + 6 force_min cos20 / m
    a = -vehicle.gravity + 6 * vehicle.force_min * np.cos(np.radians(20)) / vehicle.mass
    # first-order lag from 0 to force_min: small correction only
    assert x[8] == pytest.approx(a * 1.0, rel=0.02)
    assert x[2] == pytest.approx(0.5 * a, rel=0.03)
    assert np.allclose(x[3:6], 0.0, atol=1e-9)


def test_hover_stays_put(vehicle, config):
    x0 = hover_state(vehicle, np.array([0.0, 0.0, 1.0]), 0.3)
    plant = Plant(vehicle, config.plant, from_paper_state(x0, 6))
    plant.step(x0[12:], steps=2000)
    assert np.allclose(plant.paper_state()[:12], x0[:12], atol=1e-9)


def test_rotor_lag_and_saturation(vehicle, config):
    plant = Plant(vehicle, config.plant, from_paper_state(hover_state(vehicle, np.zeros(3)), 6))
    plant.step(np.full(6, 100.0), steps=round(config.plant.rotor_time_constant / 0.001))
    xi = plant.state.xi
    hover = hover_state(vehicle, np.zeros(3))[12]
    expected = vehicle.force_max + (hover - vehicle.force_max) * np.exp(-1)
    assert np.allclose(xi, expected, rtol=1e-3)


def test_force_observer_estimates_a_steady_gust_and_holds_position(vehicle, config):
    # hovering at a point under a constant 15 N side force: the observer's estimate
    # converges to it (first order, 1 / observer_gain = 50 ms) and the hold error stays small
    x0 = hover_state(vehicle, np.array([0.0, 0.0, 1.0]))
    plant = Plant(vehicle, config.plant, from_paper_state(x0, 6))
    controller = TrackingController(vehicle, config.controller,
                                    config.plant.rotor_time_constant)
    gust = np.array([0.0, 15.0, 0.0])
    period = config.controller.period
    worst = 0.0
    for _ in range(round(3.0 / period)):
        x = plant.paper_state()
        worst = max(worst, float(np.linalg.norm(x[0:3] - x0[0:3])))
        command = controller.command(x, x0, np.zeros(6), period)
        plant.step(command, gust, steps=round(period / config.plant.step))
    assert controller.force_estimate == pytest.approx(gust, abs=0.05)  # N
    assert np.linalg.norm(plant.paper_state()[0:3] - x0[0:3]) < 0.02  # m, after 3 s
    assert worst < 0.25  # m, the transient while the vehicle tilts (about 0.6 rad)


def test_tilted_attitude_turns_the_reference_force_onto_the_command():
    # a reference leaning 0.8 rad into a gust; the command asks for the weight only (the
    # gust is gone): the target attitude gives the command's direction with the same
    # body-frame force, i.e. it comes back level, instead of over-correcting
    R_ref = rotation_from_euler(np.array([0.8, 0.0, 0.4]))
    body_force = np.array([0.0, 0.0, 30.0])
    command = np.array([0.0, 0.0, 22.0])
    R = tilted_attitude(R_ref, R_ref @ body_force, command)
    direction = R @ body_force
    assert direction / np.linalg.norm(direction) == pytest.approx(command / 22.0, abs=1e-9)
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert tilted_attitude(R_ref, R_ref @ body_force, R_ref @ body_force) == pytest.approx(R_ref)


def test_force_observer_rejects_gusts_better_than_feedback_alone(mission, reference):
    gust = Disturbances(gusts=[Gust((0.0, 15.0, 0.0), 2.0, 1.5)])
    off = load_runtime_config(overrides={"controller.observer_gain": "0"})
    flights = [simulate(mission.compiled, reference, gust, 0, c, replan=False)
               for c in (off, load_runtime_config())]
    errors = [f.summary["tracking_error_max"] for f in flights]
    assert errors[1] < 0.5 * errors[0]


def test_rho_hat_is_exact_critical_robustness(mission, reference):
    critical = CriticalSet.from_mission(mission.compiled)
    frames = mission.frame_poses()
    rng = np.random.default_rng(0)
    for _ in range(30):
        p = rng.uniform([-3.8, -3, -0.2], [3.8, 3, 2.7])
        row = reference.iloc[:1].copy()
        row[["p_x", "p_y", "p_z"]] = p
        exact = mission.robustness(row, formula=mission.critical)
        assert critical.margin(p, frames) == pytest.approx(exact, abs=1e-12)


def test_no_disturbance_no_trigger_and_close_tracking(mission, reference, config):
    flight = simulate(mission.compiled, reference, None, 0, config)
    assert flight.events == []
    assert flight.summary["tracking_error_max"] < 0.02  # m
    assert flight.summary["collisions"] == 0


@pytest.mark.parametrize(("lookahead", "reason"), [("0", "robustness"), (None, "predicted")])
def test_gust_toward_obstacle_triggers_on_rho_and_recovers(mission, reference, lookahead,
                                                           reason):
    # lookahead 0: the paper's trigger on the measured margin; default: the predicted margin
    # solves judged on CPU time: whether they fit t_c must not depend on the machine's load
    overrides = {"replanner.budget_clock": '"cpu"'}
    config = load_runtime_config(
        overrides=overrides | ({"monitor.lookahead": lookahead} if lookahead else {}))
    gust = load_disturbances(SPECS / "disturbances" / "gust_toward_obstacle.toml")
    flight = simulate(mission.compiled, reference, gust, 0, config)
    first = flight.events[0]
    assert reason in first.reason
    assert first.deviation < config.monitor.zeta
    assert not first.fallback and first.success
    kappa = config.monitor.kappa_crit
    # the replanned segment keeps the margin: at every step when it starts safe, else (the
    # gust's push already took the predicted start below kappa) from the end of its ramp
    if first.rho_hat_predicted >= kappa:
        assert first.rho_hat_after >= kappa - 1e-6
    segment = flight.recoveries[first.index]
    later = segment.times >= first.t_start + config.replanner.margin_ramp_time - 1e-9
    critical = CriticalSet.from_mission(mission.compiled)
    frames = mission.frame_poses()
    assert critical.margins_along(segment.states[later, 0:3], frames).min() >= kappa - 1e-6
    assert flight.summary["min_rho_hat_recovered"] >= kappa  # and so does the flight
    assert flight.summary["collisions"] == 0
    # the last recovery reconnects (an earlier one may be superseded by it)
    assert flight.events[-1].reconnection_error < 0.2


def test_recovery_planned_in_a_gust_reconnects_after_the_gust_ends(mission, reference):
    # the recovery leans into the 28 N estimate of its trigger (t = 1.0 s) but the gust
    # ends at 1.2 s, before the recovery starts (1.4 s): the controller must remove the
    # segment's own lean (it cancels estimate - assumed force) and still reconnect
    config = load_runtime_config(overrides={"monitor.lookahead": "0",
                                            "replanner.budget_clock": '"cpu"'})
    gust = Disturbances(gusts=[Gust((28.0, 0.0, 0.0), 0.2, 1.0)])
    flight = simulate(mission.compiled, reference, gust, 0, config)
    first = flight.events[0]
    assert not first.fallback and first.t_start > 1.2
    assert np.linalg.norm(flight.recoveries[first.index].states[0, 3:5]) > 0.5  # leaning
    assert first.reconnection_error < 0.15  # m (0.45 m with the old tilt law)
    assert flight.summary["collisions"] == 0


def test_the_predicted_margin_triggers_before_the_measured_one(mission, reference):
    gust = load_disturbances(SPECS / "disturbances" / "gust_toward_obstacle.toml")
    paper = simulate(mission.compiled, reference, gust, 0,
                     load_runtime_config(overrides={"monitor.lookahead": "0"}))
    ours = simulate(mission.compiled, reference, gust, 0, load_runtime_config())
    assert ours.events[0].time < paper.events[0].time
    assert ours.events[0].rho_hat_before > paper.events[0].rho_hat_before


def test_fallback_when_budget_is_tiny(mission, reference):
    config = load_runtime_config(overrides={"replanner.t_c": "1e-4"})
    gust = load_disturbances(SPECS / "disturbances" / "gust_toward_obstacle.toml")
    flight = simulate(mission.compiled, reference, gust, 0, config)
    assert flight.events and all(e.fallback for e in flight.events)
    assert flight.events[0].fallback_reason.startswith("solve took ")
    assert flight.events[0].fallback_reason.endswith(" ms > t_c = 0 ms")
    assert (flight.table["segment"] == "fallback").any()
    # the monitor triggered; the later events are the hold's re-tries, not triggers
    reasons = [e.reason for e in flight.events]
    assert reasons[0] != "resume" and set(reasons[1:]) == {"resume"} and len(reasons) > 2
    summary = flight.summary
    assert (summary["triggers"], summary["resumes"], summary["fallbacks"]) == (
        1, len(reasons) - 1, len(reasons))
    # holding the last safe point keeps the vehicle out of the critical regions afterwards
    after = flight.table[flight.table["t"] > flight.events[0].t_start + 2.0]
    assert after["rho_hat"].min() > 0.0


def test_disturbance_file_errors(tmp_path, vehicle):
    bad = tmp_path / "bad.toml"
    bad.write_text("[[gust]]\nforce = [1, 2]\nstart = 1\nduration = 1\n")
    with pytest.raises(DisturbanceError,
                       match=r"bad.toml: gust\[0\].force: expected 3 finite numbers"):
        load_disturbances(bad)
    bad.write_text("[[gust]]\nforce = [1, 2, 3]\nstart = 1\nduraton = 1\n")
    with pytest.raises(DisturbanceError, match="did you mean 'duration'"):
        load_disturbances(bad)
    bad.write_text("[[gusts]]\nforce = [1, 2, 3]\n")
    with pytest.raises(DisturbanceError, match="unknown disturbance kind"):
        load_disturbances(bad)
    bad.write_text("[[rotor_loss]]\nrotor = 2\nefficiency = 1.5\nstart = 1\n")
    with pytest.raises(DisturbanceError, match="between 0 and 1"):
        load_disturbances(bad)
    with pytest.raises(DisturbanceError, match="cannot read"):
        load_disturbances(tmp_path / "missing.toml")
    bad.write_text("[[worker]]\nframe = \"boss\"\nstart = 1\noffset = [0, 1, 0]\n")
    with pytest.raises(DisturbanceError, match="no frame 'boss'"):
        load_disturbances(bad).check_against(["operator"], vehicle)


def test_shipped_disturbances_load():
    for name in ("gust_toward_obstacle", "rotor_loss", "worker_steps_aside"):
        assert not load_disturbances(SPECS / "disturbances" / f"{name}.toml").is_empty()


def test_random_families_are_seeded():
    assert random_gusts(3, 2).gusts == random_gusts(3, 2).gusts
    assert random_gusts(3, 2).gusts != random_gusts(4, 2).gusts
    assert random_worker(1).workers == random_worker(1).workers


def test_worker_move_moves_regions(mission):
    critical = CriticalSet.from_mission(mission.compiled)
    moved = load_disturbances(SPECS / "disturbances" / "worker_steps_aside.toml")
    p = np.array([-0.5, 1.2, 1.0])  # 0.4 m beside the region behind the worker
    before = critical.margin(p, moved.frame_poses(0.0, mission.frame_poses()))
    after = critical.margin(p, moved.frame_poses(5.0, mission.frame_poses()))
    assert before > 0.3 and after < before


def test_runtime_config_errors():
    with pytest.raises(RuntimeConfigError, match="no such key"):
        load_runtime_config(overrides={"replanner.t_cc": "0.1"})
    with pytest.raises(RuntimeConfigError, match="must be shorter than"):
        load_runtime_config(overrides={"replanner.t_c": "0.6"})


def test_a_replaced_config_is_checked_as_a_file_is():
    # a what-if built in code must be one the CLI can run too
    with pytest.raises(RuntimeConfigError, match=r"replanner\.t_c: the budget t_c \(0\.6 s\) "
                       r"must be shorter than the event period T_e \(0\.5 s\)"):
        load_runtime_config().replace(replanner={"t_c": 0.6})
    with pytest.raises(RuntimeConfigError, match=r"plant\.step: 0\.01 s is longer than "
                       r"controller\.period \(0\.005 s\)"):
        load_runtime_config().replace(plant={"step": 0.01})


def test_a_mission_replans_budget_may_exceed_the_event_period():
    config = load_runtime_config(overrides={"worker.t_c": "3"})
    assert config.worker.t_c == 3.0 and config.monitor.T_e == 0.5
    assert config.replace(worker={"t_c": 2.0}).worker.t_c == 2.0
    with pytest.raises(RuntimeConfigError,
                       match=r"--runtime worker\.t_c=0: must be positive, got 0"):
        load_runtime_config(overrides={"worker.t_c": "0"})


def test_a_config_from_before_the_mission_replans_budget_takes_the_packaged_one(tmp_path):
    text = (SPECS / "runtime.toml").read_text()
    start = text.index("t_c = ", text.index("[worker]"))
    path = tmp_path / "runtime.toml"
    path.write_text(text[:start] + text[text.index("\n", start) + 1:])
    assert "t_c" not in tomllib.loads(path.read_text())["worker"]
    assert load_runtime_config(path).worker.t_c == load_runtime_config().worker.t_c == 0.4


def test_runtime_config_solvers():
    assert load_runtime_config().replanner.solver == "sqpmethod"
    fatrop = load_runtime_config(overrides={"replanner.solver": "fatrop"}).replanner
    assert fatrop.solver == "fatrop" and fatrop.fatrop["tol"] > 0
    with pytest.raises(RuntimeConfigError, match="expected one of"):
        load_runtime_config(overrides={"replanner.solver": "snopt"})


def test_solver_option_tables_are_optional(tmp_path):
    text = (SPECS / "runtime.toml").read_text()
    for table in ("sqpmethod", "hpipm", "fatrop", "ipopt"):
        start = text.index(f"[replanner.{table}]")
        text = text[:start] + text[text.index("\n[", start + 1) + 1:]
    path = tmp_path / "runtime.toml"
    path.write_text(text)
    replanner = load_runtime_config(path).replanner
    assert dict(replanner.hpipm) == {} and dict(replanner.ipopt) == {}


@pytest.mark.slow  # builds and compiles the recovery problem once per solver (~40 s each cold)
def test_recovery_solvers_agree(mission, reference, config, vehicle):
    """sqpmethod + HPIPM, fatrop and IPOPT solve the same recovery to the same optimum."""
    nominal = Trajectory.from_table(reference, vehicle.n_rotors)
    critical, frames = CriticalSet.from_mission(mission.compiled), mission.frame_poses()
    kappa = config.monitor.kappa_crit
    t0 = 5.0
    x0 = nominal.sample(t0)[0].copy()
    x0[1] += 0.3  # 0.3 m off the plan sideways, moving away from it
    x0[7] += 0.3
    assert critical.margin(x0[0:3], frames) > kappa  # a safe start: no slack needed
    solutions = {}
    for solver in ("sqpmethod", "fatrop", "ipopt"):
        settings = load_runtime_config(overrides={"replanner.solver": solver}).replanner
        result = RecoveryProblem(vehicle, critical, settings).solve(x0, t0, nominal, frames,
                                                                    kappa)
        assert result.success, (solver, result.status)
        assert result.slack == pytest.approx(0.0, abs=1e-6)
        states = result.trajectory.states
        assert np.allclose(states[0, :12], x0[:12])
        assert critical.margins_along(states[1:, 0:3], frames).min() >= kappa - 1e-6
        solutions[solver] = states
    for solver in ("fatrop", "ipopt"):
        assert np.abs(solutions[solver][:, 0:3] - solutions["sqpmethod"][:, 0:3]).max() < 0.01


def test_packaged_defaults_are_the_file_the_readme_names():
    """The defaults ship inside the package; specs/runtime.toml (the README's path) is
    the same file, so the two cannot drift apart."""
    from importlib.resources import files

    from stlmission.runtime.config import DEFAULT_CONFIG_PATH

    packaged = files("stlmission.runtime").joinpath("runtime.toml")
    assert packaged.is_file()
    assert Path(str(packaged)).resolve() == DEFAULT_CONFIG_PATH
    assert (SPECS / "runtime.toml").read_bytes() == packaged.read_bytes()
    assert load_runtime_config(SPECS / "runtime.toml").replanner == (
        load_runtime_config().replanner)


def test_random_tables_are_the_families():
    from stlmission.runtime.disturbance_families import FAMILIES, random_family

    assert set(load_runtime_config().random) == {f.ranges for f in FAMILIES.values()}
    assert random_family("gust", 3, 6).gusts == random_gusts(3).gusts
    with pytest.raises(ValueError, match="unknown disturbance family 'hail'"):
        random_family("hail", 0, 6)


def test_unknown_runtime_section_suggests_the_family_table(tmp_path):
    text = (SPECS / "runtime.toml").read_text().replace("[random_wind]", "[random_wnd]")
    path = tmp_path / "runtime.toml"
    path.write_text(text)
    with pytest.raises(RuntimeConfigError,
                       match=r"random_wnd: unknown section \(did you mean 'random_wind'\?\)"):
        load_runtime_config(path)


def test_no_compile_variable_disables_every_compiled_library(monkeypatch):
    from stlmission.compiler.vehicles.codegen import compile_enabled, compiled_library

    monkeypatch.delenv("STLMISSION_NO_COMPILE", raising=False)
    assert compile_enabled(True) and not compile_enabled(False)
    monkeypatch.setenv("STLMISSION_NO_COMPILE", "1")
    assert not compile_enabled(True)

    def never() -> list:
        raise AssertionError("a disabled library builds nothing")

    assert compiled_library("x", never, "key", "test", ()) is None


def test_replanner_honours_the_no_compile_variable(monkeypatch, mission, config, vehicle):
    monkeypatch.setenv("STLMISSION_NO_COMPILE", "1")
    assert config.replanner.compiled_dynamics
    problem = RecoveryProblem(vehicle, CriticalSet.from_mission(mission.compiled),
                              config.replanner)
    assert not problem.compiled


@pytest.mark.parametrize("clock", ["wall", "cpu"])
def test_the_budget_clock_decides_which_time_is_held_against_t_c(mission, reference, clock):
    # the first solve also sleeps 0.5 s: wall time, no CPU time; against t_c = 0.4 s it
    # overruns on the wall clock only
    config = load_runtime_config(overrides={"replanner.budget_clock": f'"{clock}"'})
    problem = recovery_problem(mission.compiled, config)
    solver = problem.solver

    def sleepy_first_solve(**arguments):
        problem.solver = solver
        time.sleep(0.5)
        return solver(**arguments)

    problem.solver = sleepy_first_solve
    gust = load_disturbances(SPECS / "disturbances" / "gust_toward_obstacle.toml")
    flight = simulate(mission.compiled, reference, gust, 0, config, replanner=problem)
    first = flight.events[0]
    assert first.fallback is (clock == "wall"), first.fallback_reason
    assert first.solve_time >= 0.5


def test_an_unknown_budget_clock_is_refused_naming_the_key():
    with pytest.raises(RuntimeConfigError, match=r"replanner\.budget_clock.*expected one of "
                                                 r"\['wall', 'cpu'\], got 'gpu'"):
        load_runtime_config(overrides={"replanner.budget_clock": '"gpu"'})
