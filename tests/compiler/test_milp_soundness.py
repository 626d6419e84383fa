"""The MILP warm starts' common margin r is sound: never above the exact robustness of the
MILP's own path (negated speed, release, next; point mass and linear vehicles), and a
linear vehicle's MILP claims a global optimum only when its encoding is exact."""

import random
from pathlib import Path

import numpy as np
import pytest

from stlmission.compiler.language.frontend import compile_file
from stlmission.compiler.planning.kinematic_milp import linear_vehicle_guess
from stlmission.compiler.planning.milp import (
    coarse_factor,
    coarse_milp_guess,
    coarse_mission,
    point_mass_path,
)
from stlmission.compiler.semantics.trajectory import mission_robustness
from stlmission.compiler.vehicles.dynamics import initial_state

SPECS = Path(__file__).resolve().parents[2] / "specs"
HEXAROTOR = SPECS / "vehicles" / "tilted_hexarotor.toml"
INTEGRATOR = SPECS / "benchmarks" / "vehicles" / "double_integrator.toml"
UNBOUNDED = SPECS / "vehicles" / "double_integrator_2d.toml"
TIME_LIMIT = 600.0  # [s] only ends a hang (HiGHS's limits are wall clock)
TOLERANCE = 1e-6  # HiGHS's feasibility tolerance on r (scaled units)

POINT_MASS = """mission m
vehicle "{vehicle}"
horizon {horizon}
step {step}
extend hold
start position (0, 0, 1) m
region goal = box center (1, 1, 1) m size (1, 1, 1) m
fast := {fast}
spec := {spec}
plan
  minimize -robustness
"""

PLANAR = """mission m
vehicle "{vehicle}"
horizon {horizon}
step {step}
extend hold
start position (2, 2) m
region goal = box x [4, 6] y [4, 6] m
spec := {spec}
plan
  minimize -robustness
"""


def _compile(tmp_path: Path, text: str):
    path = tmp_path / f"m{abs(hash(text))}.stl"
    path.write_text(text)
    return compile_file(path)


def _point_mass(tmp_path: Path, spec: str, horizon: str = "3 s", step: str = "0.5 s",
                fast: str = "speed >= 0.5 m/s"):
    return _compile(tmp_path, POINT_MASS.format(vehicle=HEXAROTOR, horizon=horizon,
                                                step=step, spec=spec, fast=fast))


def _own_robustness(mission, big_m: str = "loose") -> tuple[float, float]:
    """(r, exact robustness of the point-mass MILP's own path) on its coarse clock."""
    factor = coarse_factor(mission)
    coarse = coarse_mission(mission, factor) if factor > 1 else mission
    path = point_mass_path(coarse, mission.vehicle, initial_state(mission, mission.vehicle),
                           TIME_LIMIT, big_m)
    assert path.positions is not None, path.status
    table = {f"p_{a}": path.positions[i] for i, a in enumerate("xyz")}
    table.update({f"v_{a}": path.velocities[i] for i, a in enumerate("xyz")})
    return path.margin, float(mission_robustness(coarse, table, formula=coarse.formula))


# -- 1: a negated speed predicate --------------------------------------------------------
@pytest.mark.parametrize("spec, fast", [
    # the audit's: r 0.7321 / 0.1302 against 0.0 / 0.0185
    ("eventually[2 s, 8 s] not (speed <= 1 m/s scale 1 m/s)", "true"),
    ("always[0 s, 10 s] not (speed >= 0.4 m/s scale 1 m/s) "
     "and eventually[0 s, 10 s] (position in goal)", "true"),
])
def test_a_negated_speed_gets_an_inner_encoding(tmp_path, spec, fast):
    mission = _point_mass(tmp_path, spec, "10 s", "0.1 s", fast)
    r, exact = _own_robustness(mission)
    assert r <= exact + TOLERANCE


# -- 3: next on the coarse clock -----------------------------------------------------------
NEXT = ("eventually[0 s, 5 s] (position.x <= 0.5 m scale 0.1 m "
        "and next (position.x >= 0.6 m scale 0.1 m))")


def test_next_on_a_coarse_clock_is_sound_on_the_interpolated_path(tmp_path):
    # the audit's: factor 5 and r = 1.0, the interpolated path -0.20 on the mission clock
    mission = _point_mass(tmp_path, NEXT, "10 s", "0.1 s")
    x0 = initial_state(mission, mission.vehicle)
    r, exact = _own_robustness(mission)
    assert r <= exact + TOLERANCE
    guess = coarse_milp_guess(mission, mission.vehicle, x0, TIME_LIMIT)
    table = {f"p_{a}": guess.states[i] for i, a in enumerate("xyz")}
    table.update({f"v_{a}": guess.states[6 + i] for i, a in enumerate("xyz")})
    assert guess.milp_margin <= mission_robustness(mission, table) + TOLERANCE


