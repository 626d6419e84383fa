"""bench_recovery: the aimed gust family (seeded, aimed where the plan's critical margin is
smallest, toward the boundary, within the vehicle's authority), the per-set figures on
hand-made rows, and (with -m benchmark) a small run whose checks hold."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from benchmarks.bench_recovery import (
    AimedGusts,
    ClockedProblem,
    aimed_gusts,
    family_ranges,
    first_intrusion,
    plan_positions,
    run,
    same_seeds,
    set_figures,
    target_times,
    toward_boundary,
)
from benchmarks.bench_replanner import lateral_authority
from stlmission.compiler.vehicles.dynamics import hover_state
from stlmission.mission import load_mission
from stlmission.runtime.disturbances import load_disturbances
from stlmission.runtime.monitor import CriticalSet
from stlmission.runtime.reference import trajectory_table
from tests.support.handover_plan import handover_trajectory
from tests.support.paths import ROOT

T_E = 0.5  # [s] the shipped event period


@pytest.fixture(scope="module")
def mission():
    return load_mission(ROOT / "specs" / "handover.stl")


@pytest.fixture(scope="module")
def critical(mission) -> CriticalSet:
    return CriticalSet.from_mission(mission.compiled)


@pytest.fixture(scope="module")
def frames(mission):
    return mission.frame_poses()


@pytest.fixture(scope="module")
def plan() -> pd.DataFrame:
    return handover_trajectory()


def hover(mission, position, duration: float) -> pd.DataFrame:
    vehicle = mission.compiled.vehicle
    times = np.arange(0.0, duration + 1e-9, 0.1)
    states = np.tile(hover_state(vehicle, np.array(position, dtype=float), 0.0),
                     (times.size, 1))
    return trajectory_table(times, states, np.zeros((times.size, vehicle.n_rotors)),
                            vehicle.c_f)


@pytest.mark.parametrize(("position", "normal"), [
    ((-1.8, 0.0, 1.0), (1.0, 0.0)),   # 0.7 m behind the behind box's back face x = -1.1
    ((0.4, 2.25, 1.0), (0.0, 1.0)),   # 0.6 m inside the workspace's wall y = 2.85
    ((0.4, -1.2, 1.0), (0.0, -1.0)),  # 0.3 m from the obstacle's face y = -1.5
])
def test_toward_boundary_is_the_nearest_face_s_normal(critical, frames, position, normal):
    direction = toward_boundary(np.array(position), critical, frames)
    np.testing.assert_allclose(direction, [*normal, 0.0], atol=1e-9)


def test_targets_of_a_hover_are_every_check_at_its_margin(mission, critical, frames):
    waiting = hover(mission, (-1.8, 0.0, 1.0), 3.0)  # rho_hat_crit 0.7 m throughout
    np.testing.assert_allclose(target_times(waiting, critical, frames, T_E, 0.8),
                               [0.5, 1.0, 1.5, 2.0, 2.5, 3.0])
    assert target_times(waiting, critical, frames, T_E, 0.6).size == 0
    with pytest.raises(ValueError, match="never falls to 0.6 m"):
        aimed_gusts(0, waiting, critical, frames, T_E, AimedGusts(margin_max=0.6))


def test_the_family_is_seeded(plan, critical, frames):
    first = aimed_gusts(3, plan, critical, frames, T_E)
    assert first.gusts == aimed_gusts(3, plan, critical, frames, T_E).gusts
    assert first.gusts != aimed_gusts(4, plan, critical, frames, T_E).gusts


@pytest.mark.parametrize("seed", range(8))
def test_each_gust_pushes_toward_the_boundary_where_the_margin_is_small(
        seed, plan, critical, frames):
    ranges = AimedGusts()
    gusts = aimed_gusts(seed, plan, critical, frames, T_E, ranges).gusts
    assert 1 <= len(gusts) <= ranges.count
    targets = []
    for gust in gusts:
        force = np.array(gust.force)
        assert force[2] == 0.0
        assert ranges.force_min <= np.linalg.norm(force) <= ranges.force_max
        assert ranges.duration_min <= gust.duration <= ranges.duration_max
        # the target is the check the gust leads by lead_min .. lead_max (or starts at 0)
        later = [t for t in target_times(plan, critical, frames, T_E, ranges.margin_max)
                 if ranges.lead_min - 1e-9 <= t - gust.start <= ranges.lead_max + 1e-9
                 or (gust.start == 0.0 and t <= ranges.lead_max)]
        assert later, f"gust at {gust.start} s leads no low-margin check"
        target = later[0]
        targets.append(target)
        position = plan_positions(plan, np.array([target]))[0]
        pushed = position + 0.05 * force / np.linalg.norm(force)
        assert critical.margin(pushed, frames) < critical.margin(position, frames)
    assert np.all(np.diff(targets) >= ranges.separation - 1e-9)


def test_the_family_and_the_shipped_gust_are_within_the_vehicle_s_authority(mission):
    authority = lateral_authority(mission.compiled.vehicle)
    shipped = load_disturbances(ROOT / "specs" / "disturbances" / "paper_trigger_gust.toml")
    assert AimedGusts().force_max < authority
    assert all(np.linalg.norm(g.force) < authority for g in shipped.gusts)


def test_family_overrides_are_checked():
    assert family_ranges({"duration_min": "4", "duration_max": "5", "count": "2"}) == \
        AimedGusts(count=2, duration_min=4.0, duration_max=5.0)
    with pytest.raises(ValueError, match="--family durat: no such range"):
        family_ranges({"durat": "4"})
    with pytest.raises(ValueError, match="--family lead_min=soon: expected a number"):
        family_ranges({"lead_min": "soon"})
    with pytest.raises(ValueError, match=r"duration_min \(4\) is above duration_max \(2.5\)"):
        family_ranges({"duration_min": "4"})


def test_the_script_refuses_an_unknown_range_before_flying():
    done = subprocess.run([sys.executable, "-m", "benchmarks.bench_recovery", "--family",
                           "durat=4"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert "--family durat: no such range; ranges are count, separation" in done.stderr


def test_same_seeds_compares_the_flights_both_sets_flew():
    paper = {"flights_per_run": [flight_row(0, 1, -0.2, collisions=1), flight_row(1, 0, 0.3),
                                 flight_row(2, 2, 0.1)]}
    ours = {"flights_per_run": [flight_row(0, 3, 0.05), flight_row(1, 2, 0.25)]}
    compared = same_seeds({"paper": paper, "ours": ours})
    assert compared["flights"] == 2
    assert compared["paper"] == {"intrusions": 1, "collisions": 1, "missions_satisfied": 1,
                                 "min_rho_hat_median": pytest.approx(0.05),
                                 "min_rho_hat": -0.2, "solves": 1}
    assert compared["ours"]["intrusions"] == 0 and compared["ours"]["solves"] == 5


def test_first_intrusion_names_the_reference_then():
    table = pd.DataFrame({"t": [0.0, 0.01, 0.02, 0.03], "rho_hat": [0.1, 0.0, -0.01, -0.2],
                          "segment": ["nominal", "nominal", "recovery", "fallback"]})
    assert first_intrusion(table) == (0.02, "recovery")
    assert first_intrusion(table.iloc[:2]) == (None, "")


def test_an_unknown_clock_is_refused():
    with pytest.raises(ValueError, match="clock: expected one of"):
        ClockedProblem(None, "sundial")  # type: ignore[arg-type]


def flight_row(seed: int, solves: int, min_rho_hat: float, collisions: int = 0,
               status: str = "completed", ended_in_recovery: bool = False,
               segment: str = "nominal") -> dict:
    return {"seed": seed, "solves": solves, "fallbacks": 0, "status": status,
            "min_rho_hat": min_rho_hat, "collisions": collisions,
            "mission_robustness": min_rho_hat, "gust_ends_in_recovery": ended_in_recovery,
            "intrusion_segment": segment if min_rho_hat < 0.0 else ""}


def solve_row(seed: int, ms: float, fallback: bool, keeps: bool, after_ramp: bool,
              start: float = 0.3, reason: str = "robustness") -> dict:
    return {"seed": seed, "reason": reason, "rho_hat_at_trigger": 0.1,
            "rho_hat_predicted_start": start, "solve_time_ms": ms, "cpu_ms": ms,
            "wall_ms": 2 * ms, "solver_wall_ms": 2 * ms - 1, "iterations": 4,
            "fallback": fallback, "solver_failed": fallback, "keeps_kappa": keeps,
            "keeps_kappa_after_ramp": after_ramp}


def test_set_figures_by_hand():
    flights = [flight_row(0, 0, -0.05), flight_row(1, 2, 0.1),
               flight_row(2, 1, -0.3, collisions=2, ended_in_recovery=True,
                          segment="recovery")]
    rows = [solve_row(1, 10.0, False, True, True),
            solve_row(1, 30.0, True, False, False, reason="resume"),
            solve_row(2, 20.0, False, False, True, start=0.1)]
    figures = set_figures(flights, rows, kappa=0.2)
    assert figures["flights"] == 3 and figures["triggered_flights"] == 2
    assert figures["solves"] == 3 and figures["recoveries"] == 2
    assert figures["solve_time_median_ms"] == 20.0
    assert figures["cpu_max_ms"] == 30.0 and figures["wall_median_ms"] == 40.0
    assert figures["solve_time_p90_ms"] == pytest.approx(28.0)  # 20 + 0.8 * (30 - 20)
    assert figures["keeps_kappa"] == 1 and figures["keeps_kappa_after_ramp"] == 2
    assert figures["fallbacks"] == 1 and figures["fallbacks_solver_failed"] == 1
    assert figures["starting_below_kappa"] == 1
    assert figures["reasons"] == {"robustness": 2, "resume": 1}
    assert figures["intrusions"] == 2 and figures["intrusions_without_trigger"] == 1
    assert figures["collisions"] == 2 and figures["flights_below_kappa"] == 3
    assert figures["intrusions_when_gust_ended_in_recovery"] == 1
    assert figures["intrusions_while_tracking"] == {"nominal": 1, "recovery": 1,
                                                    "fallback": 0}
    assert figures["min_rho_hat"] == -0.3 and figures["missions_satisfied"] == 1


@pytest.mark.benchmark
def test_a_small_run_holds_its_checks_and_writes_its_figures(tmp_path: Path):
    out = tmp_path / "recovery.json"
    returned = run(solves=2, out=out, max_flights=30)
    written = json.loads(out.read_text())
    assert written == json.loads(json.dumps(returned, default=float))
    assert all(written["checks"].values())
    for name in ("paper", "ours"):
        assert written[name]["solves"] >= 2
        assert len(written[name]["solves_per_run"]) == written[name]["solves"]
    assert written["family"]["force_max"] == AimedGusts().force_max
