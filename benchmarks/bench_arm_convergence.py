"""Benchmark: how the arm handover's plan converges (`specs/handover_arm.stl`) over small
changes of the mission, with its planner option ``yaw_rate_regularisation`` and without it
(0, the default of every other mission).

The mission says nothing about the body's heading. Each perturbation (a param set as with
``--set``) is planned once per weight: IPOPT iterations, verified robustness, wall-clock
plan time (`Plan.total_time`) and the body's yaw travel sum |yaw_{k+1} - yaw_k| [rad]. The
figures are per plan and, per weight, the median and the largest iteration count: the
spread, not one run, is what a user who edits the mission meets.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
from pathlib import Path

import numpy as np

from benchmarks.figures import RESULTS, Checks, finish
from stlmission.mission import load_mission

ROOT = Path(__file__).resolve().parents[1]
OUT = RESULTS / "arm_convergence.json"
MISSION = ROOT / "specs" / "handover_arm.stl"
# name -> the params it sets (values as on the command line's --set)
PERTURBATIONS: dict[str, dict[str, str]] = {
    "shipped": {},
    "w=0.25": {"w": "0.25"},
    "w=1": {"w": "1"},
    "T_ap=7 s": {"T_ap": "7 s"},
    "z_head=1.45 m": {"z_head": "1.45 m"},
    "v_hold=0.25 m/s": {"v_hold": "0.25 m/s"},
    "w=0.75": {"w": "0.75"},
    "T_ap=7.5 s": {"T_ap": "7.5 s"},
    "z_head=1.55 m": {"z_head": "1.55 m"},
    "v_hold=0.35 m/s": {"v_hold": "0.35 m/s"},
}
KAPPA_TOLERANCE = 1e-6  # IPOPT's tolerance on the verified robustness


def yaw_travel(plan) -> float:
    """sum_k |yaw_{k+1} - yaw_k| [rad] of a plan's trajectory."""
    return float(np.abs(np.diff(plan.trajectory["yaw"].to_numpy())).sum())


def run(perturbations: tuple[str, ...] = tuple(PERTURBATIONS), out: Path = OUT) -> dict:
    """Plans every perturbation with the mission's yaw-rate weight and with 0."""
    checks = Checks()
    load_before = os.getloadavg()
    shipped = load_mission(MISSION)
    weight = dict(shipped.compiled.plan.options)["yaw_rate_regularisation"]
    shipped.plan()  # warm-up: compiled dynamics, caches
    weights = {"shipped": weight, "none": 0.0}
    plans: list[dict] = []
    for name in perturbations:
        for label, value in weights.items():
            plan = load_mission(MISSION, PERTURBATIONS[name]).plan(
                options={"yaw_rate_regularisation": value})
            plans.append({
                "perturbation": name, "yaw_rate_regularisation": value, "weight": label,
                "iterations": plan.iterations, "robustness": plan.robustness,
                "verified": bool(plan.success and plan.robustness
                                 >= plan.kappa - KAPPA_TOLERANCE),
                "plan_wall_s": plan.total_time, "yaw_travel_rad": yaw_travel(plan)})
    checks.require("shipped_weight_plans_verified", all(
        row["verified"] for row in plans if row["weight"] == "shipped"),
        f"{[(row['perturbation'], row['robustness']) for row in plans]}")
    summary = {}
    for label in weights:
        rows = [row for row in plans if row["weight"] == label]
        summary[label] = {
            "iterations_median": statistics.median(row["iterations"] for row in rows),
            "iterations_max": max(row["iterations"] for row in rows),
            "plan_wall_s_median": statistics.median(row["plan_wall_s"] for row in rows),
            "yaw_travel_rad_median": statistics.median(row["yaw_travel_rad"] for row in rows),
            "verified": sum(row["verified"] for row in rows), "plans": len(rows)}
    figures = {"load_average_before": load_before, "load_average": os.getloadavg(),
               "weights": weights, "summary": summary, "plans": plans}
    return finish(out, figures, checks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--perturbations", nargs="+", choices=tuple(PERTURBATIONS),
                        default=tuple(PERTURBATIONS))
    parser.add_argument("--out", type=Path, default=OUT)
    arguments = parser.parse_args()
    result = run(tuple(arguments.perturbations), arguments.out)
    for row in result["plans"]:
        print(f"{row['perturbation']:>16} yaw_rate_regularisation "
              f"{row['yaw_rate_regularisation']:g}: {row['iterations']:4d} iterations, "
              f"r = {row['robustness']:.4f}, {row['plan_wall_s']:.1f} s, yaw travel "
              f"{row['yaw_travel_rad']:.1f} rad")
    print(json.dumps(result["summary"]))
    print(f"written to {arguments.out}")


if __name__ == "__main__":
    main()
