"""Benchmark: the paper's energy-aware comparison, the handover planned with energy weight
w = 0.5 against w = 0 (see README, Benchmarks)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from benchmarks.figures import RESULTS, Checks, finish
from stlmission.mission import load_mission

ROOT = Path(__file__).resolve().parents[1]
OUT = RESULTS / "energy_weight.json"
WEIGHTS = (0.5, 0.0)
# verified robustness may sit this far below kappa and still meet it (IPOPT's tolerance)
KAPPA_TOLERANCE = 1e-6


def run(approach: str = "left", out: Path = OUT) -> dict:
    """Per weight: verified robustness, normalised energy (1 = hovering the whole horizon),
    peak rotor speed [Hz], peak speed [m/s], path length [m], planning time [s]; checks
    both plans succeed at verified robustness >= kappa."""
    mission = load_mission(ROOT / "specs" / "handover.stl", {"approach": approach})
    rows = []
    for weight in WEIGHTS:
        plan = mission.plan(energy_weight=weight)
        rows.append({"approach": approach, "energy_weight": weight, "success": plan.success,
                     "robustness": plan.robustness, "kappa": plan.kappa,
                     "energy_normalised": plan.energy_normalised,
                     "peak_rotor_speed_hz": plan.peak_rotor_speed,
                     "peak_speed_m_s": plan.peak_speed, "path_length_m": plan.path_length,
                     "iterations": plan.iterations, "total_s": plan.total_time})
        print(json.dumps(rows[-1]))
    checks = Checks()
    checks.require("every_plan_verified_at_least_kappa", all(
        r["success"] and r["robustness"] >= r["kappa"] - KAPPA_TOLERANCE for r in rows),
        "a plan failed or verified below kappa")
    return finish(out, {"rows": rows}, checks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--approach", default="left", choices=("left", "front", "above"))
    parser.add_argument("--out", type=Path, default=OUT)
    arguments = parser.parse_args()
    run(arguments.approach, arguments.out)


if __name__ == "__main__":
    main()
