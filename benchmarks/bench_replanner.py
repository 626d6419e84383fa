"""Replanner benchmark: 50 seeded random gusts on the handover mission.

For each seed, one gust from `runtime.disturbances.random_gusts(seed)` (ranges in
``specs/runtime.toml`` [random_gusts]) hits the vehicle flying the handover plan
(``Mission.plan()`` when the planner is available, else the example path flown by the
controller and recorded, `runtime.simulate.record_reference`). Reports how many flights
triggered, how many recovered, collisions, and the recovery solve-time percentiles against
the targets (median <= 50 ms, max <= 200 ms) and the paper (0.745 s, 2.65 s).

A run *recovered* when every trigger was solved within t_c (no fallback) and the replanned
segment keeps rho_hat_crit >= kappa_crit at every step after t_0 (``recovered_runs``). A
recovery that starts below kappa_crit cannot meet that at the first steps (the vehicle
cannot jump); the problem lets its margin climb back within ``margin_ramp_time`` (see
`runtime.replanner`), so ``recovered_runs_after_ramp`` counts runs whose every trigger was
solved within t_c and whose segments keep rho_hat_crit >= kappa_crit from t_0 +
margin_ramp_time on, and ``triggers_starting_below_kappa`` says how many triggers started
below it (predicted state at t_0).

Run: ``.venv/bin/python -m benchmarks.bench_replanner [--runs 50] [--set KEY=VALUE ...]
[--out FILE]``; writes ``benchmarks/results/replanner.json`` by default. ``--set`` overrides
``specs/runtime.toml`` like ``stlmission simulate --set``, e.g. ``--set
replanner.solver=ipopt`` to measure another solver.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np
import pandas as pd

from benchmarks.figures import write_figures
from stlmission.mission import load_mission
from stlmission.runtime.config import load_runtime_config
from stlmission.runtime.disturbances import random_gusts
from stlmission.runtime.monitor import CriticalSet
from stlmission.runtime.simulate import record_reference, recovery_problem, simulate

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "replanner.json"
TARGET_MEDIAN_S = 0.050
TARGET_MAX_S = 0.200
PAPER_MEDIAN_S = 0.745
PAPER_MAX_S = 2.65


def nominal_plan(mission) -> tuple[pd.DataFrame, str]:
    """The plan to fly and where it came from."""
    if hasattr(mission, "plan"):
        try:
            return mission.plan().trajectory, "Mission.plan()"
        except Exception as error:  # the planner is still being finished
            print(f"Mission.plan() failed ({error}); using the recorded example path")
    from scipy.ndimage import gaussian_filter1d

    table = pd.read_csv(ROOT / "specs" / "examples" / "handover_trajectory.csv")
    table["yaw"] = gaussian_filter1d(np.unwrap(table["yaw"]), 5, mode="nearest")
    return record_reference(mission, table), "recorded example path"


def _least_margin_after(segment, t_from: float, critical: CriticalSet, frames) -> float:
    """Least rho_hat_crit [m] of a replanned segment's states at or after ``t_from`` [s]."""
    later = segment.states[segment.times >= t_from - 1e-9, 0:3]
    return float(critical.margins_along(later, frames).min()) if len(later) else float("inf")


def run(runs: int = 50, out: Path = RESULTS,
        overrides: dict[str, str] | None = None) -> dict:
    """Runs the benchmark with ``overrides`` of the runtime config and writes ``out``."""
    mission = load_mission(ROOT / "specs" / "handover.stl")
    config = load_runtime_config(overrides=overrides)
    plan, source = nominal_plan(mission)
    started = time.perf_counter()
    problem = recovery_problem(mission, config)
    build = time.perf_counter() - started
    kappa = config.monitor.kappa_crit
    critical, frames = CriticalSet.from_mission(mission), mission.frame_poses()
    ramp = config.replanner.margin_ramp_time
    solve_times: list[float] = []
    iterations: list[int] = []
    rows: list[dict] = []
    for seed in range(runs):
        flight = simulate(mission, plan, random_gusts(seed, 1, config.random["gusts"]), seed,
                          config, replanner=problem)
        events = [e for e in flight.events if e.status != "monitor only"]
        solve_times += [e.solve_time for e in events]
        iterations += [e.iterations for e in events]
        recovered = all(not e.fallback and e.rho_hat_after >= kappa - 1e-6 for e in events)
        after_ramp = all(not e.fallback and _least_margin_after(
            flight.recoveries[e.index], e.t_start + ramp, critical, frames) >= kappa - 1e-6
            for e in events)
        rows.append({"seed": seed, "triggers": len(events), "recovered": recovered,
                     "recovered_after_ramp": after_ramp,
                     "starting_below_kappa": sum(e.rho_hat_predicted < kappa for e in events),
                     "fallbacks": sum(e.fallback for e in events),
                     "collisions": flight.summary["collisions"],
                     "min_rho_hat": flight.summary["min_rho_hat"]})
        print(f"seed {seed:2d}: {len(events)} triggers, recovered={recovered} "
              f"(after ramp {after_ramp}), "
              f"collisions={flight.summary['collisions']}, "
              f"min rho_hat {flight.summary['min_rho_hat']:.3f} m")
    times = np.array(solve_times)
    triggered = [r for r in rows if r["triggers"]]
    result = {
        "runs": runs,
        "plan": source,
        "build_time_s": build,
        "overrides": dict(overrides or {}),
        "solver": config.replanner.solver,
        "qpsol": config.replanner.qpsol if config.replanner.solver == "sqpmethod" else None,
        "compiled_dynamics": problem.compiled,
        "triggered_runs": len(triggered),
        "recovered_runs": sum(r["recovered"] for r in triggered),
        "recovered_runs_after_ramp": sum(r["recovered_after_ramp"] for r in triggered),
        "triggers_starting_below_kappa": sum(r["starting_below_kappa"] for r in rows),
        "runs_with_collision": sum(r["collisions"] > 0 for r in rows),
        "solves": int(times.size),
        "solve_time_median_s": float(np.median(times)) if times.size else None,
        "solve_time_p90_s": float(np.percentile(times, 90)) if times.size else None,
        "solve_time_max_s": float(times.max()) if times.size else None,
        "iterations_median": float(np.median(iterations)) if iterations else None,
        "target_median_s": TARGET_MEDIAN_S,
        "target_max_s": TARGET_MAX_S,
        "paper_median_s": PAPER_MEDIAN_S,
        "paper_max_s": PAPER_MAX_S,
        "machine": platform.platform(),
        "per_run": rows,
    }
    result["meets_targets"] = bool(times.size and result["solve_time_median_s"] <= TARGET_MEDIAN_S
                                   and result["solve_time_max_s"] <= TARGET_MAX_S)
    write_figures(out, result)
    print(json.dumps({k: v for k, v in result.items() if k != "per_run"}, indent=2))
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=50)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a runtime config entry, e.g. replanner.solver=ipopt")
    parser.add_argument("--out", type=Path, default=RESULTS)
    arguments = parser.parse_args()
    settings = dict(item.split("=", 1) for item in arguments.set)
    run(arguments.runs, arguments.out, settings)
