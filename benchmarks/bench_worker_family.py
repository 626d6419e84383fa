"""Random-worker family benchmark: the planned handover flown in closed loop while the
worker steps to a random place (``[random_worker]`` of runtime.toml, seeds 0..runs-1):
how many flights complete the mission, the mission re-plan times, collisions (see
README, Benchmarks). The flights are those of `bench_replanner.fly_worker_family`.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path
from typing import Any

from benchmarks.bench_replanner import fly_worker_family
from benchmarks.figures import RESULTS, Checks, finish
from stlmission.mission import load_mission
from stlmission.runtime.config import load_runtime_config
from stlmission.runtime.simulate import recovery_problem

ROOT = Path(__file__).resolve().parents[1]
OUT = RESULTS / "worker_family.json"


def run(runs: int = 50, out: Path = OUT, overrides: dict[str, str] | None = None
        ) -> dict[str, Any]:
    """Flies ``runs`` seeds of the random-worker family and writes ``out``. Checks that
    the plan verifies and no flight collides."""
    mission = load_mission(ROOT / "specs" / "handover.stl")
    config = load_runtime_config(overrides=overrides)
    planned = mission.plan()
    problem = recovery_problem(mission.compiled, config)
    started = time.perf_counter()
    family = fly_worker_family(mission, planned.trajectory, config, problem, runs)
    result = {"overrides": dict(overrides or {}), "ranges": dict(config.random["worker"]),
              "planner_max_wall_time_s": config.worker.planner_max_wall_time,
              "plan_total_time_s": planned.total_time,
              "wall_time_s": time.perf_counter() - started, "machine": platform.platform(),
              **family}
    result["replan_time_median_ratio"] = (
        None if result["replan_time_median_s"] is None
        else result["replan_time_median_s"] / planned.total_time)
    print(json.dumps({k: v for k, v in result.items() if k != "per_run"}, indent=2))
    checks = Checks()
    checks.require("plan_verified", planned.success, planned.message)
    checks.require("no_collision", family["runs_with_collision"] == 0,
                   f"{family['runs_with_collision']} flights violated a critical predicate")
    return finish(out, result, checks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=50)
    parser.add_argument("--runtime", action="append", default=[], metavar="KEY=VALUE",
                        help="override a runtime config entry (as `stlmission simulate "
                             "--runtime`)")
    parser.add_argument("--out", type=Path, default=OUT)
    arguments = parser.parse_args()
    run(arguments.runs, arguments.out, dict(item.split("=", 1) for item in arguments.runtime))


if __name__ == "__main__":
    main()
