"""specs/handover_literal.stl: the paper's eq. stlFormulaProblem as written compiles with
the paper's intervals, needs `extend hold` for its 29 s look-ahead, shares our geometry,
and plans to a verified trajectory."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from stlmission.compiler import ir
from stlmission.compiler.language.errors import HorizonError
from stlmission.compiler.language.frontend import compile_file, compile_text
from stlmission.compiler.walk import children, formula_horizon
from stlmission.mission import load_mission

HOVER_FORCE = 3.915  # [N] per rotor of the tilted hexarotor: 58.3 Hz, inside [40, 80] Hz


def temporal_operators(formula: ir.Formula) -> Counter:
    """(operator, lo, hi) in steps of every temporal node, and ("Next", 1, 1)."""
    found: Counter = Counter()
    stack = [formula]
    while stack:
        f = stack.pop()
        if isinstance(f, ir.Always | ir.Eventually | ir.Until | ir.Release):
            found[(type(f).__name__, f.interval.lo, f.interval.hi)] += 1
        elif isinstance(f, ir.Next):
            found[("Next", 1, 1)] += 1
        stack.extend(children(f))
    return found


def test_literal_mission_has_the_paper_horizon_and_holds_past_it(specs: Path) -> None:
    mission = compile_file(specs / "handover_literal.stl")

    assert mission.horizon == pytest.approx(17.0)
    assert mission.step == pytest.approx(0.1)
    assert mission.extend_hold
    # 12 s of until + max(12 s of eventually + 5 s of always, 11 s of always + one step)
    assert formula_horizon(mission.formula, mission.step) == 290


def test_literal_formula_has_the_paper_intervals_as_written(specs: Path) -> None:
    # G[0,T_N], U[0,T_N-T_vr], F[0,T_N-T_vr], G[0,T_vr], G[1,T_N-T_vr-1], X in 0.1 s steps
    mission = compile_file(specs / "handover_literal.stl")

    assert temporal_operators(mission.formula) == Counter({
        ("Always", 0, 170): 1, ("Until", 0, 120): 1, ("Eventually", 0, 120): 1,
        ("Always", 0, 50): 1, ("Always", 10, 110): 1, ("Next", 1, 1): 1})


def test_literal_formula_without_extend_hold_is_a_horizon_error(specs: Path) -> None:
    path = specs / "handover_literal.stl"
    text = path.read_text().replace("\nextend hold\n", "\n")

    with pytest.raises(HorizonError, match=r"looks 29 s ahead \(290 steps\) but the "
                                           r"horizon is 17 s \(170 steps\)"):
        compile_text(text, str(path))


@pytest.mark.parametrize("approach", ["left", "front", "above"])
def test_literal_mission_has_the_shipped_geometry(specs: Path, approach: str) -> None:
    literal = compile_file(specs / "handover_literal.stl", {"approach": approach})
    shipped = compile_file(specs / "handover.stl", {"approach": approach})

    assert dict(literal.regions) == dict(shipped.regions)
    assert dict(literal.poses).keys() == dict(shipped.poses).keys()
    assert literal.start == shipped.start


def waypoint_flight(waypoints: list[tuple[float, float, float]], speed: float,
                    step: float = 0.1, steps: int = 170) -> pd.DataFrame:
    """A trajectory table flying straight legs between waypoints at ``speed`` [m/s], heading
    along its course, then at rest at the last waypoint; level, hover forces."""
    position = np.empty((steps + 1, 3))
    velocity = np.zeros((steps + 1, 3))
    k = 0
    for start, end in zip(waypoints, waypoints[1:], strict=False):
        leg = np.subtract(end, start)
        samples = round(float(np.linalg.norm(leg)) / (speed * step))
        for j in range(samples):
            position[k] = np.add(start, leg * j / samples)
            velocity[k] = leg / (samples * step)
            k += 1
    position[k:] = waypoints[-1]
    course = np.arctan2(velocity[:, 1], velocity[:, 0])
    yaw = np.where(np.linalg.norm(velocity[:, :2], axis=1) > 0, course, course[k - 1])
    zeros = np.zeros(steps + 1)
    columns = {"t": np.arange(steps + 1) * step, "roll": zeros, "pitch": zeros, "yaw": yaw}
    columns.update({f"p_{a}": position[:, i] for i, a in enumerate("xyz")})
    columns.update({f"v_{a}": velocity[:, i] for i, a in enumerate("xyz")})
    columns.update({f"omega_{a}": zeros for a in "xyz"})
    columns.update({f"xi_{i}": zeros + HOVER_FORCE for i in range(1, 7)})
    return pd.DataFrame(columns)


def test_literal_formula_holds_without_ever_reaching_the_handover_box(specs: Path) -> None:
    # round the operator's left at y = 1.5 m (0.7 m clear of the region behind) to
    # (2.3, 1.5, 1.45) m, inside the stop region and corridor 1 (0.7 m from its x face) and
    # 0.7 m beyond the handover box's x face (1.6 m), and stay: `ho -> next ho` holds
    # vacuously outside the box, so the literal formula is met at 0.7; ours needs the
    # handover and is violated by the same 0.7
    flight = waypoint_flight([(-1.8, 0.0, 1.0), (-1.8, 1.5, 1.45), (2.3, 1.5, 1.45)], 1.0)

    literal = load_mission(specs / "handover_literal.stl")
    shipped = load_mission(specs / "handover.stl")

    assert literal.robustness(flight) == pytest.approx(0.7)
    # ho is needed negated there (`ho -> next ho` holds because ho does not): 0.7 of slack
    assert literal.margins(flight)["ho"] == pytest.approx(0.7)
    assert shipped.robustness(flight) == pytest.approx(-0.7)


@pytest.mark.slow
def test_literal_mission_plans_to_a_verified_trajectory(specs: Path) -> None:
    plan = load_mission(specs / "handover_literal.stl").plan()

    assert plan.success
    assert plan.robustness >= plan.kappa - 1e-6
    assert plan.robustness == pytest.approx(
        load_mission(specs / "handover_literal.stl").robustness(plan.trajectory))
