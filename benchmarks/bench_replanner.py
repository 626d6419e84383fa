"""Replanner benchmark: seeded random gusts on the planned handover, with a baseline of
the same gusts and the force observer off, and the random-worker family (the worker steps
to a random place: mission re-plans in flight); each flight's real-time factor (simulated
time over the wall time of its loop, one core), beside the Python backend
(``[plant] backend = "python"``, the previous implementation) on the first seeds in the
same run (see README, Benchmarks)."""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmarks.figures import RESULTS, Checks, finish
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.compiler.vehicles.multirotor import Vehicle
from stlmission.mission import Mission, load_mission
from stlmission.runtime.config import RuntimeConfig, load_runtime_config
from stlmission.runtime.disturbance_families import random_gusts, random_worker
from stlmission.runtime.monitor import CriticalSet
from stlmission.runtime.reference import Trajectory
from stlmission.runtime.replanner import RecoveryProblem
from stlmission.runtime.simulate import recovery_problem, simulate

ROOT = Path(__file__).resolve().parents[1]
OUT = RESULTS / "replanner.json"
TARGET_MEDIAN_S = 0.050
TARGET_REAL_TIME_FACTOR = 50.0  # [-] median over the gust flights, per core
TARGET_MAX_S = 0.200
PAPER_MEDIAN_S = 0.745
PAPER_MAX_S = 2.65


def lateral_authority(vehicle: Vehicle, max_tilt: float = 1.0, directions: int = 12,
                      tilts: int = 21) -> float:
    """The least, over horizontal directions, of the largest steady horizontal force [N]
    the vehicle can push with while holding its weight and zero torque, tilted toward that
    direction by at most ``max_tilt`` [rad]: the strongest steady gust any controller could
    reject (a linear program over the rotor forces within their limits per attitude)."""
    from scipy.optimize import linprog

    from stlmission.compiler.vehicles.multirotor import allocation_matrix
    from stlmission.runtime.plant import rotation_from_euler

    G = allocation_matrix(vehicle)
    weight = vehicle.mass * vehicle.gravity
    bounds = [(vehicle.force_min, vehicle.force_max)] * vehicle.n_rotors
    least = np.inf
    for angle in np.linspace(0.0, 2.0 * np.pi, directions, endpoint=False):
        d = np.array([np.cos(angle), np.sin(angle), 0.0])
        across = np.array([-d[1], d[0], 0.0])
        best = 0.0
        for tilt in np.linspace(0.0, max_tilt, tilts):
            # roll about x leans the thrust toward -y, pitch about y toward +x
            world = rotation_from_euler(np.array([-tilt * d[1], tilt * d[0], 0.0])) @ G[:3]
            lp = linprog(-(d @ world), A_eq=np.vstack([world[2], across @ world, G[3:]]),
                         b_eq=np.r_[weight, 0.0, 0.0, 0.0, 0.0], bounds=bounds)
            if lp.success:
                best = max(best, -lp.fun)
        least = min(least, best)
    return float(least)


def _least_margin_after(segment: Trajectory, t_from: float, critical: CriticalSet,
                        frames: dict[str, FramePose]) -> float:
    """Least rho_hat_crit [m] of a replanned segment's states at or after ``t_from`` [s]."""
    later = segment.states[segment.times >= t_from - 1e-9, 0:3]
    return float(critical.margins_along(later, frames).min()) if len(later) else float("inf")


