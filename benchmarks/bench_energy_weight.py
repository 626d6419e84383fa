"""Benchmark: the paper's energy-aware comparison, the handover planned with energy weight
w = 0.5 against w = 0, on both methods (exact, and the paper's smooth one), with the
transient figures that show smoothness (see README, Benchmarks)."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from benchmarks.figures import RESULTS, Checks, finish
from stlmission.compiler.planning.options import PlannerOptions
from stlmission.compiler.planning.transients import transients
from stlmission.mission import load_mission

ROOT = Path(__file__).resolve().parents[1]
OUT = RESULTS / "energy_weight.json"
METHODS = ("exact", "smooth")
WEIGHTS = (0.5, 0.0)
# verified robustness may sit this far below kappa and still meet it (IPOPT's tolerance)
KAPPA_TOLERANCE = 1e-6


def run(approach: str = "left", methods: tuple[str, ...] = METHODS, out: Path = OUT) -> dict:
    """Per method and weight: verified exact robustness, smooth robustness, whether each
    meets kappa, normalised energy (1 = hovering the whole horizon), peak rotor speed [Hz],
    peak speed [m/s], path length [m], the transient figures
    (`compiler.planning.transients`), iterations and planning time [s]. w = 0 is planned
    with the planner's tie-break energy weight (recorded). Checks: every exact plan
    verifies at robustness >= kappa; every figure is finite."""
    mission = load_mission(ROOT / "specs" / "handover.stl", {"approach": approach})
    tie_break = PlannerOptions().tie_break_weight
    rows = []
    for method in methods:
        for weight in WEIGHTS:
            plan = mission.plan(method=method, energy_weight=weight)
            applied_tie_break = plan.options.get("tie_break_weight", tie_break)
            row = {"approach": approach, "method": method, "energy_weight": weight,
                   "objective_energy_weight": max(weight, applied_tie_break),
                   "success": plan.success, "kappa": plan.kappa,
                   "robustness": plan.robustness,
                   "smooth_robustness": plan.smooth_robustness,
                   "verified_at_least_kappa":
                       plan.success and plan.robustness >= plan.kappa - KAPPA_TOLERANCE,
                   "smooth_at_least_kappa": plan.smooth_robustness >= plan.kappa,
                   "energy_normalised": plan.energy_normalised,
                   "peak_rotor_speed_hz": plan.peak_rotor_speed,
                   "peak_speed_m_s": plan.peak_speed, "path_length_m": plan.path_length,
                   **transients(plan.trajectory).as_dict(),
                   "iterations": plan.iterations, "total_s": plan.total_time}
            rows.append(row)
            print(json.dumps(row))
    checks = Checks()
    checks.require("exact_plans_verified_at_least_kappa", all(
        r["verified_at_least_kappa"] for r in rows if r["method"] == "exact"),
        "an exact plan failed or verified below kappa")
    checks.require("figures_finite", all(
        math.isfinite(value) for r in rows for value in r.values()
        if isinstance(value, float)), "a plan has a figure that is not finite")
    return finish(out, {"tie_break_weight": tie_break, "rows": rows}, checks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--approach", default="left", choices=("left", "front", "above"))
    parser.add_argument("--method", action="append", choices=METHODS,
                        help="plan only this method (repeatable; default: both)")
    parser.add_argument("--out", type=Path, default=OUT)
    arguments = parser.parse_args()
    run(arguments.approach, tuple(arguments.method or METHODS), arguments.out)


if __name__ == "__main__":
    main()
