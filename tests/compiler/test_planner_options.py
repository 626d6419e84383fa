"""Planner options: their sources and precedence, their checks, and that each option
changes what it says it changes."""

import dataclasses
import math

import casadi
import numpy as np
import pandas as pd
import pytest

from stlmission.compiler.planning import transcribe
from stlmission.compiler.planning.choices import atom_choices
from stlmission.compiler.planning.milp import coarse_milp_guess
from stlmission.compiler.planning.model import planning_model
from stlmission.compiler.planning.multirotor_trajectory import simulate, trajectory_table
from stlmission.compiler.planning.options import PlannerOptions, planner_options
from stlmission.compiler.planning.request import SolveRequest
from stlmission.compiler.semantics.casadi_margins import state_signals
from stlmission.compiler.semantics.smooth_casadi import SmoothRobustness, hold
from stlmission.compiler.vehicles.dynamics import initial_state
from stlmission.experiments.cli.main import main
from stlmission.experiments.cli.plan import describe
from stlmission.mission import load_mission


@pytest.mark.parametrize(("settings", "words"), [
    ({"nlp_substeps": 0}, "'nlp_substeps' takes an integer >= 1, got 0"),
    ({"rounds": 2.5}, "'rounds' takes an integer >= 1, got 2.5"),
    ({"compile": 1}, "'compile' takes true or false, got 1"),
    ({"smooth_floor": "paper"}, "'smooth_floor' takes one of choices, decomposed, smooth"),
    ({"milp_big_m": "tiny"}, "'milp_big_m' takes one of loose, tight"),
    ({"tilt_limit": 2.0}, "'tilt_limit' takes an angle in (0, pi/2) rad, got 2.0"),
    ({"input_regularisation": -1.0}, "'input_regularisation' takes a number >= 0"),
    ({"yaw_rate_regularisation": -0.1}, "'yaw_rate_regularisation' takes a number >= 0"),
    ({"milp_time_limit": 0}, "'milp_time_limit' takes a number > 0, got 0"),
    ({"joint_acceleration_limit": 0.0}, "'joint_acceleration_limit' takes a number > 0, got 0.0"),
    ({"milp_node_limit": -1}, "'milp_node_limit' takes an integer >= 0, got -1"),
    ({"substeps": 3}, "unknown planner option 'substeps': use one of nlp_substeps"),
])
def test_a_bad_option_is_one_sentence_naming_it(settings, words):
    with pytest.raises(ValueError) as caught:
        PlannerOptions().with_settings(settings)
    assert words in str(caught.value) and "\n" not in str(caught.value)


def test_options_override_the_plan_block_which_overrides_the_defaults():
    block = (("rounds", 2), ("milp_time_limit", 3))
    assert planner_options(block).rounds == 2
    assert planner_options(block).milp_time_limit == 3.0  # an int where a float is asked
    assert planner_options(block, {"rounds": 1}).rounds == 1
    assert planner_options(block, {"rounds": 1}).milp_time_limit == 3.0
    assert planner_options().changed() == {}
    assert planner_options(block, {"rounds": 3}).changed() == {"milp_time_limit": 3.0}
    complete = PlannerOptions(threads=1)
    assert planner_options(block, complete) is complete


def test_cli_options_reach_the_plan_and_its_summary(specs, tmp_path, capsys):
    out = tmp_path / "plan"
    code = main(["plan", str(specs / "examples" / "reach_avoid.stl"), "--no-figure",
                 "--out", str(out), "--option", "verify_substeps=8",
                 "--option", "milp_big_m=tight"])
    assert code == 0, capsys.readouterr().out
    summary = pd.read_parquet(out / "plan.parquet")
    assert summary["option_verify_substeps"].iloc[0] == 8
    assert summary["option_milp_big_m"].iloc[0] == "tight"
    assert not any(c.startswith("option_") and c not in (
        "option_verify_substeps", "option_milp_big_m") for c in summary.columns)


@pytest.mark.parametrize(("item", "words"), [
    ("rounds", "--option expects NAME=VALUE, got 'rounds'"),
    ("rounds=two", "planner option 'rounds' takes an integer >= 1, got 'two'"),
    ("compile=yes", "planner option 'compile' takes true or false, got 'yes'"),
    ("round=2", "unknown planner option 'round'"),
])
def test_a_bad_cli_option_exits_2_with_one_sentence(specs, tmp_path, capsys, item, words):
    code = main(["plan", str(specs / "examples" / "reach_avoid.stl"), "--no-figure",
                 "--out", str(tmp_path), "--option", item])
    err = capsys.readouterr().err
    assert code == 2 and words in err and "Traceback" not in err


