"""Vehicles without rotors (integrators, unicycle) and stlpy's seven scenarios as missions."""

import importlib.util

import casadi
import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlmission.compiler.vehicles.kinematic import load_kinematic_vehicle
from stlmission.compiler.vehicles.multirotor import VehicleError
from stlmission.experiments.cli.main import main
from stlmission.mission import load_mission
from tests.support.paths import SPECS

# HiGHS's time limit is wall clock, and a loaded machine nears the default 30 s
# (exact_milp_time_limit); these tests are about the plan and its proof, so the limit only
# ends a hang
MILP_RESULT = {"exact_milp_time_limit": 600.0}
SCENARIOS = ("reach_avoid", "either_or", "narrow_passage", "random_multitarget",
             "door_puzzle", "stepping_stones", "nonlinear_reach_avoid")


def _vehicle_file(tmp_path, text: str):
    path = tmp_path / "vehicle.toml"
    path.write_text(text)
    return path


def test_double_integrator_is_stlpys_model(specs):
    v = load_kinematic_vehicle(specs / "benchmarks" / "vehicles" / "double_integrator.toml")
    A, B = v.linear_model(1.0)
    eye, zero = np.eye(2), np.zeros((2, 2))
    assert np.array_equal(A, np.block([[eye, eye], [zero, eye]]))  # stlpy DoubleIntegrator(2)
    assert np.array_equal(B, np.vstack([zero, eye]))
    assert v.state_columns == ("p_x", "p_y", "v_x", "v_y")
    assert v.input_columns == ("a_x", "a_y")
    assert np.array_equal(v.input_lower, [-0.5, -0.5])
    assert np.array_equal(v.state_upper, [10, 10, 1, 1])


def test_single_integrator_in_3d(tmp_path):
    v = load_kinematic_vehicle(_vehicle_file(tmp_path, 'kind = "single_integrator"\n'
                                             "dimension = 3\nvelocity_bounds = [-2, 2]\n"))
    A, B = v.linear_model(0.5)
    assert np.array_equal(A, np.eye(3)) and np.array_equal(B, 0.5 * np.eye(3))
    assert v.input_columns == ("v_x", "v_y", "v_z")
    assert np.all(np.isinf(v.state_lower))


def test_unicycle_step_by_hand(specs):
    v = load_kinematic_vehicle(specs / "benchmarks" / "vehicles" / "unicycle.toml")
    x = np.array([[1.0], [2.0], [np.pi / 2]])
    u = np.array([[2.0], [1.0]])
    # forward Euler, h = 0.1: p += 0.1 * 2 * (cos 90deg, sin 90deg), heading += 0.1
    assert v.step(x, u, 0.1)[:, 0] == pytest.approx([1.0, 2.2, np.pi / 2 + 0.1])
    assert not v.linear
    with pytest.raises(ValueError, match="no linear model"):
        v.linear_model(0.1)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=5, max_size=5), st.sampled_from(
    ["double_integrator.toml", "unicycle.toml"]))
def test_casadi_step_equals_numpy_step(numbers, name):
    v = load_kinematic_vehicle(SPECS / "benchmarks" / "vehicles" / name)
    x = np.array(numbers[: v.nx])[:, None]
    u = np.array(numbers[: v.nu])[:, None]
    X, U = casadi.SX.sym("x", v.nx), casadi.SX.sym("u", v.nu)
    symbolic = casadi.Function("f", [X, U], [v.step(X, U, 0.1)])
    assert np.array(symbolic(x, u)) == pytest.approx(v.step(x, u, 0.1), abs=1e-12)


