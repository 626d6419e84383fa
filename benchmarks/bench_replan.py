"""Re-plan benchmark: the whole handover re-planned after the worker moves (seeded offsets
up to 0.6 m and 20 deg, 2 s flown), windowed and full, against plans made from scratch in
the same run, each re-plan NLP capped in wall clock, and sweep cells (another kappa or
energy weight) reusing the built NLP (see README, Benchmarks).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from benchmarks.figures import RESULTS, Checks, finish
from stlmission import Prefix
from stlmission.compiler.planning import exact_nlp
from stlmission.compiler.planning.multirotor_model import MultirotorModel
from stlmission.compiler.planning.multirotor_trajectory import table_states
from stlmission.compiler.planning.planner import plan_mission
from stlmission.compiler.planning.replan import MissionProblem, reachable_bound
from stlmission.compiler.semantics.geometry import FramePose, rotation_matrix
from stlmission.mission import load_mission

ROOT = Path(__file__).resolve().parents[1]
OUT = RESULTS / "replan.json"
MAX_OFFSET_M = 0.6
MAX_YAW_DEG = 20.0
PREFIX_S = 2.0
TARGET_MEDIAN_RATIO = 0.2
TARGET_MAX_RATIO = 0.5
TARGET_SWEEP_RATIO = 0.4
KAPPA_TOLERANCE = 1e-6
# a re-plan NLP stops at this multiple of a plan from scratch (a badly conditioned solve
# ran for minutes); the run then completes in bounded time and says which were capped
CAP_RATIO = 1.0


def moved_pose(rng: np.random.Generator) -> FramePose:
    """The worker moved by a uniform distance up to MAX_OFFSET_M in a uniform horizontal
    direction and turned by a uniform yaw up to MAX_YAW_DEG."""
    distance, direction = rng.uniform(0.0, MAX_OFFSET_M), rng.uniform(0.0, 2.0 * np.pi)
    yaw = np.radians(rng.uniform(-MAX_YAW_DEG, MAX_YAW_DEG))
    return FramePose(np.array([distance * np.cos(direction), distance * np.sin(direction),
                               0.0]), rotation_matrix(0.0, 0.0, yaw))


def run(repeats: int = 5, seed: int = 0, out: Path = OUT,
        cap_ratio: float = CAP_RATIO) -> dict:
    """``repeats`` plans from scratch (the NLP built afresh: option reuse_nlp = false)
    interleaved with re-plans for as many seeded worker moves, warm from the nominal plan:
    each move re-planned windowed (option replan_window, its default: the window's NLP,
    the full re-plan as its fallback) and full (replan_window = 0), each NLP solve capped
    at ``cap_ratio`` x the first plan from scratch of wall clock (reported as capped); then
    sweep cells (another kappa, another energy weight) on the problem's built NLP:
    `plan_mission` with reuse_nlp (its own MILP) and `MissionProblem.solve` warm from the
    cell's base plan. Times [s] are wall-clock in this process, and CPU time
    (`time.process_time`) for the plans from scratch and the re-plans, with the NLP builds
    each re-plan made."""
    mission = load_mission(ROOT / "specs" / "handover.stl")
    compiled = mission.compiled
    rng = np.random.default_rng(seed)
    started, cpu = time.perf_counter(), time.process_time()
    nominal = mission.plan()
    first_scratch = time.perf_counter() - started
    scratch_cpu = [time.process_time() - cpu]
    cap = cap_ratio * first_scratch
    states, inputs = table_states(compiled, nominal.trajectory)
    j = round(PREFIX_S / compiled.step)
    prefix = Prefix(states[:, : j + 1], inputs[:, :j])
    settings = {**nominal.options, "max_wall_time": cap}
    problems = {"window": MissionProblem(compiled, settings),
                "full": MissionProblem(compiled, {**settings, "replan_window": 0.0})}
    problem = problems["window"]
    scratch, rows = [first_scratch], []
    for index in range(repeats):
        if index:
            started, cpu = time.perf_counter(), time.process_time()
            fresh = plan_mission(compiled, options={"reuse_nlp": False})
            scratch.append(time.perf_counter() - started)
            scratch_cpu.append(time.process_time() - cpu)
            fresh_success = fresh.success
        else:
            fresh_success = nominal.success
        pose = moved_pose(rng)
        bound = reachable_bound(compiled.with_poses({"operator": pose}),
                                MultirotorModel(compiled, problem.options), prefix)
        for kind, solver in problems.items():
            rows.append({"repeat": index, "kind": kind, "scratch_s": scratch[-1],
                         "scratch_cpu_s": scratch_cpu[-1], "scratch_success": fresh_success,
                         "prefix_bound": bound, **replan_row(mission, solver, pose, prefix,
                                                             nominal, j)})
            print(json.dumps(rows[-1]))
    sweep = []
    for cell in ({"kappa": 0.25}, {"energy_weight": 0.25}):
        started = time.perf_counter()
        plan = plan_mission(compiled, **cell, options={"reuse_nlp": True})
        sweep.append({**cell, "how": "plan_mission reuse_nlp",
                      "s": time.perf_counter() - started, "success": plan.success,
                      "robustness": plan.robustness})
        print(json.dumps(sweep[-1]))
        started = time.perf_counter()
        plan = problem.solve(warm=nominal, **cell)
        sweep.append({**cell, "how": "MissionProblem.solve warm",
                      "s": time.perf_counter() - started, "success": plan.success,
                      "robustness": plan.robustness})
        print(json.dumps(sweep[-1]))
    median_scratch = float(np.median(scratch))
    median_scratch_cpu = float(np.median(scratch_cpu))
    reuse = [c["s"] for c in sweep if c["how"] == "plan_mission reuse_nlp"]
    warm = [c["s"] for c in sweep if c["how"] == "MissionProblem.solve warm"]
    by_kind = {kind: kind_figures([r for r in rows if r["kind"] == kind], median_scratch,
                                  median_scratch_cpu, nominal.kappa) for kind in problems}
    window, full = ([r for r in rows if r["kind"] == kind] for kind in ("window", "full"))
    figures = {
        "repeats": repeats, "seed": seed, "prefix_s": PREFIX_S, "cap_s": cap,
        "cap_ratio": cap_ratio, "replan_window_s": problem.options.replan_window,
        "scratch_median_s": median_scratch, "scratch_max_s": float(np.max(scratch)),
        "scratch_cpu_median_s": median_scratch_cpu,
        # the default re-plan (windowed) at the top level, both kinds below
        **by_kind["window"],
        "full": by_kind["full"],
        # what the window gives up: its robustness minus the full re-plan's, same pose
        "window_minus_full_robustness": [w["robustness"] - f["robustness"]
                                         for w, f in zip(window, full, strict=True)],
        "load_average": list(os.getloadavg()),
        "sweep_cell_median_s": float(np.median(reuse)),
        "sweep_cell_ratio": float(np.median(reuse)) / median_scratch,
        "sweep_cell_warm_median_s": float(np.median(warm)),
        "sweep_cell_warm_ratio": float(np.median(warm)) / median_scratch,
        "targets": {"resolve_median_ratio": TARGET_MEDIAN_RATIO,
                    "resolve_max_ratio": TARGET_MAX_RATIO,
                    "sweep_cell_ratio": TARGET_SWEEP_RATIO},
        "machine": platform.platform(),
        "rows": rows, "sweep": sweep,
    }
    print(json.dumps({k: v for k, v in figures.items() if k not in ("rows", "sweep")}))
    checks = Checks()
    checks.require("every_prefix_kept", all(r["prefix_kept"] for r in rows),
                   "a re-plan changed its fixed prefix")
    checks.require("verification_is_against_the_new_pose", all(
        abs(r["verified_new_pose"] - r["robustness"]) < 1e-9 for r in rows),
        "a plan's robustness is not its trajectory's on the new pose")
    checks.require("scratch_plans_verified", all(r["scratch_success"] for r in rows)
                   and nominal.success, "a plan from scratch failed")
    return finish(out, figures, checks)


def replan_row(mission, problem: MissionProblem, pose: FramePose, prefix: Prefix,
               nominal, j: int) -> dict:
    """One re-plan of ``problem`` for ``pose`` from ``prefix``, warm from ``nominal``:
    its times, NLP builds, outcome and the exact robustness on the new pose."""
    compiled = mission.compiled
    builds = exact_nlp.build_count()
    started, cpu = time.perf_counter(), time.process_time()
    again = problem.solve(frames={"operator": pose}, prefix=prefix, warm=nominal)
    wall, used = time.perf_counter() - started, time.process_time() - cpu
    verified = float(mission.robustness(again.trajectory, frames={"operator": pose}))
    kept = table_states(compiled, again.trajectory)[0][:, : j + 1]
    return {"resolve_s": wall, "resolve_cpu_s": used,
            "nlp_builds": exact_nlp.build_count() - builds, "success": again.success,
            "verified_new_pose": verified, "robustness": again.robustness,
            "iterations": again.iterations, "solves": again.solves,
            "build_s": again.build_time, "status": again.status,
            "windowed": "held after" in again.guess,
            "capped": again.status == "Maximum_WallTime_Exceeded",
            "offset": list(map(float, pose.position[:2])),
            "yaw_deg": float(np.degrees(np.arctan2(pose.rotation[1, 0],
                                                   pose.rotation[0, 0]))),
            "prefix_kept": bool(np.array_equal(kept, prefix.states))}


def kind_figures(rows: list[dict], median_scratch: float, median_scratch_cpu: float,
                 kappa: float) -> dict:
    """Medians, maxima and ratios to the plans from scratch of one kind's re-plans."""
    wall = [r["resolve_s"] for r in rows]
    used = [r["resolve_cpu_s"] for r in rows]
    verified = [r["verified_new_pose"] >= kappa - KAPPA_TOLERANCE for r in rows]
    return {
        "resolve_median_s": float(np.median(wall)), "resolve_max_s": float(np.max(wall)),
        "resolve_median_ratio": float(np.median(wall)) / median_scratch,
        "resolve_max_ratio": float(np.max(wall)) / median_scratch,
        # CPU time: the wall clock of a loaded machine is mostly its queue
        "resolve_cpu_median_s": float(np.median(used)),
        "resolve_cpu_median_ratio": float(np.median(used)) / median_scratch_cpu,
        "resolve_cpu_max_ratio": float(np.max(used)) / median_scratch_cpu,
        "nlp_builds": sum(r["nlp_builds"] for r in rows),
        "iterations_median": float(np.median([r["iterations"] for r in rows])),
        "iterations_max": int(np.max([r["iterations"] for r in rows])),
        "verified": int(sum(verified)), "verified_fraction": float(np.mean(verified)),
        "windowed": sum(r["windowed"] for r in rows),
        "capped": sum(r["capped"] for r in rows),
        "robustness_median": float(np.median([r["robustness"] for r in rows])),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cap-ratio", type=float, default=CAP_RATIO,
                        help="each re-plan NLP's wall-clock cap, x the first plan from scratch")
    parser.add_argument("--out", type=Path, default=OUT)
    arguments = parser.parse_args()
    run(arguments.repeats, arguments.seed, arguments.out, arguments.cap_ratio)


if __name__ == "__main__":
    main()