def test_next_of_a_velocity_keeps_the_mission_clock(tmp_path):
    # no coarse clock reads one mission step ahead; a region or position comparison is
    # under-approximated on one (its value between two samples is at least the smaller)
    assert coarse_factor(_point_mass(tmp_path, "eventually[0 s, 5 s] next (velocity.x >= "
                                               "0.2 m/s)", "10 s", "0.1 s")) == 1
    assert coarse_factor(_point_mass(tmp_path, "eventually[0 s, 5 s] next (position "
                                               "outside goal)", "10 s", "0.1 s")) == 1
    assert coarse_factor(_point_mass(tmp_path, NEXT, "10 s", "0.1 s")) == 5


# -- 4: release ----------------------------------------------------------------------------
RELEASE = ("eventually[0 s, 20 s] (position in goal) "
           "and not ((position.x <= 9.5 m) until[0 s, 20 s] (position in goal))")


def test_release_constrains_a_linear_vehicles_milp(tmp_path):
    # the audit's: r = 1.0 "optimal" while the MILP's own trajectory scores -1.0
    mission = _compile(tmp_path, PLANAR.format(step="1 s", vehicle=INTEGRATOR, horizon="20 s",
                                               spec=RELEASE))
    guess = _linear_guess(mission)
    exact = _kinematic_robustness(mission, guess)
    assert guess.milp_margin <= exact + TOLERANCE
    # first beyond x = 9.5 m, then back in the 2 m goal: 0.5 at best, and it is exact
    assert guess.global_optimum and guess.milp_margin == pytest.approx(0.5, abs=1e-3)


@pytest.mark.parametrize("spec", [
    "not ((position.x <= 0.4 m scale 0.1 m) until[0.5 s, 1.5 s] (position in goal))",
    "always[0 s, 1 s] not ((speed <= 0.5 m/s) until[0 s, 1 s] (position.z >= 1.2 m))",
    "not ((position outside goal) until[1 s, 2.5 s] (position.y >= 0.3 m))",
])
def test_release_constrains_the_point_mass_milp(tmp_path, spec):
    r, exact = _own_robustness(_point_mass(tmp_path, spec))
    assert r <= exact + TOLERANCE


# -- 2: the linear vehicle's global optimum ------------------------------------------------
def _linear_guess(mission):
    vehicle = mission.vehicle
    x0 = vehicle.start_state(mission.start.position, mission.start.rpy[2])
    return linear_vehicle_guess(mission, vehicle, x0, mission.step, mission.steps,
                                TIME_LIMIT)


def _kinematic_robustness(mission, guess) -> float:
    vehicle = mission.vehicle
    table = {name: guess.states[i] for i, name in enumerate(vehicle.state_columns)}
    inputs = np.hstack([guess.inputs, np.zeros((vehicle.nu, 1))])
    table.update({name: inputs[i] for i, name in enumerate(vehicle.input_columns)})
    return float(mission_robustness(mission, table))


def test_a_speed_limit_proves_no_optimum(tmp_path):
    # the inner box |v_i| <= c / sqrt 2 gives r = 0.107; a trajectory reaches 0.318
    spec = ("always[0 s, 12 s] (speed <= 0.9 m/s scale 1 m/s) "
            "and eventually[0 s, 12 s] (position in goal)")
    mission = _compile(tmp_path, PLANAR.format(step="1 s", vehicle=INTEGRATOR, horizon="12 s",
                                               spec=spec).replace("(2, 2)", "(1, 5)")
                       .replace("x [4, 6] y [4, 6]", "x [7, 9] y [4, 6]"))
    guess = _linear_guess(mission)
    assert guess.milp_status == "optimal" and not guess.global_optimum
    assert guess.milp_margin <= _kinematic_robustness(mission, guess) + TOLERANCE


@pytest.mark.parametrize("vehicle, spec, optimum", [
    # no position bounds: the box it reaches in 20 s, not +-20 m (the audit's 5.0)
    (UNBOUNDED, "eventually[0 s, 20 s] (position.x >= 15 m scale 1 m)", None),
    # a scale below 1 m: margins above the workspace's diagonal (the audit's 14.14)
    (INTEGRATOR, "eventually[0 s, 20 s] (position in goal scale 0.05 m)", 20.0),
])
def test_a_proven_optimum_is_the_largest_robustness(tmp_path, vehicle, spec, optimum):
    mission = _compile(tmp_path, PLANAR.format(step="1 s", vehicle=vehicle, horizon="20 s",
                                               spec=spec))
    guess = _linear_guess(mission)
    assert guess.global_optimum
    assert guess.milp_margin == pytest.approx(_kinematic_robustness(mission, guess), abs=1e-6)
    if optimum is not None:
        assert guess.milp_margin == pytest.approx(optimum, abs=1e-3)
    else:  # 2 m/s per axis after 4 s at 0.5 m/s^2: well beyond 20 m
        assert guess.milp_margin > 10.0