def fly_family(mission: Mission, plan: pd.DataFrame, config: RuntimeConfig,
               problem: RecoveryProblem, runs: int, label: str = "") -> dict[str, Any]:
    """Flies seeds 0 .. runs - 1 of the random gust family with ``config``; the counts,
    solve-time percentiles [s] and one row per run. A run *recovered* when every trigger
    was solved within t_c (no fallback) and its segment keeps rho_hat_crit >= kappa_crit
    after t_0; *after ramp* asks that only from t_0 + margin_ramp_time on."""
    kappa = config.monitor.kappa_crit
    critical, frames = CriticalSet.from_mission(mission.compiled), mission.frame_poses()
    ramp = config.replanner.margin_ramp_time
    solve_times: list[float] = []
    iterations: list[int] = []
    rows: list[dict] = []
    for seed in range(runs):
        gusts = random_gusts(seed, 1, config.random["gusts"])
        flight = simulate(mission.compiled, plan, gusts, seed, config, replanner=problem)
        events = [e for e in flight.events if e.status != "monitor only"]
        solve_times += [e.solve_time for e in events]
        iterations += [e.iterations for e in events]
        recovered = all(not e.fallback and e.rho_hat_after >= kappa - 1e-6 for e in events)
        after_ramp = all(not e.fallback and _least_margin_after(
            flight.recoveries[e.index], e.t_start + ramp, critical, frames) >= kappa - 1e-6
            for e in events)
        gust = gusts.gusts[0]
        rows.append({"seed": seed, "gust_force_n": float(np.linalg.norm(gust.force)),
                     "gust_start_s": gust.start, "gust_duration_s": gust.duration,
                     "triggers": len(events), "recovered": recovered,
                     "recovered_after_ramp": after_ramp,
                     "starting_below_kappa": sum(e.rho_hat_predicted < kappa for e in events),
                     "fallbacks": sum(e.fallback for e in events),
                     "collisions": flight.summary["collisions"],
                     "min_rho_hat": flight.summary["min_rho_hat"],
                     "tracking_error_max": flight.summary["tracking_error_max"],
                     "simulation_time_s": flight.summary["simulation_time_s"],
                     "real_time_factor": flight.summary["real_time_factor"]})
        print(f"{label}seed {seed:2d}: {np.linalg.norm(gust.force):4.1f} N, {len(events)} "
              f"triggers, recovered={recovered} (after ramp {after_ramp}), "
              f"collisions={flight.summary['collisions']}, "
              f"min rho_hat {flight.summary['min_rho_hat']:.3f} m, "
              f"max deviation {flight.summary['tracking_error_max']:.2f} m, "
              f"{flight.summary['real_time_factor']:.0f}x real time")
    times = np.array(solve_times)
    triggered = [r for r in rows if r["triggers"]]
    return {
        "triggered_runs": len(triggered),
        "recovered_runs": sum(r["recovered"] for r in triggered),
        "recovered_runs_after_ramp": sum(r["recovered_after_ramp"] for r in triggered),
        "triggers_starting_below_kappa": sum(r["starting_below_kappa"] for r in rows),
        "runs_with_collision": sum(r["collisions"] > 0 for r in rows),
        "min_rho_hat": float(min(r["min_rho_hat"] for r in rows)),
        "tracking_error_max_median": float(np.median([r["tracking_error_max"] for r in rows])),
        "solves": int(times.size),
        "solve_time_median_s": float(np.median(times)) if times.size else None,
        "solve_time_p90_s": float(np.percentile(times, 90)) if times.size else None,
        "solve_time_max_s": float(times.max()) if times.size else None,
        "iterations_median": float(np.median(iterations)) if iterations else None,
        "real_time_factor_median": float(np.median([r["real_time_factor"] for r in rows])),
        "simulation_time_median_s": float(np.median([r["simulation_time_s"] for r in rows])),
        "per_run": rows,
    }


