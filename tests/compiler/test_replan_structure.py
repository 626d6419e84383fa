"""One built exact NLP per mission structure (compiler.planning.candidates, exact_nlp): the
candidate margin rows every choice may select, the selectors of a choice set, and that the
selected rows and the optimum are those of the NLP built for those choices alone."""

import casadi
import numpy as np
import pytest

from stlmission.compiler import ir
from stlmission.compiler.language.units import DIMENSIONLESS
from stlmission.compiler.planning import exact_nlp, transcribe
from stlmission.compiler.planning.candidates import (
    AtomCandidates,
    reachable_masks,
    selectors,
)
from stlmission.compiler.planning.choices import (
    AtomChoice,
    atom_choices,
    choice_margins,
    mapped_components,
)
from stlmission.compiler.planning.multirotor_trajectory import table_states, trajectory_table
from stlmission.compiler.planning.options import PlannerOptions
from stlmission.compiler.planning.request import SolveRequest
from stlmission.compiler.semantics.casadi_margins import SymbolicPose, state_signals
from stlmission.mission import load_mission

HANDOVER = "specs/handover.stl"


def _atom(name: str) -> ir.Compare:
    return ir.Compare(ir.SignalRef("speed"), "<=", ir.Const(float(len(name)), DIMENSIONLESS),
                      name=name)


P, Q, R = _atom("p"), _atom("qq"), _atom("rrr")


def test_reachable_masks_follow_every_window_and_clamp_at_the_end():
    # always[0,2] p and eventually[1,3] (q until[2,4] r), samples 0..5
    f = ir.And((ir.Always(ir.StepInterval(0, 2), P), ir.Eventually(
        ir.StepInterval(1, 3), ir.Until(ir.StepInterval(2, 4), Q, R))))
    masks = reachable_masks(f, 6)
    assert np.flatnonzero(masks[P]).tolist() == [0, 1, 2]
    # the until is read at 1..3; its lhs at k..k+4, its rhs at k+2..k+4, past 5 at 5
    assert np.flatnonzero(masks[Q]).tolist() == [1, 2, 3, 4, 5]
    assert np.flatnonzero(masks[R]).tolist() == [3, 4, 5]


def test_an_atom_read_through_two_parents_gets_both_windows():
    f = ir.And((ir.Eventually(ir.StepInterval(4, 4), P), ir.Always(ir.StepInterval(0, 1), P)))
    assert np.flatnonzero(reachable_masks(f, 8)[P]).tolist() == [0, 1, 4]


def test_selectors_mark_the_chosen_times_and_one_hot_components():
    outside = ir.Not(P)
    candidates = (AtomCandidates(Q, np.array([0, 1, 2]), 2),
                  AtomCandidates(outside, np.array([3, 5]), 3))
    choices = (AtomChoice(outside, np.array([5]), np.array([2])),
               AtomChoice(Q, np.array([0, 2]), np.array([-1, -1])))
    active, pick = selectors(candidates, choices)
    # Q: two rows per time (time-major); not P: one row per time
    assert active.tolist() == [1, 1, 0, 0, 1, 1, 0, 1]
    assert pick.tolist() == [0, 0, 0, 0, 0, 1]
    assert selectors(candidates, ())[0].tolist() == [0] * 8


def test_a_choice_outside_the_candidates_is_an_error():
    candidates = (AtomCandidates(Q, np.array([0, 1]), 1),)
    with pytest.raises(ValueError, match="samples outside the ones its formula can read"):
        selectors(candidates, (AtomChoice(Q, np.array([2]), np.array([-1])),))
    with pytest.raises(ValueError, match="choices for atoms the formula does not have"):
        selectors(candidates, (AtomChoice(R, np.array([0]), np.array([-1])),))


@pytest.fixture(scope="module")
def handover():
    mission = load_mission(HANDOVER)
    return mission, mission.plan()


def _states(mission, plan, seed: int) -> np.ndarray:
    states, _ = table_states(mission.compiled, plan.trajectory)
    rng = np.random.default_rng(seed)
    noise = rng.standard_normal((states.shape[0], 1)) * np.r_[[0.3] * 3, [0.0] * 15][:, None]
    return states + noise


def _choices(mission, states):
    c = mission.compiled
    table = trajectory_table(c, states, np.zeros((c.vehicle.n_rotors, c.steps)))
    return tuple(atom_choices(c, states, table))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_selected_rows_are_the_rows_of_the_choices_alone(handover, seed):
    mission, plan = handover
    c = mission.compiled
    states = _states(mission, plan, seed)
    choices = _choices(mission, states)
    nlp, _ = exact_nlp.exact_nlp(c, PlannerOptions(reuse_nlp=True))
    active, pick = selectors(nlp.candidates, choices)
    poses = [SymbolicPose.values(p, c.steps + 1) for p in c.frame_poses().values()]
    rows = np.array(nlp.margin_values(states, *poses, pick)).ravel()[active > 0]
    alone = choice_margins(list(choices), mapped_components(
        casadi.DM(states), lambda x: state_signals(x, c.rotor_count, c.force_coefficient),
        c.regions, c.frame_poses()))
    alone = np.array(casadi.evalf(alone)).ravel()
    assert rows.size == alone.size
    np.testing.assert_allclose(np.sort(rows), np.sort(alone), rtol=0, atol=1e-12)


def test_one_built_nlp_serves_two_choice_sets_with_the_optimum_of_each(handover):
    mission, plan = handover
    c = mission.compiled
    options = PlannerOptions(reuse_nlp=True)
    states, inputs = table_states(c, plan.trajectory)
    first = _choices(mission, states)
    # another choice set: read on the plan moved by up to 0.3 m
    second = _choices(mission, _states(mission, plan, 5))
    assert [ch.times.tolist() for ch in first] != [ch.times.tolist() for ch in second]
    nlp, _ = exact_nlp.exact_nlp(c, options)
    for choices in (first, second):
        request = SolveRequest(c, "exact", 0.5, 0.2, 10.0, states, inputs, choices, options)
        built = exact_nlp.solve(request)
        assert exact_nlp.exact_nlp(c, options) == (nlp, False)  # not rebuilt
        alone = transcribe.solve(request)
        assert built.success and alone.success
        assert built.objective_robustness == pytest.approx(alone.objective_robustness,
                                                           abs=1e-4)


def test_a_mission_problem_is_built_when_made_and_its_solves_build_nothing(handover):
    from stlmission.compiler.planning.replan import MissionProblem

    mission, plan = handover
    problem = MissionProblem(mission.compiled, {"nlp_substeps": 3})
    nlp, built = exact_nlp.exact_nlp(mission.compiled, problem.options)
    assert not built
    before = exact_nlp.build_count()
    again = problem.solve(warm=plan, kappa=0.25)
    assert again.robustness >= 0.25 - 1e-6
    assert exact_nlp.build_count() == before
