"""Random-worker family benchmark: the planned handover flown in closed loop while the
worker steps to a random place (``[random_worker]`` of runtime.toml, seeds 0..runs-1):
how many flights complete the mission, the mission re-plans (requested, adopted, adopted
late), their wall and CPU times, collisions, and every miss classified by cause (see
README, Benchmarks). Flights run on a process pool; each one's row is appended to a JSON
lines log as it comes (a run cut short keeps what it did).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import re
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmarks.figures import RESULTS, Checks, finish
from stlmission.mission import load_mission
from stlmission.runtime.config import load_runtime_config
from stlmission.runtime.disturbance_families import random_worker
from stlmission.runtime.mission_replanner import MissionReplanner
from stlmission.runtime.simulate import recovery_problem, simulate

ROOT = Path(__file__).resolve().parents[1]
OUT = RESULTS / "worker_family.json"
MISSES = ("no_replan", "unsatisfiable", "bound_below_kappa", "not_verified",
          "late_blend_below_kappa", "ready_after_the_end", "adopted_flown_short",
          "collision", "diverged")
# the planner's sentence when the start and the flown prefix cannot reach kappa
BOUND = re.compile(r"bound the robustness by (-?[0-9.]+) < kappa")


def miss_cause(row: dict[str, Any]) -> str:
    """Why a flight that did not complete missed (``MISSES``), from its row: it diverged or
    collided; none was asked for; its last re-plan was adopted yet the flight fell short of
    kappa; or why the last was refused: the flown prefix (with the t_c look-ahead) bounds
    every continuation's robustness by <= 0 (unsatisfiable) or below kappa; the NLP found
    no verified plan; ready late, the plan blended in where it could be adopted missed
    kappa; or ready after the mission's end."""
    if row["status"] != "completed":
        return "diverged"
    if row["collisions"]:
        return "collision"
    statuses = row["statuses"]
    if not statuses:
        return "no_replan"
    reason = row["reasons"][-1]
    if statuses[-1] == "adopted":
        return "adopted_flown_short"
    if statuses[-1] == "too late":
        return "ready_after_the_end" if "after the mission's last" in reason \
            else "late_blend_below_kappa"
    bound = BOUND.search(reason)
    if bound is None:
        return "not_verified"
    return "unsatisfiable" if float(bound.group(1)) <= 0.0 else "bound_below_kappa"


_WORKER: dict[str, Any] = {}


class InstantReplanner(MissionReplanner):
    """The real mission re-planner charged no time on either budget clock: what the family
    would do if a re-plan were ready at its junction (the bound that faster re-plans
    approach; a diagnostic, ``--instant``)."""

    def solve(self, *args, **kwargs):
        result = super().solve(*args, **kwargs)
        return dataclasses.replace(result, solve_time=0.0, cpu_time=0.0)


def _init(plan_path: str, overrides: dict[str, str], instant: bool) -> None:
    """Per pool process: the mission, the config, the plan (from ``plan_path``), the
    recovery problem and (``instant``) the instant mission re-planner, built once."""
    mission = load_mission(ROOT / "specs" / "handover.stl")
    config = load_runtime_config(overrides=overrides)
    _WORKER.update(mission=mission, config=config, plan=pd.read_parquet(plan_path),
                   problem=recovery_problem(mission.compiled, config),
                   replanner=InstantReplanner(mission.compiled, config.worker)
                   if instant else None)


def fly_seed(seed: int) -> dict[str, Any]:
    """One flight of the family (in a pool worker): its row."""
    mission, config = _WORKER["mission"], _WORKER["config"]
    worker = random_worker(seed, ranges=config.random["worker"])
    started, cpu = time.perf_counter(), time.process_time()
    flight = simulate(mission.compiled, _WORKER["plan"], worker, seed, config,
                      replanner=_WORKER["problem"], mission_replanner=_WORKER["replanner"])
    replans = [e for e in flight.events if e.kind == "mission"]
    move = worker.workers[0]
    summary = flight.summary
    kappa = mission.compiled.plan.kappa
    row = {"seed": seed, "offset_m": float(np.linalg.norm(move.offset)), "yaw_rad": move.yaw,
           "start_s": move.start, "status": summary["status"],
           "mission_robustness": summary["mission_robustness"],
           "collisions": int(summary["collisions"]),
           "statuses": [e.status for e in replans],
           "reasons": [e.fallback_reason for e in replans],
           "replan_robustness": [e.robustness for e in replans],
           "solve_time_s": [e.solve_time for e in replans],
           "cpu_time_s": [e.cpu_time for e in replans],
           "requested_at_s": [e.time for e in replans],
           "junction_s": [e.t_junction for e in replans],
           "adopted_at_s": [e.t_start if e.status == "adopted" else None for e in replans],
           "flight_wall_s": time.perf_counter() - started,
           "flight_cpu_s": time.process_time() - cpu}
    row["completed"] = bool(row["status"] == "completed" and row["collisions"] == 0
                            and row["mission_robustness"] >= kappa - 1e-9)
    row["miss"] = "" if row["completed"] else miss_cause(row)
    return row