def test_a_bad_option_of_a_sweep_is_a_planning_error(specs):
    from stlmission.compiler.language.errors import PlanningError

    mission = load_mission(specs / "examples" / "reach_avoid.stl")
    with pytest.raises(PlanningError, match="planner option 'max_iter' takes an integer"):
        mission.plan(options={"max_iter": 0})


def _handover(specs, approach="above"):
    return load_mission(specs / "handover.stl", {"approach": approach}).compiled


def _random_states(seed: int) -> np.ndarray:
    flight = pd.read_csv("specs/examples/handover_trajectory.csv")
    names = ["p_x", "p_y", "p_z", "roll", "pitch", "yaw", "v_x", "v_y", "v_z",
             "omega_x", "omega_y", "omega_z"] + [f"xi_{i}" for i in range(1, 7)]
    states = np.vstack([flight[n].to_numpy() for n in names])
    return states + 0.2 * np.random.default_rng(seed).standard_normal((states.shape[0], 1))


def _smooth_request(mission, states, **settings) -> SolveRequest:
    table = trajectory_table(mission, states, np.zeros((6, states.shape[1] - 1)))
    choices = tuple(atom_choices(mission, states, table, None))
    return SolveRequest(mission, "smooth", 0.5, 0.2, 10.0, states, None, choices,
                        PlannerOptions().with_settings(settings))


def _floor(terms, states) -> np.ndarray:
    _, g, _ = terms.function(states, np.zeros((6, states.shape[1] - 1)), terms.extra_init)
    return np.array(g).ravel()[6:]  # after the 6 final-equilibrium rows


def test_smooth_floor_choices_decomposed_or_smooth_all_bound_the_exact_robustness(specs):
    # each floor keeps the exact robustness >= kappa soundly (every row <= the exact
    # robustness once the choices hold); "smooth" is the paper's single row rho~ >= kappa
    mission = _handover(specs)
    states = _random_states(5)
    exact = load_mission(specs / "handover.stl", {"approach": "above"}).robustness(
        trajectory_table(mission, states, np.zeros((6, states.shape[1] - 1))))
    floors = {name: _floor(transcribe.stl_terms(_smooth_request(
        mission, states, smooth_floor=name)), states)
        for name in ("choices", "decomposed", "smooth")}
    assert floors["smooth"].size == 1
    assert floors["choices"].size > floors["decomposed"].size > 1
    _, _, rho = transcribe.stl_terms(_smooth_request(mission, states)).function(
        states, np.zeros((6, states.shape[1] - 1)), np.zeros(0))
    assert floors["smooth"][0] == pytest.approx(float(rho))
    for rows in floors.values():
        assert rows.min() <= exact + 1e-9


def test_smooth_components_smooths_a_predicates_own_components(specs):
    # 0: the exact min over a predicate's components (the reported smooth robustness's
    # algebra); c > 0: their log-sum-exp at c x smoothing, which lowers rho~
    mission = _handover(specs)
    states = _random_states(1)
    inputs = np.zeros((6, states.shape[1] - 1))

    def rho(c: float) -> float:
        terms = transcribe.stl_terms(_smooth_request(mission, states, smooth_components=c))
        return float(terms.function(states, inputs, terms.extra_init)[2])

    signals = state_signals(casadi.DM(states), mission.rotor_count, mission.force_coefficient)
    plain = SmoothRobustness(hold(signals, 0), mission.regions, mission.frame_poses(), 10.0,
                             heading_epsilon=PlannerOptions().smooth_heading_epsilon)
    assert rho(0.0) == pytest.approx(float(plain.formula(mission.formula)[0, 0]), abs=1e-12)
    assert rho(1.0) != pytest.approx(rho(0.0), abs=1e-6)


def test_milp_big_m_loose_or_tight_encode_the_same_problem(specs):
    # the big-M constants change the relaxation HiGHS searches, not the optimum
    mission = load_mission(specs / "examples" / "reach_avoid.stl").compiled
    x0 = initial_state(mission, mission.vehicle)
    # a limit that only ends a hang: on a loaded machine 4 s of wall clock may not prove it
    loose, tight = (coarse_milp_guess(mission, mission.vehicle, x0, 600.0, big_m)
                    for big_m in ("loose", "tight"))
    assert loose.milp_status == tight.milp_status == "optimal"
    assert loose.milp_margin == pytest.approx(tight.milp_margin, abs=0.02 * 0.3)
    assert not np.allclose(loose.states, tight.states)


def test_verify_substeps_is_the_re_simulation_of_the_plan(specs):
    mission = load_mission(specs / "examples" / "reach_avoid.stl").compiled
    inputs = np.random.default_rng(0).standard_normal((6, mission.steps))
    coarse, fine = (planning_model(mission, PlannerOptions(verify_substeps=n), 10.0)
                    .simulate(inputs) for n in (1, 8))
    assert np.allclose(fine, simulate(mission, inputs, 8))
    assert not np.allclose(coarse, fine)


