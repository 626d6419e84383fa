"""The planner: smooth robustness in CasADi, real IPOPT solves verified by the exact
evaluator, failure reporting, and the plan command's files."""

import casadi
import numpy as np
import pandas as pd
import pytest

from stlmission.compiler import ir
from stlmission.compiler.planning.milp import coarse_factor
from stlmission.compiler.planning.multirotor_trajectory import (
    nlp_dynamics,
    rk4_dynamics,
    trajectory_table,
)
from stlmission.compiler.planning.options import PlannerOptions
from stlmission.compiler.semantics.casadi_margins import state_signals
from stlmission.compiler.semantics.robustness import SmoothSemantics
from stlmission.compiler.semantics.smooth_casadi import SmoothRobustness, hold
from stlmission.experiments.cli.main import main
from stlmission.mission import load_mission


def _held_signals(mission, seed: int):
    """Random states (`_random_states`) and their NLP-side signals, held (no padding)."""
    states = _random_states(mission, seed)
    return states, hold(state_signals(casadi.DM(states), mission.ir.rotor_count,
                                      mission.compiled.force_coefficient), 0)


def _random_states(mission, seed: int) -> np.ndarray:
    """A smooth random state sequence near the example flight (for evaluation only)."""
    flight = pd.read_csv("specs/examples/handover_trajectory.csv")
    rng = np.random.default_rng(seed)
    names = ["p_x", "p_y", "p_z", "roll", "pitch", "yaw", "v_x", "v_y", "v_z",
             "omega_x", "omega_y", "omega_z"] + [f"xi_{i}" for i in range(1, 7)]
    states = np.vstack([flight[n].to_numpy() for n in names])
    return states + 0.2 * rng.standard_normal((states.shape[0], 1))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_casadi_smooth_robustness_equals_numpy(specs, seed):
    mission = load_mission(specs / "handover.stl")
    states = _random_states(mission, seed)
    signals = state_signals(casadi.DM(states), mission.ir.rotor_count,
                            mission.compiled.force_coefficient)
    walk = SmoothRobustness(hold(signals, 0), mission.compiled.regions,
                            mission.frame_poses(), 10.0)
    symbolic = float(walk.formula(mission.formula)[0, 0])
    table = trajectory_table(mission.compiled, states,
                                        np.zeros((6, states.shape[1] - 1)))
    numeric = mission.robustness(table, semantics=SmoothSemantics(10.0))
    exact = mission.robustness(table)
    # equal up to the NLP's regularisations: |v| with a 1e-12 m^2/s^2 floor and the
    # heading angle with a 1e-3 m/s floor (casadi_margins), well below 1e-4 here
    assert symbolic == pytest.approx(numeric, abs=1e-4)
    assert symbolic <= exact + 1e-9


@pytest.mark.parametrize("approach", ["left", "above"])
def test_rows_outside_the_needed_samples_are_never_read(specs, approach):
    # the NLP lifts each subformula only on the samples its parents read at k = 0
    # (`needed_columns`); every other entry here is NaN, so any read of one would show
    mission = load_mission(specs / "handover.stl", {"approach": approach})
    states, signals = _held_signals(mission, 4)
    length = states.shape[1]
    lifted = []

    def lift(row, first, last):
        lifted.append(last - first + 1)
        out = np.full((1, row.shape[1]), np.nan)
        out[0, first:last + 1] = np.array(row[:, first:last + 1]).ravel()
        return casadi.DM(out)

    args = (mission.compiled.regions, mission.frame_poses(), 10.0)
    partial = SmoothRobustness(signals, *args, lift, (0, 0)).formula(mission.formula)
    full = SmoothRobustness(signals, *args).formula(mission.formula)
    assert float(partial[0, 0]) == pytest.approx(float(full[0, 0]), abs=1e-12)
    # far fewer lifted entries than one per subformula and sample
    assert sum(lifted) < 0.5 * len(lifted) * length


@pytest.mark.parametrize("seed", [0, 5])
def test_smooth_kappa_floor_rows_bound_the_exact_robustness(specs, seed):
    # `floor_rows` entries >= kappa must imply exact robustness >= kappa: their min is
    # a lower bound of the exact robustness, and not below the paper's smooth value
    mission = load_mission(specs / "handover.stl")
    states, signals = _held_signals(mission, seed)
    walk = SmoothRobustness(signals, mission.compiled.regions,
                            mission.frame_poses(), 10.0, columns=(0, 0))
    floor = min(float(np.min(np.array(row))) for row in walk.floor_rows(mission.formula))
    table = trajectory_table(mission.compiled, states,
                                        np.zeros((6, states.shape[1] - 1)))
    assert floor <= mission.robustness(table) + 1e-9
    assert floor >= float(walk.formula(mission.formula)[0, 0]) - 1e-9