def family_figures(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Counts, re-plan times [s] (median, max; wall and CPU) and the misses by cause."""
    requested = [(r, i) for r in rows for i, s in enumerate(r["statuses"])
                 if s != "monitor only"]
    wall = np.array([r["solve_time_s"][i] for r, i in requested])
    cpu = np.array([r["cpu_time_s"][i] for r, i in requested])
    adopted = [(r, i) for r, i in requested if r["statuses"][i] == "adopted"]
    late = [(r, i) for r, i in adopted if r["adopted_at_s"][i] > r["junction_s"][i] + 1e-9]

    def stat(values: np.ndarray, how) -> float | None:
        return float(how(values)) if values.size else None

    return {
        "runs": len(rows),
        "completed_runs": sum(r["completed"] for r in rows),
        "runs_with_collision": sum(r["collisions"] > 0 for r in rows),
        "mission_replans": len(requested),
        "adopted_replans": len(adopted),
        "adopted_late": len(late),
        "adoption_delay_median_s": stat(np.array(
            [r["adopted_at_s"][i] - r["junction_s"][i] for r, i in adopted]), np.median),
        "replan_time_median_s": stat(wall, np.median),
        "replan_time_max_s": stat(wall, np.max),
        "replan_cpu_median_s": stat(cpu, np.median),
        "replan_cpu_max_s": stat(cpu, np.max),
        "misses": dict(Counter(r["miss"] for r in rows if not r["completed"])),
        "statuses": dict(Counter(s for r in rows for s in r["statuses"])),
    }


def run(runs: int = 50, out: Path = OUT, overrides: dict[str, str] | None = None,
        workers: int = 2, log: Path | None = None, instant: bool = False) -> dict[str, Any]:
    """Flies ``runs`` seeds of the random-worker family on ``workers`` processes and
    writes ``out``; ``instant``: re-plans charged no time (`InstantReplanner`). Checks that
    the plan verifies and no flight collides."""
    overrides = dict(overrides or {})
    mission = load_mission(ROOT / "specs" / "handover.stl")
    config = load_runtime_config(overrides=overrides)
    planned = mission.plan()
    plan_path = out.parent / "worker_family_plan.parquet"
    planned.trajectory.to_parquet(plan_path)
    started = time.perf_counter()
    rows: list[dict[str, Any]] = []
    if log is not None:
        log.parent.mkdir(parents=True, exist_ok=True)
        log.write_text("")
    try:
        with ProcessPoolExecutor(workers, initializer=_init,
                                 initargs=(str(plan_path), overrides, instant)) as pool:
            for row in pool.map(fly_seed, range(runs)):
                rows.append(row)
                print(f"worker seed {row['seed']:2d}: {row['offset_m']:.2f} m, "
                      f"{np.degrees(row['yaw_rad']):5.1f} deg at {row['start_s']:4.1f} s: "
                      f"{row['statuses']} robustness {row['mission_robustness']:.3f} "
                      f"{row['miss'] or 'completed'}", flush=True)
                if log is not None:
                    with log.open("a") as stream:
                        stream.write(json.dumps(row) + "\n")
    finally:
        plan_path.unlink(missing_ok=True)
    result = {"overrides": overrides, "instant": instant,
              "ranges": dict(config.random["worker"]),
              "budget_clock": config.replanner.budget_clock, "t_c_s": config.worker.t_c,
              "planner_max_wall_time_s": config.worker.planner_max_wall_time,
              "plan_total_time_s": planned.total_time, "workers": workers,
              "wall_time_s": time.perf_counter() - started, "machine": platform.platform(),
              "load_average_1min_at_end": os.getloadavg()[0],
              **family_figures(rows), "per_run": rows}
    result["replan_time_median_ratio"] = (
        None if result["replan_time_median_s"] is None
        else result["replan_time_median_s"] / planned.total_time)
    print(json.dumps({k: v for k, v in result.items() if k != "per_run"}, indent=2))
    checks = Checks()
    checks.require("plan_verified", planned.success, planned.message)
    checks.require("no_collision", result["runs_with_collision"] == 0,
                   f"{result['runs_with_collision']} flights violated a critical predicate")
    return finish(out, result, checks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=50)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--runtime", action="append", default=[], metavar="KEY=VALUE",
                        help="override a runtime config entry (as `stlmission simulate "
                             "--runtime`), e.g. replanner.budget_clock=cpu")
    parser.add_argument("--log", type=Path, default=None, help="a JSON line per flight")
    parser.add_argument("--instant", action="store_true",
                        help="charge the re-plans no time (adopted at their junction)")
    parser.add_argument("--out", type=Path, default=OUT)
    arguments = parser.parse_args()
    run(arguments.runs, arguments.out, dict(item.split("=", 1) for item in arguments.runtime),
        arguments.workers, arguments.log, arguments.instant)


if __name__ == "__main__":
    main()
