"""The margins' promise (README, "Margins"): the definition the verdict hinges on has margin
equal to the robustness, the others their slack in the sense the formula needs them, and
"<- fails" (margin <= 0) only where the formula fails. Hand-computed cases for `release`,
a negated `until`, definitions used under `not` or on the left of `->`, and a property
on random formulas."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from stlmission.compiler.language.frontend import compile_text
from stlmission.compiler.planning.choices import atoms_of
from stlmission.compiler.semantics.margins import witness_uses
from stlmission.compiler.semantics.robustness import evaluate
from stlmission.compiler.semantics.trajectory import (
    mission_margins,
    mission_robustness,
    mission_signals,
)

INF = math.inf
DEFINITIONS = ("a := position.x >= 0 m\n"
               "b := position.y >= 0 m\n")


def _mission(spec: str, horizon: float = 0.2, definitions: str = DEFINITIONS):
    return compile_text(f"mission m\nhorizon {horizon:g} s\nstep 0.1 s\n{definitions}"
                        f"spec := {spec}\n")


def _trajectory(x, y, z=None) -> dict[str, np.ndarray]:
    x = np.asarray(x, dtype=float)
    return {"p_x": x, "p_y": np.asarray(y, dtype=float),
            "p_z": np.zeros_like(x) if z is None else np.asarray(z, dtype=float)}


def _check(spec: str, trajectory, robustness: float, margins: dict[str, float], **kw):
    mission = _mission(spec, **kw)
    assert mission_robustness(mission, trajectory) == pytest.approx(robustness, abs=1e-12)
    assert mission_margins(mission, trajectory) == pytest.approx(margins, abs=1e-12)


# the audit's reproduction: x = -1 throughout, y = (0.5, 0.2, 0.2). At k' = 0 the release
# holds through b(0) = 0.5, at k' = 1 through b(1) = 0.2 (a's best, -1, is worse): b
# decides at 0.2 and a is never the better side
REPRODUCTION = _trajectory([-1, -1, -1], [0.5, 0.2, 0.2])


def test_release_needs_every_time_of_its_window_through_its_better_side():
    _check("a release[0 s, 0.1 s] b", REPRODUCTION, 0.2, {"a": INF, "b": 0.2})


def test_a_negated_until_is_the_release_of_the_negations():
    _check("not ((not a) until[0 s, 0.1 s] (not b))", REPRODUCTION, 0.2,
           {"a": INF, "b": 0.2})


@pytest.mark.parametrize(("x", "robustness", "margins"), [
    # b fails at k' = 1 (-0.2) but a(1) = 0.3 holds there: a decides at 0.3; b keeps
    # min(b(0), b(2)) = 0.4 at the other two times
    ([-1, 0.3, -1], 0.3, {"a": 0.3, "b": 0.4}),
    # nothing rescues k' = 1 (a = -1 throughout): b decides and fails, a is not needed
    ([-1, -1, -1], -0.2, {"a": INF, "b": -0.2}),
])
def test_release_whose_right_side_fails_at_one_time_of_the_window(x, robustness, margins):
    _check("a release[0 s, 0.2 s] b", _trajectory(x, [0.5, -0.2, 0.4]), robustness,
           margins)


def test_a_negated_until_needs_every_time_through_its_worse_side():
    # not (a U b) = min over k' of max(-b(k'), max over [0, k'] of -a): k' = 0 through
    # -b(0) = 0.5, k' = 1 through -a(1) = 0.3 (-b(1) = -0.2 fails), k' = 2 through
    # -b(2) = 0.4: a decides at 0.3 (negated), b keeps 0.4
    _check("not (a until[0 s, 0.2 s] b)", _trajectory([1, -0.3, 1], [-0.5, 0.2, -0.4]),
           0.3, {"a": 0.3, "b": 0.4})


def test_a_definition_under_not_inside_always_shows_its_slack_not_its_value():
    # obs = x - 1 = (-1, -0.5, -0.8): never inside, by 0.5 m at the closest (k = 1)
    definitions = "obs := position.x >= 1 m\n"
    _check("always[0 s, 0.2 s] (not obs)", _trajectory([0, 0.5, 0.2], [0, 0, 0]), 0.5,
           {"obs": 0.5}, definitions=definitions)


def test_the_audits_negated_predicates_do_not_fail_a_satisfied_mission():
    # at (0, 0, 1.5): 1 m outside the obstacle, not moving (x < 0.5 by 0.5), not low
    definitions = ("region obstacle = box x [1, 2] y [-1, 1] z [0, 2] m\n"
                   "obs := position in obstacle\n"
                   "moving := position.x >= 0.5 m\n"
                   "low := position.z <= 1 m\n")
    _check("always[0 s, 0.2 s] (not obs) and (moving -> low)",
           _trajectory([0, 0, 0], [0, 0, 0], [1.5, 1.5, 1.5]), 0.5,
           {"obs": 1.0, "moving": 0.5, "low": INF}, definitions=definitions)


@pytest.mark.parametrize(("x", "robustness"), [
    ([0.3, -0.6, 0.0], 0.3),   # the positive use at 0 decides
    ([0.8, -0.2, 0.0], 0.2),   # the negated use at 1 decides
])
def test_a_definition_needed_both_ways_shows_its_worst_use(x, robustness):
    _check("a and next (not a)", _trajectory(x, [0, 0, 0]), robustness,
           {"a": robustness, "b": INF})


# ------------------------------------------------------------------ random formulas

PREDICATES = ("p0", "p1", "p2")
SIGNALS = ("x", "y", "z")


def _intervals(max_hi: int):
    return st.tuples(st.integers(0, max_hi), st.integers(0, max_hi)).map(sorted)


def _formulas():
    atoms = st.sampled_from(PREDICATES)

    def extend(inner):
        window = _intervals(2).map(lambda w: f"[{w[0] / 10:g} s, {w[1] / 10:g} s]")
        return st.one_of(
            inner.map(lambda f: f"not ({f})"),
            inner.map(lambda f: f"next ({f})"),
            st.tuples(st.sampled_from(["and", "or", "->"]), inner, inner)
            .map(lambda t: f"({t[1]}) {t[0]} ({t[2]})"),
            st.tuples(st.sampled_from(["always", "eventually"]), window, inner)
            .map(lambda t: f"{t[0]}{t[1]} ({t[2]})"),
            st.tuples(st.sampled_from(["until", "release"]), window, inner, inner)
            .map(lambda t: f"({t[2]}) {t[0]}{t[1]} ({t[3]})"),
        )

    return st.recursive(atoms, extend, max_leaves=6)


# coarse values: ties between times and operands are common
_samples = st.lists(st.integers(-4, 4).map(lambda v: v / 4), min_size=4, max_size=4)


@settings(max_examples=150, deadline=None)
@given(spec=_formulas(), x=_samples, y=_samples, z=_samples)
def test_the_deciding_definition_has_margin_equal_to_the_robustness(spec, x, y, z):
    assume(spec not in PREDICATES)  # `spec := p0` renames the predicate: p0 is not found
    definitions = "".join(f"{p} := position.{s} >= 0 m\n"
                          for p, s in zip(PREDICATES, SIGNALS, strict=True))
    mission = compile_text(f"mission m\nhorizon 0.3 s\nstep 0.1 s\nextend hold\n"
                           f"{definitions}spec := {spec}\n")
    trajectory = _trajectory(x, y, z)
    rho = mission_robustness(mission, trajectory)
    margins = mission_margins(mission, trajectory)
    used = {p: m for p, m in margins.items() if p in spec}
    # every margin counts in the sense the spec needs it: none below the robustness, and
    # the definition the verdict hinges on (any of them, on a tie) at exactly it
    assert all(m >= rho - 1e-12 for m in used.values())
    assert min(used.values()) == pytest.approx(rho, abs=1e-12)
    # the planner's reading of the witness on the normal form: the robustness is the
    # minimum of every atom (predicate or negated predicate) over the times it is needed
    # as itself
    signals = mission_signals(mission, trajectory)[0]
    uses = witness_uses(mission.formula, signals, mission.regions, mission.frame_poses())
    atoms = [
        evaluate(atom, signals, regions=mission.regions, frames=mission.frame_poses(),
                 trace=True)[0][uses[atom][0]].min()
        for atom in atoms_of(mission.formula) if atom in uses and uses[atom][0].any()]
    assert min(atoms) == pytest.approx(rho, abs=1e-12)