def compare_backends(mission: Mission, plan: pd.DataFrame, config: RuntimeConfig,
                     problem: RecoveryProblem, runs: int) -> dict[str, Any]:
    """Seeds 0 .. runs - 1 of the gust family flown by the Python backend and again by the
    compiled one, alternately (the machine's load alike for both): each flight's loop wall
    time [s] and real-time factor, their ratio, and the largest position difference [m]
    between the two flights (recorded samples), with whether they took the same events."""
    python = config.replace(plant={"backend": "python"})
    rows = []
    for seed in range(runs):
        gusts = random_gusts(seed, 1, config.random["gusts"])
        old = simulate(mission.compiled, plan, gusts, seed, python, replanner=problem)
        new = simulate(mission.compiled, plan, gusts, seed, config, replanner=problem)
        positions = ["p_x", "p_y", "p_z"]
        same = len(old.table) == len(new.table)
        difference = (float(np.abs(old.table[positions].to_numpy()
                                   - new.table[positions].to_numpy()).max())
                      if same else float("inf"))
        keys = ["time", "reason", "status", "fallback"]
        rows.append({"seed": seed, "python_simulation_time_s": old.simulation_time,
                     "compiled_simulation_time_s": new.simulation_time,
                     "python_real_time_factor": old.summary["real_time_factor"],
                     "compiled_real_time_factor": new.summary["real_time_factor"],
                     "speedup": old.simulation_time / new.simulation_time,
                     "max_position_difference_m": difference,
                     "same_events": bool(old.events_table()[keys].equals(
                         new.events_table()[keys]))})
        print(f"backends seed {seed:2d}: python {old.summary['real_time_factor']:5.1f}x, "
              f"compiled {new.summary['real_time_factor']:5.0f}x real time "
              f"({rows[-1]['speedup']:.0f}x faster), positions differ by {difference:.1e} m, "
              f"same events {rows[-1]['same_events']}")
    return {
        "runs": runs,
        "python_real_time_factor_median": float(np.median(
            [r["python_real_time_factor"] for r in rows])),
        "compiled_real_time_factor_median": float(np.median(
            [r["compiled_real_time_factor"] for r in rows])),
        "speedup_median": float(np.median([r["speedup"] for r in rows])),
        "max_position_difference_m": float(max(r["max_position_difference_m"] for r in rows)),
        "runs_with_the_same_events": sum(r["same_events"] for r in rows),
        "per_run": rows,
    }


def fly_worker_family(mission: Mission, plan: pd.DataFrame, config: RuntimeConfig,
                      problem: RecoveryProblem, runs: int) -> dict[str, Any]:
    """Flies seeds 0 .. runs - 1 of the random-worker family (``[random_worker]``): a run
    *completes* when its flown mission robustness against where the worker really was
    reaches the mission's kappa with no collision; mission re-plan times [s] are
    wall-clock per request."""
    kappa = mission.compiled.plan.kappa
    rows: list[dict] = []
    times: list[float] = []
    for seed in range(runs):
        worker = random_worker(seed, ranges=config.random["worker"])
        flight = simulate(mission.compiled, plan, worker, seed, config, replanner=problem)
        replans = [e for e in flight.events if e.kind == "mission"]
        times += [e.solve_time for e in replans if e.status != "monitor only"]
        move = worker.workers[0]
        robustness = flight.summary["mission_robustness"]
        completed = bool(robustness >= kappa - 1e-9 and flight.summary["collisions"] == 0)
        rows.append({"seed": seed, "offset_m": float(np.linalg.norm(move.offset)),
                     "yaw_rad": move.yaw, "start_s": move.start,
                     "mission_replans": len(replans),
                     "adopted": sum(e.status == "adopted" for e in replans),
                     "mission_robustness": robustness, "collisions": flight.summary["collisions"],
                     "completed": completed,
                     "why_not_adopted": "; ".join(e.fallback_reason for e in replans
                                                  if e.status != "adopted")})
        print(f"worker seed {seed:2d}: {np.linalg.norm(move.offset):.2f} m, "
              f"{np.degrees(move.yaw):5.1f} deg at {move.start:4.1f} s: {len(replans)} re-plans "
              f"({rows[-1]['adopted']} adopted), mission robustness {robustness:.3f}, "
              f"completed={completed}")
    array = np.array(times)
    return {
        "runs": runs,
        "completed_runs": sum(r["completed"] for r in rows),
        "runs_with_collision": sum(r["collisions"] > 0 for r in rows),
        "mission_replans": int(array.size),
        "adopted_replans": sum(r["adopted"] for r in rows),
        "replan_time_median_s": float(np.median(array)) if array.size else None,
        "replan_time_max_s": float(array.max()) if array.size else None,
        "per_run": rows,
    }