def test_tilt_limit_and_threads_reach_the_nlp(specs):
    # |roll|, |pitch| <= tilt_limit on every sample of the NLP's solution; one thread
    # (serial map) solves the same NLP
    mission = load_mission(specs / "examples" / "reach_avoid.stl").compiled
    model = planning_model(mission, PlannerOptions(), 10.0)
    guess = model.guess()
    table = model.table(guess.states, model.zero_inputs())
    choices = tuple(atom_choices(mission, guess.states, table,
                                 model.choice_signals(guess.states, model.zero_inputs())))
    results = {}
    for threads in (1, 2):
        options = PlannerOptions(tilt_limit=0.02, threads=threads)
        request = SolveRequest(mission, "exact", 0.0, -math.inf, 10.0, guess.states, None,
                               choices, options)
        results[threads] = transcribe.solve(request)
    for result in results.values():
        assert np.abs(result.states[3:5]).max() <= 0.02 + 1e-6
    assert results[1].objective_robustness == pytest.approx(
        results[2].objective_robustness, abs=1e-6)


def test_milp_time_limits_bound_the_warm_starts(specs):
    # a MILP stopped before its first incumbent leaves the fallback warm start
    quick = PlannerOptions(milp_time_limit=1e-4, exact_milp_time_limit=1e-4)
    # limits that only end a hang (the defaults are wall clock, which load stretches)
    ample = PlannerOptions(milp_time_limit=600.0, exact_milp_time_limit=600.0)
    multirotor = load_mission(specs / "examples" / "reach_avoid.stl").compiled
    kinematic = load_mission(specs / "benchmarks" / "reach_avoid.stl").compiled
    assert planning_model(multirotor, ample, 10.0).guess().milp_status == "optimal"
    assert planning_model(multirotor, quick, 10.0).guess().source.startswith("hover")
    assert planning_model(kinematic, ample, 10.0).guess().global_optimum
    assert planning_model(kinematic, quick, 10.0).guess().source.startswith("smooth NLP")


def test_a_milp_node_limit_stops_highs_at_the_same_point_on_every_run(specs):
    # stlpy's stepping stones: optimal (r = 0.0527, proven) only after branching
    mission = load_mission(specs / "benchmarks" / "stepping_stones.stl").compiled
    limited = PlannerOptions(milp_node_limit=1, exact_milp_time_limit=600.0)
    first, second = (planning_model(mission, limited, 10.0).guess() for _ in range(2))
    assert first.milp_status == "feasible (node limit reached)"
    assert not first.global_optimum
    assert np.array_equal(first.states, second.states)
    assert np.array_equal(first.inputs, second.inputs)
    ample = PlannerOptions(exact_milp_time_limit=600.0)
    proven = planning_model(mission, ample, 10.0).guess()
    assert proven.milp_status == "optimal" and proven.global_optimum


def test_the_plan_reports_its_milp_status(specs):
    plan = load_mission(specs / "examples" / "reach_avoid.stl").plan(
        options={"milp_time_limit": 600.0})
    assert plan.guess_status == "optimal"
    assert plan.summary["guess_status"].iloc[0] == "optimal"
    assert "HiGHS stopped" not in describe(plan)
    stopped = dataclasses.replace(plan, guess_status="feasible (time limit reached)")
    assert ("HiGHS stopped short of optimal: feasible (time limit reached), so the plan may "
            "differ on a machine more or less loaded") in describe(stopped)
    by_nodes = dataclasses.replace(plan, guess_status="feasible (node limit reached)")
    assert "HiGHS stopped short of optimal: feasible (node limit reached)" in describe(
        by_nodes)
    assert "more or less loaded" not in describe(by_nodes)


def test_max_wall_time_is_ipopts_limit_and_ends_the_solve(specs):
    assert "max_wall_time" not in transcribe.ipopt_options("exact", PlannerOptions())
    limited = PlannerOptions(max_wall_time=1e-3)
    assert transcribe.ipopt_options("exact", limited)["max_wall_time"] == 1e-3
    assert transcribe.ipopt_options("smooth", limited)["max_wall_time"] == 1e-3
    plan = load_mission(specs / "handover.stl").plan(options={"max_wall_time": 1e-3,
                                                              "rounds": 1})
    assert plan.status == "Maximum_WallTime_Exceeded"
    assert not plan.success


