"""Verification benchmark: how a plan's verified robustness moves with the RK4 substeps of
its re-simulation (the handover, the arm), and what the integration check (planner option
`verify_tolerance`, docs/planner.md "Verification") costs a re-plan: windowed re-plans of
the handover after a worker move, with the check off and on, interleaved in one process.

    PYTHONPATH=. python -m benchmarks.bench_verification --repeats 2
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import time
from pathlib import Path

import numpy as np

from benchmarks.bench_replan import moved_pose
from benchmarks.figures import RESULTS, Checks, finish
from stlmission import Prefix
from stlmission.compiler.planning.multirotor_trajectory import (
    simulate,
    table_states,
    trajectory_table,
)
from stlmission.compiler.semantics.trajectory import mission_robustness
from stlmission.mission import Mission, load_mission

ROOT = Path(__file__).resolve().parents[1]
OUT = RESULTS / "verification.json"
SUBSTEPS = (4, 8, 16, 32, 64)
POSES = 8  # worker moves re-planned per repeat
PREFIX_STEPS = 20  # 2 s flown before the re-plan


def robustness_by_substeps(mission: Mission) -> dict:
    """The mission's plan and its inputs' robustness re-simulated at each of `SUBSTEPS`."""
    plan = mission.plan()
    _, inputs = table_states(mission.compiled, plan.trajectory)
    by_substeps = {}
    for n in SUBSTEPS:
        states = simulate(mission.compiled, inputs, n)
        by_substeps[str(n)] = float(mission_robustness(
            mission.compiled, trajectory_table(mission.compiled, states, inputs)))
    return {"plan_robustness": plan.robustness, "verified_substeps": plan.verified_substeps,
            "iterations": plan.iterations, "robustness_by_substeps": by_substeps}


def replan_times(mission: Mission, repeats: int, seed: int) -> dict[str, list[float]]:
    """Wall times [s] of windowed re-plans (`bench_replan.moved_pose`: the worker moved up to
    0.6 m and 20 deg; 2 s flown) with ``verify_tolerance`` 0 (off) and the default,
    interleaved pose by pose."""
    plan = mission.plan()
    states, inputs = table_states(mission.compiled, plan.trajectory)
    prefix = Prefix(states[:, : PREFIX_STEPS + 1], inputs[:, :PREFIX_STEPS])
    rng = np.random.default_rng(seed)
    poses = [moved_pose(rng) for _ in range(POSES)]
    warm = {label: dataclasses.replace(plan, options={**plan.options, "verify_tolerance": tol})
            for label, tol in (("off", 0.0), ("on", 1e-3))}
    for label in warm:  # builds each option set's NLP once, outside the timing
        mission.replan(warm[label], frames={"operator": poses[0]}, prefix=prefix)
    times: dict[str, list[float]] = {label: [] for label in warm}
    for _ in range(repeats):
        for pose in poses:
            for label, start in warm.items():
                started = time.perf_counter()
                mission.replan(start, frames={"operator": pose}, prefix=prefix)
                times[label].append(time.perf_counter() - started)
    return times


def run(repeats: int = 2, seed: int = 0, out: Path = OUT) -> dict:
    load_before = os.getloadavg()
    handover = load_mission(ROOT / "specs" / "handover.stl")
    missions = {"handover": robustness_by_substeps(handover),
                "arm": robustness_by_substeps(load_mission(ROOT / "specs" / "handover_arm.stl"))}
    times = replan_times(handover, repeats, seed)
    medians = {label: statistics.median(values) for label, values in times.items()}
    figures = {
        "load_average_before": load_before, "load_average": os.getloadavg(),
        "missions": missions,
        "replan_wall_s": {label: {"median": medians[label], "max": max(values),
                                  "count": len(values)} for label, values in times.items()},
        "replan_median_ratio_on_to_off": medians["on"] / medians["off"],
    }
    for name, row in missions.items():
        print(f"{name}: verified {row['plan_robustness']:.4f} at {row['verified_substeps']} "
              f"substeps; by substeps " + ", ".join(
                  f"{n}: {r:.5f}" for n, r in row["robustness_by_substeps"].items()))
    print(f"windowed re-plans, median wall: check off {medians['off'] * 1e3:.1f} ms, on "
          f"{medians['on'] * 1e3:.1f} ms ({figures['replan_median_ratio_on_to_off']:.3f}x)")
    checks = Checks()
    for name, row in missions.items():
        n = row["verified_substeps"]
        finer = row["robustness_by_substeps"][str(2 * n)]
        checks.require(f"{name}_confirmed_by_a_doubling",
                       abs(finer - row["plan_robustness"]) <= 1e-3,
                       f"{row['plan_robustness']} at {n}, {finer} at {2 * n}")
    return finish(out, figures, checks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=OUT)
    arguments = parser.parse_args()
    run(arguments.repeats, arguments.seed, arguments.out)


if __name__ == "__main__":
    main()