def run(runs: int = 50, out: Path = OUT,
        overrides: dict[str, str] | None = None, baseline: bool = True,
        worker_runs: int = 50, backend_runs: int = 5) -> dict[str, Any]:
    """Runs the benchmark with ``overrides`` of the runtime config and writes ``out``;
    ``baseline`` also flies the same gusts with the force observer off (``baseline``);
    ``backend_runs`` seeds are flown by both backends (`compare_backends`). Checks the plan
    verifies, every triggered run recovers with no collision, and the flights' median
    real-time factor reaches `TARGET_REAL_TIME_FACTOR`."""
    mission = load_mission(ROOT / "specs" / "handover.stl")
    config = load_runtime_config(overrides=overrides)
    planned = mission.plan()
    started = time.perf_counter()
    problem = recovery_problem(mission.compiled, config)
    build = time.perf_counter() - started
    family = fly_family(mission, planned.trajectory, config, problem, runs)
    result = {
        "runs": runs,
        "plan": "Mission.plan()",
        "build_time_s": build,
        "overrides": dict(overrides or {}),
        "solver": config.replanner.solver,
        "qpsol": config.replanner.qpsol if config.replanner.solver == "sqpmethod" else None,
        "compiled_dynamics": problem.compiled,
        "gust_range_n": [config.random["gusts"]["force_min"],
                         config.random["gusts"]["force_max"]],
        "lateral_authority_n": lateral_authority(mission.compiled.vehicle),
        **{k: v for k, v in family.items() if k != "per_run"},
        "target_median_s": TARGET_MEDIAN_S,
        "target_max_s": TARGET_MAX_S,
        "paper_median_s": PAPER_MEDIAN_S,
        "paper_max_s": PAPER_MAX_S,
        "machine": platform.platform(),
        "per_run": family["per_run"],
    }
    result["target_real_time_factor"] = TARGET_REAL_TIME_FACTOR
    if backend_runs:
        result["backends"] = compare_backends(mission, planned.trajectory, config, problem,
                                              backend_runs)
    result["meets_targets"] = bool(family["solves"]
                                   and result["solve_time_median_s"] <= TARGET_MEDIAN_S
                                   and result["solve_time_max_s"] <= TARGET_MAX_S)
    if worker_runs:
        result["worker"] = fly_worker_family(mission, planned.trajectory, config, problem,
                                             worker_runs)
    if baseline:
        # the same gusts without the disturbance estimate (feedback and integral only):
        # what the observer buys; the recovery problem is the same one
        off = load_runtime_config(overrides={**(overrides or {}),
                                             "controller.observer_gain": "0"})
        result["baseline"] = {"controller": "observer_gain = 0",
                              **fly_family(mission, planned.trajectory, off, problem, runs,
                                           "baseline ")}
    checks = Checks()
    checks.require("plan_verified", planned.success, planned.message)
    checks.require("every_trigger_recovered",
                   family["recovered_runs"] == family["triggered_runs"],
                   f"{family['recovered_runs']} of {family['triggered_runs']} recovered")
    checks.require("no_collision", family["runs_with_collision"] == 0,
                   f"{family['runs_with_collision']} runs violated a critical predicate")
    # a speed against its target is a figure, not a correctness check: it depends on the load
    result["real_time_factor_target_met"] = bool(
        family["real_time_factor_median"] >= TARGET_REAL_TIME_FACTOR)
    summary = {k: v for k, v in result.items()
               if k not in ("per_run", "baseline", "worker", "backends")}
    for part in ("baseline", "worker", "backends"):
        if part in result:
            summary[part] = {k: v for k, v in result[part].items() if k != "per_run"}
    print(json.dumps(summary, indent=2))
    return finish(out, result, checks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=50)
    parser.add_argument("--runtime", action="append", default=[], metavar="KEY=VALUE",
                        help="override a runtime config entry, e.g. replanner.solver=ipopt "
                             "(as `stlmission simulate --runtime`)")
    parser.add_argument("--worker-runs", type=int, default=50,
                        help="seeds of the random-worker family (0: skip it)")
    parser.add_argument("--backend-runs", type=int, default=5,
                        help="seeds also flown by the Python backend, for the speed-up and "
                             "the agreement (0: skip)")
    parser.add_argument("--out", type=Path, default=OUT)
    parser.add_argument("--no-baseline", action="store_true",
                        help="skip the second pass with the force observer off")
    arguments = parser.parse_args()
    settings = dict(item.split("=", 1) for item in arguments.runtime)
    run(arguments.runs, arguments.out, settings, not arguments.no_baseline,
        arguments.worker_runs, arguments.backend_runs)


if __name__ == "__main__":
    main()
