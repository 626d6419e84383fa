"""The verification's integration check (`planner._converged`, options `verify_tolerance`
and `verify_max_substeps`): a plan's robustness is that of a re-simulation of its inputs
that one at twice the RK4 substeps confirms to `verify_tolerance`; docs/planner.md,
"Verification"."""

import dataclasses

import pandas as pd
import pytest

from stlmission.compiler.planning.multirotor_trajectory import (
    simulate,
    table_states,
    trajectory_table,
)
from stlmission.compiler.semantics.trajectory import mission_robustness
from stlmission.experiments.cli.plan import describe
from stlmission.experiments.risk.warm_plan import folder_plan
from stlmission.mission import load_mission
from tests.support.paths import SPECS


@pytest.fixture(scope="module")
def reach_avoid():
    return load_mission(SPECS / "examples" / "reach_avoid.stl")


def resimulated(mission, plan, substeps: int) -> float:
    """The exact robustness of ``plan``'s inputs re-simulated at ``substeps``."""
    _, inputs = table_states(mission.compiled, plan.trajectory)
    states = simulate(mission.compiled, inputs, substeps)
    return float(mission_robustness(mission.compiled,
                                    trajectory_table(mission.compiled, states, inputs)))


@pytest.fixture(scope="module")
def refined(reach_avoid):
    # one RK4 step per sample is far from converged: the check must refine it
    return reach_avoid.plan(options={"verify_substeps": 1, "verify_tolerance": 1e-7})


def test_a_converged_re_simulation_keeps_the_asked_substeps(reach_avoid):
    plan = reach_avoid.plan()
    assert plan.verified_substeps == 4
    assert abs(resimulated(reach_avoid, plan, 8) - plan.robustness) <= 1e-3


def test_a_coarse_re_simulation_is_refined_until_a_doubling_confirms_it(reach_avoid, refined):
    n = refined.verified_substeps
    assert n > 1
    assert refined.robustness == resimulated(reach_avoid, refined, n)
    assert abs(resimulated(reach_avoid, refined, 2 * n) - refined.robustness) <= 1e-7
    # the coarser one was off: refining was needed
    assert abs(resimulated(reach_avoid, refined, n // 2) - refined.robustness) > 1e-7
    assert refined.summary["verified_substeps"].iloc[0] == n


def test_the_plan_says_when_its_verification_was_refined(refined):
    text = describe(refined)
    assert (f"verified exact {refined.robustness:.4f} (re-simulated at "
            f"{refined.verified_substeps} RK4 substeps per sample: 1 were off by more than "
            f"verify_tolerance)") in text
    unrefined = dataclasses.replace(refined, verified_substeps=1)
    assert "re-simulated at" not in describe(unrefined)


def test_the_refinement_stops_at_verify_max_substeps(reach_avoid):
    plan = reach_avoid.plan(options={"verify_substeps": 1, "verify_tolerance": 1e-12,
                                     "verify_max_substeps": 2})
    assert plan.verified_substeps == 2
    assert plan.robustness == resimulated(reach_avoid, plan, 2)
    moved = abs(plan.robustness - resimulated(reach_avoid, plan, 1))
    assert plan.message.endswith(
        f"; the re-simulation is not converged: at 2 RK4 substeps (verify_max_substeps) its "
        f"robustness still moved by {moved:.2g} from 1, more than verify_tolerance")


def test_a_confirmed_re_simulation_says_nothing_of_it(refined):
    assert refined.message == "verified"


def test_tolerance_zero_turns_the_check_off(reach_avoid):
    plan = reach_avoid.plan(options={"verify_substeps": 1, "verify_tolerance": 0})
    assert plan.verified_substeps == 1
    assert plan.robustness == resimulated(reach_avoid, plan, 1)


def test_a_kinematic_vehicle_is_its_own_discrete_model():
    # stlpy's reach-avoid on its double integrator (the limit only ends a hang)
    mission = load_mission(SPECS / "benchmarks" / "reach_avoid.stl")
    plan = mission.plan(options={"verify_tolerance": 1e-12, "exact_milp_time_limit": 600.0})
    assert plan.verified_substeps == 0
    assert plan.success and plan.robustness > 0


def test_the_refined_substeps_survive_the_plan_folder(refined, tmp_path):
    refined.summary.to_parquet(tmp_path / "plan.parquet")
    summary = pd.read_parquet(tmp_path / "plan.parquet").iloc[0]
    read = folder_plan(summary, refined.trajectory)
    assert read.verified_substeps == refined.verified_substeps
    assert read.guess_status == refined.guess_status == "optimal"


def test_a_plan_verifies_only_if_it_satisfies_the_mission():
    from stlmission.compiler.planning.planner import meets_kappa

    # at kappa <= 0 the tolerance alone verified -2e-8, which `robustness` calls VIOLATED
    assert not meets_kappa(-2e-8, 0.0) and not meets_kappa(-0.4, -0.5)
    assert meets_kappa(1e-9, 0.0) and meets_kappa(0.2 - 5e-7, 0.2)
    assert not meets_kappa(0.2 - 2e-6, 0.2)


def test_the_integration_check_cannot_be_switched_off_by_the_limit(reach_avoid):
    # verify_max_substeps below twice verify_substeps ran no doubling at all, silently
    with pytest.raises(ValueError, match=r"^planner option 'verify_max_substeps' must be at "
                       r"least twice verify_substeps \(4\), .*; got 4$"):
        reach_avoid.plan(options={"verify_max_substeps": 4})


def test_a_margin_below_kappa_is_flagged_in_the_plans_text(refined):
    # the message names the predicates below kappa; the margins list must show which
    shown = describe(dataclasses.replace(refined, kappa=0.7, margins={
        "low": -0.1, "short": 0.5, "clear": 0.8, "unused": float("inf")})).splitlines()
    assert "  low     -0.1000  <- fails" in shown
    assert "  short   0.5000  <- below kappa" in shown
    assert "  clear   0.8000" in shown and "  unused  not needed" in shown


def test_an_unreachable_kappa_names_the_status_of_the_solve_that_insisted_on_it():
    # the best plan is the first round's (Solve_Succeeded, no floor); the round with
    # robustness >= kappa was infeasible, and the message must say so
    plan = load_mission(SPECS / "benchmarks" / "reach_avoid.stl").plan(kappa=0.6)
    assert not plan.success and plan.status == "Solve_Succeeded"
    assert plan.message.startswith(
        "solver status Solve_Succeeded: the best verified robustness 0.5000 is below kappa "
        "0.6; the NLP with robustness >= kappa ended Infeasible_Problem_Detected; ")