@pytest.mark.parametrize("seed", [0, 1])
def test_smoothed_predicate_components_stay_below_exact(specs, seed):
    # the optional smoothing of a predicate's own components (boxes as conjunctions of
    # half-spaces, as the paper writes them) lowers every predicate value, so the result
    # stays below the exact robustness (not necessarily below the plain smooth value:
    # the Boltzmann mean is not monotone)
    mission = load_mission(specs / "handover.stl")
    states, signals = _held_signals(mission, seed)
    args = (mission.compiled.regions, mission.frame_poses(), 10.0)
    plain = float(SmoothRobustness(signals, *args).formula(mission.formula)[0, 0])
    smoothed = float(SmoothRobustness(signals, *args, component_smoothing=10.0)
                     .formula(mission.formula)[0, 0])
    table = trajectory_table(mission.compiled, states,
                                        np.zeros((6, states.shape[1] - 1)))
    exact = mission.robustness(table)
    assert smoothed <= exact + 1e-9 and plain <= exact + 1e-9


def test_the_milp_clock_is_the_coarsest_exact_one(specs):
    # gcd of 170, 50, 40, 30
    assert coarse_factor(load_mission(specs / "handover.stl").compiled) == 10
    assert coarse_factor(load_mission(specs / "examples" / "reach_avoid.stl").compiled) == 5


def test_exact_plan_of_reach_avoid_is_verified(specs):
    mission = load_mission(specs / "examples" / "reach_avoid.stl")
    plan = mission.plan()
    assert plan.success, plan.message
    # verified independently: re-simulated with finer RK4, scored by the exact evaluator
    assert plan.robustness == pytest.approx(mission.robustness(plan.trajectory))
    assert plan.robustness >= plan.kappa
    assert plan.robustness > 0.25  # the goal's half-width is 0.3 m: the optimum
    xi = plan.trajectory[[f"xi_{i}" for i in range(1, 7)]].to_numpy()
    assert xi.min() >= 0.29 - 1e-6 and xi.max() <= 11.5 + 1e-6
    assert plan.summary.shape[0] == 1 and "mission_hash" in plan.summary


def test_unreachable_kappa_is_reported_with_status_and_failing_predicates(tmp_path, specs):
    text = (specs / "examples" / "reach_avoid.stl").read_text()
    text = text.replace('"../vehicles/', f'"{specs}/vehicles/').replace(
        "robustness >= 0.05", "robustness >= 5")
    # named predicates, so that the report can name the failing ones
    spec = text[text.index("spec :="):text.index("critical :=")]
    text = text.replace(spec, (
        "ws := position in workspace\nobs := position outside obstacle\n"
        "reach := position in goal\nspec := always[0 s, 10 s] ws and always[0 s, 10 s] obs\n"
        "    and eventually[0 s, 8 s] always[0 s, 2 s] reach\n"))
    path = tmp_path / "greedy.stl"
    path.write_text(text)
    plan = load_mission(path).plan()
    assert not plan.success
    assert plan.robustness < 5
    # the solver cannot claim kappa 5 (no LOUD FAILURE): the message gives its status and
    # names exactly the predicates whose margins are below kappa
    failing = [name for name, margin in plan.margins.items() if margin < 5]
    assert sorted(failing) == ["obs", "reach", "ws"]
    assert plan.message.startswith(f"solver status {plan.status}: the best verified "
                                   f"robustness {plan.robustness:.4f} is below kappa 5")
    assert plan.message.endswith("predicates below kappa: " + ", ".join(failing))
    assert len(plan.trajectory) == 101  # what was found is still returned


@pytest.mark.slow
@pytest.mark.parametrize("approach", ["left", "front", "above"])
def test_handover_exact_plan_reaches_kappa(specs, approach):
    mission = load_mission(specs / "handover.stl", {"approach": approach})
    plan = mission.plan()
    assert plan.success, plan.message
    assert plan.robustness >= 0.2


@pytest.mark.slow
@pytest.mark.parametrize("approach", ["left", "front", "above"])
def test_handover_smooth_plan_converges_and_verifies(specs, approach):
    # the paper's method on the handover: IPOPT's acceptable level
    # (`transcribe.SMOOTH_IPOPT_OPTIONS`) and the re-simulated exact robustness >= kappa
    mission = load_mission(specs / "handover.stl", {"approach": approach})
    plan = mission.plan(method="smooth")
    assert plan.success, plan.message
    assert plan.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert plan.robustness >= plan.kappa
    assert plan.smooth_robustness <= plan.robustness + 1e-9


@pytest.mark.slow
def test_smooth_plan_of_reach_avoid_keeps_the_exact_floor(specs):
    # the paper's method: whatever IPOPT's status, the kappa floor is kept on the exact
    # robustness (the warm start's choices), and the verification has the last word
    mission = load_mission(specs / "examples" / "reach_avoid.stl")
    plan = mission.plan(method="smooth")
    assert plan.method == "smooth" and plan.iterations > 0
    assert plan.robustness == pytest.approx(mission.robustness(plan.trajectory))
    assert plan.smooth_robustness <= plan.robustness + 1e-9
    assert plan.robustness >= plan.kappa - 1e-6


