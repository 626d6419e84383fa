"""Re-plan benchmark: the whole handover re-planned after the worker moves (seeded offsets
up to 0.6 m and 20 deg, 2 s flown), against plans made from scratch in the same run, each
re-plan NLP capped in wall clock, and sweep cells (another kappa or energy weight) reusing
the built NLP (see README, Benchmarks).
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
    interleaved with as many re-plans for seeded worker moves, warm from the nominal plan,
    each NLP solve of a re-plan capped at ``cap_ratio`` x the first plan from scratch of
    wall clock (reported as capped); then sweep cells (another kappa, another energy
    weight) on the problem's built NLP: `plan_mission` with reuse_nlp (its own MILP) and
    `MissionProblem.solve` warm from the cell's base plan. Times [s] are wall-clock in
    this process, and CPU time (`time.process_time`) for the plans from scratch and the
    re-plans, with the NLP builds each re-plan made."""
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
    problem = MissionProblem(compiled, {**nominal.options, "max_wall_time": cap})
    scratch, resolves, rows = [first_scratch], [], []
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
        builds = exact_nlp.build_count()
        started, cpu = time.perf_counter(), time.process_time()
        again = problem.solve(frames={"operator": pose}, prefix=prefix, warm=nominal)
        resolves.append(time.perf_counter() - started)
        resolve_cpu = time.process_time() - cpu
        verified = float(mission.robustness(again.trajectory, frames={"operator": pose}))
        kept = table_states(compiled, again.trajectory)[0][:, : j + 1]
        bound = reachable_bound(compiled.with_poses({"operator": pose}),
                                MultirotorModel(compiled, problem.options), prefix)
        rows.append({"repeat": index, "scratch_s": scratch[-1], "scratch_cpu_s":
                     scratch_cpu[-1], "scratch_success": fresh_success,
                     "resolve_s": resolves[-1], "resolve_cpu_s": resolve_cpu,
                     "nlp_builds": exact_nlp.build_count() - builds,
                     "success": again.success,
                     "verified_new_pose": verified, "robustness": again.robustness,
                     "prefix_bound": bound, "iterations": again.iterations,
                     "solves": again.solves, "build_s": again.build_time,
                     "status": again.status,
                     "capped": again.status == "Maximum_WallTime_Exceeded",
                     "offset": list(map(float, pose.position[:2])),
                     "yaw_deg": float(np.degrees(np.arctan2(pose.rotation[1, 0],
                                                            pose.rotation[0, 0]))),
                     "prefix_kept": bool(np.array_equal(kept, prefix.states))})
        print(json.dumps(rows[-1]))
    sweep = []
    for settings in ({"kappa": 0.25}, {"energy_weight": 0.25}):
        started = time.perf_counter()
        cell = plan_mission(compiled, **settings, options={"reuse_nlp": True})
        sweep.append({**settings, "how": "plan_mission reuse_nlp",
                      "s": time.perf_counter() - started, "success": cell.success,
                      "robustness": cell.robustness})
        print(json.dumps(sweep[-1]))
        started = time.perf_counter()
        cell = problem.solve(warm=nominal, **settings)
        sweep.append({**settings, "how": "MissionProblem.solve warm",
                      "s": time.perf_counter() - started, "success": cell.success,
                      "robustness": cell.robustness})
        print(json.dumps(sweep[-1]))
    median_scratch = float(np.median(scratch))
    reuse = [c["s"] for c in sweep if c["how"] == "plan_mission reuse_nlp"]
    warm = [c["s"] for c in sweep if c["how"] == "MissionProblem.solve warm"]
    figures = {
        "repeats": repeats, "seed": seed, "prefix_s": PREFIX_S, "cap_s": cap,
        "cap_ratio": cap_ratio,
        "scratch_median_s": median_scratch, "scratch_max_s": float(np.max(scratch)),
        "resolve_median_s": float(np.median(resolves)), "resolve_max_s": float(np.max(resolves)),
        "resolve_median_ratio": float(np.median(resolves)) / median_scratch,
        "resolve_max_ratio": float(np.max(resolves)) / median_scratch,
        # CPU time: the wall clock of a loaded machine is mostly its queue
        "resolve_cpu_median_ratio": float(np.median([r["resolve_cpu_s"] for r in rows]))
        / float(np.median(scratch_cpu)),
        "resolve_cpu_max_ratio": float(np.max([r["resolve_cpu_s"] for r in rows]))
        / float(np.median(scratch_cpu)),
        "nlp_builds": sum(r["nlp_builds"] for r in rows),
        "iterations_max": int(np.max([r["iterations"] for r in rows])),
        "load_average": list(os.getloadavg()),
        "verified": sum(r["verified_new_pose"] >= nominal.kappa - KAPPA_TOLERANCE
                        for r in rows),
        "verified_fraction": float(np.mean([r["verified_new_pose"] >= nominal.kappa
                                            - KAPPA_TOLERANCE for r in rows])),
        "capped": sum(r["capped"] for r in rows),
        "iterations_median": float(np.median([r["iterations"] for r in rows])),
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
