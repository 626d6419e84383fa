"""Benchmark: the arm mission's flight when the worker moves, with the mission re-planned in
flight (`arm_track.ArmTrack`) and with the plan flown on, against where the worker really
stood.

`specs/handover_arm.stl` is planned once (or ``--plan``: a trajectory.parquet of `stlmission
plan specs/handover_arm.stl`); each move (`MOVES`: the worker's frame shifted and turned,
starting at 0.5 s over 0.5 s, seen at the check at 1 s) is flown with the default runtime
config (``[worker] t_c = 0.4 s``, wall clock) and with ``t_c = 3 s`` on the CPU clock (the
re-plan joins at 4 s), and once with re-planning off. The figures per flight: the re-plan's status,
junction and adoption time, its solve's wall and CPU time, its verified robustness, and the
flown mission robustness with and without it.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import pandas as pd

from benchmarks.figures import RESULTS, Checks, finish
from stlmission.mission import load_mission
from stlmission.runtime.config import load_runtime_config
from stlmission.runtime.disturbances import Disturbances, WorkerMove
from stlmission.runtime.simulate import simulate

ROOT = Path(__file__).resolve().parents[1]
OUT = RESULTS / "arm_worker_moves.json"
# (label, offset [m] world, yaw [rad]); the worker faces +x, +y on their left
MOVES = (("0.2 m right", (0.0, -0.2, 0.0), 0.0),
         ("0.15 m ahead, 0.15 m right", (0.15, -0.15, 0.0), 0.0),
         ("0.2 m ahead", (0.2, 0.0, 0.0), 0.0),
         ("0.15 m left, 0.1 rad", (0.0, 0.15, 0.0), 0.1),
         ("0.2 m left, 0.15 rad", (0.0, 0.2, 0.0), 0.15),
         ("turned 0.3 rad", (0.0, 0.0, 0.0), 0.3))
# runtime sections replaced per config (the CLI's --runtime worker.t_c=3
# --runtime replanner.budget_clock=cpu for the second)
CONFIGS = {"t_c 0.4 s wall (default)": {},
           "t_c 3 s cpu": {"worker": {"t_c": 3.0}, "replanner": {"budget_clock": "cpu"}}}


def run(plan_path: Path | None, out: Path = OUT) -> dict:
    """Flies every move under every config and without re-planning; writes the figures."""
    mission = load_mission(ROOT / "specs" / "handover_arm.stl")
    if plan_path is not None:
        table = pd.read_parquet(plan_path)
        plan_robustness = float(mission.robustness(table))
    else:
        plan = mission.plan()
        table, plan_robustness = plan.trajectory, plan.robustness
    kappa = mission.compiled.plan.kappa
    checks = Checks()
    rows = []
    for label, offset, yaw in MOVES:
        moved = Disturbances(workers=[WorkerMove("operator", 0.5, offset, yaw, 0.5)],
                             sources=[label])
        flown_on = simulate(mission.compiled, table, moved, 0, load_runtime_config(),
                            replan=False)
        for name, sections in CONFIGS.items():
            config = load_runtime_config().replace(**sections)
            clock = time.perf_counter()
            flight = simulate(mission.compiled, table, moved, 0, config)
            wall = time.perf_counter() - clock
            [event] = [e for e in flight.events if e.kind == "mission"]
            checks.require(f"{label}, {name}: completed",
                           flight.summary["status"] == "completed", flight.summary["reason"])
            if event.status == "adopted":
                checks.require(f"{label}, {name}: the adopted re-plan verified",
                               event.robustness >= kappa - 1e-6, f"{event.robustness:.4f}")
            rows.append({"move": label, "config": name, "status": event.status,
                         "junction_s": event.t_junction, "adopted_at_s": event.t_start,
                         "solve_wall_s": event.solve_time, "solve_cpu_s": event.cpu_time,
                         "replan_robustness": event.robustness,
                         "flown_robustness": flight.summary["mission_robustness"],
                         "flown_robustness_plan_flown_on":
                             flown_on.summary["mission_robustness"],
                         "flight_wall_s": wall, "why_not": event.fallback_reason})
            print(f"{label:28} {name:24} {event.status:13} solve {event.solve_time:6.2f} s  "
                  f"flown {flight.summary['mission_robustness']:.4f} (plan flown on "
                  f"{flown_on.summary['mission_robustness']:.4f})", flush=True)
    figures = {"plan": str(plan_path or "planned here"), "plan_robustness": plan_robustness,
               "kappa": kappa, "load_average_1min": os.getloadavg()[0], "flights": rows}
    return finish(out, figures, checks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plan", type=Path, default=None,
                        help="trajectory.parquet of the arm mission (default: planned here)")
    args = parser.parse_args()
    run(args.plan)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
