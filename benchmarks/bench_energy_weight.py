"""Benchmark: the paper's energy-aware comparison, w = 0.5 against w = 0 (approach left).

Per weight: verified robustness, success, normalised energy (1 = hovering the whole
horizon), peak rotor speed [Hz], peak speed [m/s], path length [m] and planning time [s].
The paper finds the energy-aware plan smoother and lower in peak rotor speed.
Run: python -m benchmarks.bench_energy_weight [--approach left]
(writes benchmarks/results/energy_weight.json)
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from benchmarks.figures import write_figures
from stlmission.mission import load_mission

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "energy_weight.json"
WEIGHTS = (0.5, 0.0)


def run(approach: str = "left", out: Path = RESULTS) -> dict:
    mission = load_mission(ROOT / "specs" / "handover.stl", {"approach": approach})
    rows = []
    for weight in WEIGHTS:
        plan = mission.plan(energy_weight=weight)
        rows.append({"approach": approach, "energy_weight": weight, "success": plan.success,
                     "robustness": plan.robustness,
                     "energy_normalised": plan.energy_normalised,
                     "peak_rotor_speed_hz": plan.peak_rotor_speed,
                     "peak_speed_m_s": plan.peak_speed, "path_length_m": plan.path_length,
                     "iterations": plan.iterations, "total_s": plan.total_time})
        print(json.dumps(rows[-1]))
    figures = {"rows": rows}
    write_figures(out, figures)
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--approach", default="left", choices=("left", "front", "above"))
    run(parser.parse_args().approach)


if __name__ == "__main__":
    main()