def test_the_plan_does_not_print_an_unproven_optimum(tmp_path, capsys):
    from stlmission.experiments.cli.main import main

    spec = ("always[0 s, 12 s] (speed <= 0.9 m/s scale 1 m/s) "
            "and eventually[0 s, 12 s] (position in goal)")
    path = tmp_path / "speed.stl"
    path.write_text(PLANAR.format(step="1 s", vehicle=INTEGRATOR, horizon="12 s", spec=spec))
    assert main(["plan", str(path), "--out", str(tmp_path / "plan"), "--no-figure"]) == 0
    assert "proven global optimum" not in capsys.readouterr().out


# -- property: random small missions with negated speed, release and next ------------------
ATOMS = ["position.x >= {c} m scale 0.5 m", "position.y <= {c} m scale 0.5 m",
         "position.z >= {z} m scale 0.2 m", "position in goal", "position outside goal",
         "speed <= {s} m/s scale 0.5 m/s", "speed >= {s} m/s scale 0.5 m/s",
         "velocity.x >= {s} m/s scale 0.5 m/s"]
SPECIAL = ["not ({a})", "not (({a}) until{i} ({b}))", "next ({a})", "({a}) and next ({b})"]
UNARY = ["eventually{i} ({a})", "always{i} ({a})", "not ({a})", "next ({a})"]
BINARY = ["({a}) and ({b})", "({a}) or ({b})", "({a}) until{i} ({b})",
          "not (({a}) until{i} ({b}))"]


def _random_formula(rng: random.Random, depth: int, special: bool = False) -> str:
    def interval() -> str:
        lo = rng.choice([0.0, 0.5, 1.0])
        return f"[{lo} s, {lo + rng.choice([0.0, 0.5, 1.0, 1.5])} s]"

    def atom() -> str:
        text = rng.choice(ATOMS).format(c=rng.choice([0.2, 0.5, 0.8]),
                                        z=rng.choice([0.8, 1.1]), s=rng.choice([0.2, 0.5]))
        return text if not (text.startswith("speed") and rng.random() < 0.6) else \
            f"not ({text})"

    if special:
        template = rng.choice(SPECIAL)
    elif depth == 0:
        return atom()
    else:
        template = rng.choice(UNARY + BINARY)
    return template.format(a=_random_formula(rng, depth - 1) if depth else atom(),
                           b=_random_formula(rng, depth - 1) if depth else atom(),
                           i=interval())


@pytest.mark.parametrize("seed", range(12))
def test_random_point_mass_missions_have_a_sound_margin(tmp_path, seed):
    rng = random.Random(seed)
    spec = (f"({_random_formula(rng, 1, special=True)}) and "
            f"({_random_formula(rng, 2)})")
    for big_m in ("loose", "tight"):
        r, exact = _own_robustness(_point_mass(tmp_path, spec), big_m)
        assert r <= exact + TOLERANCE, (spec, big_m)


@pytest.mark.parametrize("seed", range(6))
def test_random_coarse_missions_with_next_have_a_sound_margin(tmp_path, seed):
    # 10 s at 0.1 s: a 5x coarser clock wherever the next's argument allows one
    rng = random.Random(100 + seed)
    spec = (f"eventually[0 s, 5 s] ({_random_formula(rng, 1, special=True)}) and "
            f"always[0 s, 2 s] ({_random_formula(rng, 1)})")
    r, exact = _own_robustness(_point_mass(tmp_path, spec, "10 s", "0.1 s"))
    assert r <= exact + TOLERANCE, spec


@pytest.mark.parametrize("seed", range(8))
def test_random_linear_vehicle_missions_have_a_sound_margin(tmp_path, seed):
    rng = random.Random(200 + seed)
    spec = (f"({_random_formula(rng, 1, special=True)}) and ({_random_formula(rng, 1)})")
    spec = spec.replace("position.z >= 0.8 m", "position.x >= 3 m").replace(
        "position.z >= 1.1 m", "position.y >= 3 m")
    spec = spec.replace("velocity.x", "velocity.y")
    mission = _compile(tmp_path, PLANAR.format(step="0.5 s", vehicle=INTEGRATOR, horizon="4 s",
                                               spec=spec))
    guess = _linear_guess(mission)
    assert guess is not None
    exact = _kinematic_robustness(mission, guess)
    assert guess.milp_margin <= exact + TOLERANCE, spec
    if guess.global_optimum:  # an exact encoding reaches its own trajectory's value
        assert guess.milp_margin == pytest.approx(exact, abs=1e-4 * max(1.0, abs(exact))), spec
