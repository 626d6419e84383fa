"""Benchmark: what flying an articulated vehicle costs, against the rigid vehicle's flight on
the same (Python) backend in the same run.

Arm: `specs/handover_arm.stl`'s vehicle flies a plan (``--plan``: a trajectory.parquet of
`stlmission plan specs/handover_arm.stl`; default the stand-in `swinging_arm_plan`: the base
holding its start while the arm swings). Baseline: `specs/handover.stl`'s rigid vehicle flies
its stand-in plan (the example path recorded, as the runtime tests do) with ``[plant]
backend = "python"``, the implementation the arm's stepper mirrors. Interleaved repeats;
figures are medians of CPU time (``time.process_time``, the loaded machine's queue left
out) and wall time per simulated second, the real-time factors, and the ratio arm / rigid.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.ndimage import gaussian_filter1d

from benchmarks.figures import RESULTS, Checks, finish
from stlmission.mission import load_mission
from stlmission.runtime.config import load_runtime_config
from stlmission.runtime.simulate import record_reference, simulate
from tests.support.arm_plan import swinging_arm_plan

ROOT = Path(__file__).resolve().parents[1]
OUT = RESULTS / "arm_flight.json"


def _flights(plan_path: Path | None):
    """(mission, plan) of the arm and of the rigid baseline."""
    config = load_runtime_config()
    arm = load_mission(ROOT / "specs" / "handover_arm.stl").compiled
    arm_plan = (pd.read_parquet(plan_path) if plan_path is not None
                else swinging_arm_plan(arm))
    rigid = load_mission(ROOT / "specs" / "handover.stl").compiled
    table = pd.read_csv(ROOT / "specs" / "examples" / "handover_trajectory.csv")
    table["yaw"] = gaussian_filter1d(np.unwrap(table["yaw"]), 5, mode="nearest")
    rigid_plan = record_reference(rigid, table, config)
    return {"arm": (arm, arm_plan), "rigid": (rigid, rigid_plan)}


def run(repeats: int, plan_path: Path | None, out: Path = OUT) -> dict:
    """Flies each ``repeats`` times, interleaved; writes and returns the figures."""
    config = load_runtime_config().replace(plant={"backend": "python"})
    flights = _flights(plan_path)
    cpu: dict[str, list[float]] = {kind: [] for kind in flights}
    wall: dict[str, list[float]] = {kind: [] for kind in flights}
    flown: dict[str, float] = {}
    summaries: dict[str, dict] = {}
    for _ in range(repeats):
        for kind, (mission, plan) in flights.items():
            started, clock = time.process_time(), time.perf_counter()
            flight = simulate(mission, plan, None, 0, config, replan=False)
            cpu[kind].append(time.process_time() - started)
            wall[kind].append(time.perf_counter() - clock)
            flown[kind] = float(flight.table["t"].iloc[-1] - flight.table["t"].iloc[0])
            summaries[kind] = flight.summary
    figures: dict = {"repeats": repeats, "plan": str(plan_path or "swinging_arm_plan"),
                     "load_average_1min": os.getloadavg()[0]}
    for kind in flights:
        figures[kind] = {
            "simulated_s": flown[kind],
            "cpu_s_median": statistics.median(cpu[kind]),
            "wall_s_median": statistics.median(wall[kind]),
            "cpu_per_simulated_s": statistics.median(cpu[kind]) / flown[kind],
            "real_time_factor_cpu": flown[kind] / statistics.median(cpu[kind]),
            "real_time_factor_wall": flown[kind] / statistics.median(wall[kind]),
            "tracking_error_max_m": summaries[kind]["tracking_error_max"],
            "mission_robustness": summaries[kind]["mission_robustness"],
        }
    figures["arm"]["joint_tracking_error_max_rad"] = summaries["arm"]["joint_tracking_error_max"]
    figures["cpu_ratio_arm_to_rigid"] = (figures["arm"]["cpu_per_simulated_s"]
                                         / figures["rigid"]["cpu_per_simulated_s"])
    checks = Checks()
    for kind in flights:
        checks.require(f"{kind}_completed", summaries[kind]["status"] == "completed",
                       str(summaries[kind]["reason"]))
    return finish(out, figures, checks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--plan", type=Path, default=None,
                        help="trajectory.parquet of the arm mission (default: a stand-in)")
    args = parser.parse_args()
    result = run(args.repeats, args.plan)
    for kind in ("arm", "rigid"):
        r = result[kind]
        print(f"{kind:5}: {r['simulated_s']:.1f} s flown, CPU {r['cpu_s_median']:.2f} s "
              f"(real-time factor {r['real_time_factor_cpu']:.1f} CPU, "
              f"{r['real_time_factor_wall']:.1f} wall), tracking error max "
              f"{r['tracking_error_max_m'] * 1e3:.2f} mm")
    print(f"CPU per simulated second, arm / rigid: {result['cpu_ratio_arm_to_rigid']:.2f} "
          f"(load average {result['load_average_1min']:.1f}); wrote {OUT}")


if __name__ == "__main__":
    main()