@pytest.mark.parametrize(("text", "message"), [
    ('kind = "double_integrator"\ndimension = 2\nimput_bounds = [-1, 1]\n',
     "imput_bounds: unknown key; did you mean 'input_bounds'"),
    ('kind = "double_integrator"\ndimension = 4\n', "dimension: a double_integrator moves"),
    ('kind = "double_integrator"\ndimension = 2\ninput_bounds = [1, -1]\n',
     "input_bounds: a lower bound exceeds its upper bound"),
    ('kind = "double_integrator"\ndimension = 2\nposition_bounds = [[0, 1]]\n',
     "position_bounds: expected [lo, hi] or 2 of them"),
    ('kind = "unicycle"\ninput_cost = [1.0]\n', "input_cost: expected 2 numbers >= 0"),
])
def test_bad_vehicle_files_name_the_key(tmp_path, text, message):
    with pytest.raises(VehicleError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load_kinematic_vehicle(_vehicle_file(tmp_path, text))


@pytest.mark.parametrize("name", SCENARIOS)
def test_every_stlpy_scenario_plans_verified_with_positive_robustness(specs, name):
    mission = load_mission(specs / "benchmarks" / f"{name}.stl")
    plan = mission.plan(options=MILP_RESULT)
    assert plan.success, plan.message
    assert plan.robustness > 0
    # the verified trajectory is the re-simulation of the inputs; it keeps the bounds
    vehicle = mission.compiled.vehicle
    states = plan.trajectory[list(vehicle.state_columns)].to_numpy().T
    inputs = plan.trajectory[list(vehicle.input_columns)].to_numpy().T[:, :-1]
    assert states == pytest.approx(vehicle.rollout(states[:, 0], inputs, mission.ir.step))
    assert np.all(states >= vehicle.state_lower[:, None] - 1e-6)
    assert np.all(states <= vehicle.state_upper[:, None] + 1e-6)
    assert np.all(inputs <= vehicle.input_upper[:, None] + 1e-6)
    assert mission.robustness(plan.trajectory) == pytest.approx(plan.robustness)
    if vehicle.linear:
        assert plan.guess.startswith("MILP")


def test_the_milp_proves_the_reach_avoid_optimum(specs):
    # the goal is 1 m wide: no trajectory is deeper inside it than 0.5 m, and one is
    plan = load_mission(specs / "benchmarks" / "reach_avoid.stl").plan(energy_weight=0.0,
                                                                     options=MILP_RESULT)
    assert plan.global_optimum
    assert plan.guess_robustness == pytest.approx(0.5, abs=1e-6)
    assert plan.robustness == pytest.approx(0.5, abs=1e-4)


FAR_GOAL = """mission far_goal
vehicle "{vehicle}"
horizon 5 s
step 1 s
start position (1, 2) m
region goal = box x [7, 8] y [8, 9] m
reach := eventually[0 s, 5 s] (position in goal)
spec := reach
plan
  minimize -robustness
  robustness >= 0.05
"""


def test_an_unreachable_goal_fails_with_the_proven_optimum_and_the_failing_predicate(
        specs, tmp_path):
    path = tmp_path / "far.stl"  # 8.5 m away in 5 s at |v_i| <= 1 m/s
    path.write_text(FAR_GOAL.format(
        vehicle=specs / "benchmarks" / "vehicles" / "double_integrator.toml"))
    plan = load_mission(path).plan(options=MILP_RESULT)
    assert not plan.success
    assert plan.global_optimum and plan.guess_robustness < 0
    assert plan.margins["reach"] < 0
    assert "reach" in plan.message


def test_smooth_method_on_a_unicycle(specs):
    plan = load_mission(specs / "benchmarks" / "nonlinear_reach_avoid.stl").plan(
        method="smooth")
    assert plan.success, plan.message
    assert plan.smooth_robustness <= plan.robustness + 1e-9


def test_plan_command_writes_a_planar_plan(specs, tmp_path, capsys):
    out = tmp_path / "plan"
    assert main(["plan", str(specs / "benchmarks" / "reach_avoid.stl"), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "proven global optimum" in text and "energy (running cost)" in text
    table = pd.read_parquet(out / "trajectory.parquet")
    assert {"t", "p_x", "p_y", "v_x", "v_y", "a_x", "a_y"} <= set(table.columns)
    assert (out / "plan.png").stat().st_size > 0


def test_random_scenarios_are_the_generators_output(specs):
    spec = importlib.util.spec_from_file_location(
        "make_random_scenarios", specs / "benchmarks" / "make_random_scenarios.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    for name, make in module.SCENARIOS.items():
        assert (specs / "benchmarks" / name).read_text() == make()


def test_random_scenarios_have_stlpys_geometry(specs):
    benchmarks = pytest.importorskip("stlpy.benchmarks")
    stones = benchmarks.SteppingStones(15, 20, seed=1).stones
    mission = load_mission(specs / "benchmarks" / "stepping_stones.stl")
    for i, (x0, x1, y0, y1) in enumerate(stones, start=1):
        box = mission.ir.region(f"stone_{i}").shape
        assert (box.lo, box.hi) == ((x0, y0), (x1, y1))
    targets = benchmarks.RandomMultitarget(1, 5, 2, 25, seed=0).targets
    mission = load_mission(specs / "benchmarks" / "random_multitarget.stl")
    for g, group in enumerate(targets, start=1):
        for j, (x0, x1, y0, y1) in enumerate(group, start=1):
            box = mission.ir.region(f"target_{g}_{j}").shape
            assert (box.lo, box.hi) == ((x0, y0), (x1, y1))


def test_flying_a_kinematic_vehicle_is_a_clear_error(specs, tmp_path, capsys):
    out = tmp_path / "plan"
    mission = str(specs / "benchmarks" / "reach_avoid.stl")
    assert main(["plan", mission, "--out", str(out), "--no-figure"]) == 0
    assert main(["simulate", mission, "--plan", str(out), "--out", str(tmp_path / "f")]) == 2
    assert "a double_integrator has no rotors" in capsys.readouterr().err


SPATIAL = """mission spatial
vehicle "vehicle.toml"
horizon 10 s
step 0.5 s
start position (0, 0, 0) m
region goal = box x [2, 3] y [1, 2] z [1, 1.5] m
region wall = box x [0.8, 1.2] y [-20, 20] z [-20, 3] m
spec := eventually[0 s, 9 s] always[0 s, 1 s] (position in goal)
    and always[0 s, 10 s] (position outside wall)
plan
  minimize 0.01 * energy - robustness
"""


def test_a_spatial_single_integrator_plans_over_a_wall(tmp_path):
    _vehicle_file(tmp_path, 'kind = "single_integrator"\ndimension = 3\n'
                  "velocity_bounds = [-1, 1]\ninput_cost = [1, 1, 1]\n")
    path = tmp_path / "spatial.stl"
    path.write_text(SPATIAL)
    plan = load_mission(path).plan(options=MILP_RESULT)
    assert plan.success, plan.message
    # the goal's z extent (0.5 m) caps the robustness at 0.25; the MILP proves it reachable
    assert plan.global_optimum and plan.guess_robustness == pytest.approx(0.25, abs=1e-6)
    assert 0 < plan.robustness <= 0.25 + 1e-9
    assert (plan.trajectory["p_z"] > 3.0).any()  # the only way past the wall is over it