def test_plan_command_writes_its_files(specs, tmp_path, capsys):
    out = tmp_path / "plan"
    code = main(["plan", str(specs / "examples" / "reach_avoid.stl"), "--out", str(out)])
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert "verified exact" in printed and "iterations" in printed
    for name in ("trajectory.parquet", "plan.parquet", "plan.png"):
        assert (out / name).stat().st_size > 0
    summary = pd.read_parquet(out / "plan.parquet")
    trajectory = pd.read_parquet(out / "trajectory.parquet")
    assert summary["success"].iloc[0]
    assert load_mission(specs / "examples" / "reach_avoid.stl").robustness(trajectory) == \
        pytest.approx(summary["robustness"].iloc[0])


def test_a_mission_without_vehicle_is_a_plain_error(tmp_path, capsys):
    path = tmp_path / "novehicle.stl"
    path.write_text("mission m\nhorizon 5 s\nstep 0.1 s\n"
                    "region goal = box center (1, 0, 1) m size (1, 1, 1) m\n"
                    "spec := eventually[0 s, 5 s] (position in goal)\n")
    assert main(["plan", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "no `vehicle` line" in err and "Traceback" not in err


@pytest.mark.parametrize(("lo", "hi"), [(0, 4), (0, 5), (2, 37), (0, 170), (3, 200)])
def test_windows_from_lifted_blocks_equal_direct_windows(lo, hi):
    # the NLP assembles wide windows from 2^p blocks (sparse Jacobian); the value must be
    # the direct window's: smooth min and Boltzmann max of every shifted copy
    from stlmission.compiler.semantics.smooth_casadi import shift, soft_max_rows, soft_min_rows

    rng = np.random.default_rng(lo + hi)
    row = casadi.DM(rng.standard_normal((1, 60)))
    walk = SmoothRobustness({"position": casadi.DM.zeros(3, 60)}, {}, {}, 10.0)
    window = [shift(row, j) for j in range(lo, hi + 1)]
    for minimum, direct in ((True, soft_min_rows), (False, soft_max_rows)):
        blocks = np.array(walk._window(row, lo, hi, minimum)).ravel()
        assert blocks == pytest.approx(np.array(direct(window, 10.0)).ravel(), abs=1e-12)


def test_compiled_nlp_dynamics_equal_the_sx_function(specs, monkeypatch):
    mission = load_mission(specs / "examples" / "reach_avoid.stl")
    vehicle, step = mission.compiled.vehicle, mission.ir.step
    substeps = PlannerOptions().nlp_substeps
    reference = rk4_dynamics(vehicle, step, substeps)
    compiled = nlp_dynamics(vehicle, step, substeps, True)
    # option compile = false: the SX function itself, run by CasADi's virtual machine
    assert compiled.class_name() == "External"
    assert nlp_dynamics(vehicle, step, substeps, False) is reference
    rng = np.random.default_rng(3)
    x, u = 0.1 * rng.standard_normal(18), rng.standard_normal(6)
    x[12:] += 5.0
    assert np.array(compiled(x, u)) == pytest.approx(np.array(reference(x, u)), abs=1e-12)
    jac, jac_ref = compiled.jacobian()(x, u, 0), reference.jacobian()(x, u, 0)
    for a, b in zip(jac, jac_ref, strict=True):
        assert np.array(a) == pytest.approx(np.array(b), abs=1e-10)
    # without a compiler (or when told not to compile) the planner keeps the SX function
    from stlmission.compiler.vehicles.dynamics import compiled_with_derivatives

    monkeypatch.setenv("STLMISSION_NO_COMPILE", "1")
    assert compiled_with_derivatives(reference) is None


def test_heading_regularisation_of_the_smooth_nlp(specs):
    # the smooth NLP's heading angle at rest (option smooth_heading_epsilon): it
    # reaches the heading predicate's components and only them, shrinks the angle, and
    # its error is O(e^2 / |v|^2) when moving
    from stlmission.compiler.semantics import casadi_margins as cp
    from stlmission.compiler.walk import expressions, predicate_expressions, predicates

    mission = load_mission(specs / "handover.stl")
    states, signals = _held_signals(mission, 3)
    regions = mission.compiled.regions
    frames, length = mission.frame_poses(), states.shape[1]
    e = PlannerOptions().smooth_heading_epsilon
    for pred in predicates(mission.formula):
        uses_course = any(isinstance(x, ir.SignalRef) and x.name == "course"
                          for root in predicate_expressions(pred) for x in expressions(root))
        default, regular = (
            np.vstack([np.array(c) for c in cp.predicate_components(
                pred, signals, regions, frames, length, eps)])
            for eps in (None, e))
        if not uses_course:
            assert np.array_equal(default, regular)
            continue
        # components (gamma -+ angle) / scale: the angle, recovered from the two
        angle = (default[1] - default[0]) / 2 * pred.scale
        angle_e = (regular[1] - regular[0]) / 2 * pred.scale
        speed = np.linalg.norm(states[6:8], axis=0)
        assert np.all(np.abs(angle_e) <= np.abs(angle) + 1e-12)
        moving = speed > 10 * e
        assert moving.sum() > 10
        assert np.all(np.abs(angle_e - angle)[moving] <= 2 * np.pi * (e / speed[moving]) ** 2)
        assert not np.array_equal(default, regular)