def test_objective_weights_are_the_options(specs):
    # objective = max(w, tie_break_weight) L - t + input_regularisation mean(u^2)
    #             + yaw_rate_regularisation mean(omega_z^2)
    from stlmission.compiler.planning.multirotor_trajectory import (
        hover_stage_energy,
        stage_energy,
    )

    mission = load_mission(specs / "examples" / "reach_avoid.stl").compiled
    rng = np.random.default_rng(2)
    states = np.column_stack([initial_state(mission, mission.vehicle)] * (mission.steps + 1))
    states[11] = rng.standard_normal(mission.steps + 1)  # the body's yaw rate [rad/s]
    inputs = rng.standard_normal((6, mission.steps))
    normalised = float(np.sum(stage_energy(states, mission.vehicle))) / (
        (mission.steps + 1) * hover_stage_energy(mission.vehicle))
    table = trajectory_table(mission, states, inputs)
    choices = tuple(atom_choices(mission, states, table, None))
    for settings in ({}, {"tie_break_weight": 0.5, "input_regularisation": 0.1},
                     {"yaw_rate_regularisation": 0.3}):
        options = PlannerOptions().with_settings(settings)
        request = SolveRequest(mission, "exact", 0.0, -math.inf, 10.0, states, None, choices,
                               options)
        terms = transcribe.stl_terms(request)
        objective = float(terms.function(states, inputs, np.array([0.25]))[0])
        expected = (options.tie_break_weight * normalised - 0.25
                    + options.input_regularisation * np.mean(inputs**2) * 6
                    + options.yaw_rate_regularisation * np.mean(states[11] ** 2))
        assert objective == pytest.approx(expected, rel=1e-9)


def test_a_windows_regularisation_is_its_share_of_the_plans():
    # the window NLP's objective counts its own columns with the whole plan's normalisation,
    # so its weights mean what the plan's do: the shares of two windows add up to the plan's
    from stlmission.compiler.planning.multirotor_trajectory import regularisation
    from stlmission.compiler.vehicles.state_layout import StateLayout

    layout, N = StateLayout(n_rotors=6, joints=()), 20
    rng = np.random.default_rng(5)
    X, U = rng.standard_normal((layout.state_size, N + 1)), rng.standard_normal((6, N))
    options = PlannerOptions(input_regularisation=0.2, yaw_rate_regularisation=0.7)
    whole = float(regularisation(layout, X, U, options, N))
    assert whole == pytest.approx(0.2 * np.sum(U**2) / N + 0.7 * np.sum(X[11] ** 2) / (N + 1))
    shares = [float(regularisation(layout, X[:, part], U[:, part], options, N))
              for part in (slice(0, 8), slice(8, None))]
    assert sum(shares) == pytest.approx(whole, rel=1e-12)


def test_nlp_substeps_are_the_nlps_dynamics(specs):
    # the NLP's solution follows RK4 at nlp_substeps per sample (to IPOPT's tolerance)
    mission = load_mission(specs / "examples" / "reach_avoid.stl").compiled
    model = planning_model(mission, PlannerOptions(nlp_substeps=1), 10.0)
    guess = model.guess()
    table = model.table(guess.states, model.zero_inputs())
    choices = tuple(atom_choices(mission, guess.states, table,
                                 model.choice_signals(guess.states, model.zero_inputs())))
    result = model.solve(SolveRequest(mission, "exact", 0.0, -math.inf, 10.0, guess.states,
                                      None, choices, model.options))
    assert result.success
    assert np.abs(simulate(mission, result.inputs, 1) - result.states).max() < 1e-6
    assert np.abs(simulate(mission, result.inputs, 4) - result.states).max() > 1e-5


def test_iteration_limits_and_rounds_bound_the_solves(specs):
    kinematic = load_mission(specs / "benchmarks" / "reach_avoid.stl")
    plan = kinematic.plan(options={"max_iter": 1})
    assert not plan.success and plan.iterations == plan.solves
    assert plan.status == "Maximum_Iterations_Exceeded"
    # an unreachable kappa re-solves with kappa as its floor, within the rounds; a third
    # round would start where the second did, with the same floor, and is not solved
    assert [kinematic.plan(kappa=5.0, options={"rounds": rounds}).solves
            for rounds in (1, 2, 3)] == [1, 2, 2]
    smooth = load_mission(specs / "examples" / "reach_avoid.stl").plan(
        method="smooth", options={"smooth_max_iter": 2})
    assert smooth.solves == 1 and smooth.iterations == 2
    assert smooth.status == "Maximum_Iterations_Exceeded"


def test_kinematic_tie_break_weight_trades_energy_at_w_0(specs):
    mission = load_mission(specs / "benchmarks" / "reach_avoid.stl")
    calm = mission.plan(energy_weight=0.0)
    calmer = mission.plan(energy_weight=0.0, options={"kinematic_tie_break_weight": 0.1})
    assert calm.success and calmer.success
    assert calmer.energy < calm.energy - 1e-6
    assert calmer.options == {"kinematic_tie_break_weight": 0.1} and calm.options == {}
