"""Benchmark: the arm handover (`specs/handover_arm.stl`, an articulated vehicle) plans in
at most 3x the time of the handover (`specs/handover.stl`, the rigid hexarotor).

Both missions are planned in process, interleaved in the same run after one warm-up plan
each (compiled dynamics, caches): wall-clock plan time (`Plan.total_time`) and CPU time
(`time.process_time`, what the plan costs when the machine's queue dominates the wall
clock). The figures are the medians and the ratios arm / handover, and the median of each
repeat's own ratio (its two plans ran back to back), with that median's 95 % bootstrap
interval and a verdict only when the interval lies wholly on one side of the target. The
arm mission is also planned once with the arm LOCKED at rest (the rigid vehicle of
`[lock]`): its verified robustness is what the body alone reaches. ``--threads N`` plans
both with the planner option ``threads = N``; the environment's ``OPENBLAS_NUM_THREADS``
(MUMPS's BLAS) is recorded.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import tempfile
import time
from pathlib import Path

from benchmarks.figures import RESULTS, Checks, finish
from benchmarks.median_interval import median_interval, verdict
from stlmission.mission import load_mission

ROOT = Path(__file__).resolve().parents[1]
OUT = RESULTS / "arm.json"
MISSIONS = {"handover": ROOT / "specs" / "handover.stl",
            "arm": ROOT / "specs" / "handover_arm.stl"}
KAPPA_TOLERANCE = 1e-6  # IPOPT's tolerance on the verified robustness
TARGET_RATIO = 3.0


def locked_mission(folder: Path) -> Path:
    """specs/handover_arm.stl naming its vehicle with the arm locked at rest
    (specs/vehicles/tilted_hexarotor_arm_locked.toml)."""
    vehicle = ROOT / "specs" / "vehicles" / "tilted_hexarotor_arm_locked.toml"
    path = folder / "handover_arm_locked.stl"
    path.write_text(re.sub(r'^vehicle "[^"]+"', f'vehicle "{vehicle}"',
                           MISSIONS["arm"].read_text(), count=1, flags=re.M))
    return path


def run(repeats: int = 3, locked: bool = True, out: Path = OUT,
        threads: int | None = None) -> dict:
    """Plans each mission ``repeats`` times, alternating, after one warm-up plan each
    (with the planner option ``threads`` when given, else the default)."""
    checks = Checks()
    load_before = os.getloadavg()
    options = {} if threads is None else {"threads": threads}
    for path in MISSIONS.values():  # warm-up: compiled dynamics, caches
        load_mission(path).plan(options=options)
    wall: dict[str, list[float]] = {kind: [] for kind in MISSIONS}
    cpu: dict[str, list[float]] = {kind: [] for kind in MISSIONS}
    robustness: dict[str, list[float]] = {kind: [] for kind in MISSIONS}
    verified: list[bool] = []
    # where the time goes: IPOPT iterations, and the MILP warm start's share
    iterations: dict[str, list[int]] = {kind: [] for kind in MISSIONS}
    guess: dict[str, list[float]] = {kind: [] for kind in MISSIONS}
    margin: dict[str, list[float]] = {kind: [] for kind in MISSIONS}  # the MILP's r
    for _ in range(repeats):
        for kind, path in MISSIONS.items():
            mission = load_mission(path)
            started = time.process_time()
            plan = mission.plan(options=options)
            cpu[kind].append(time.process_time() - started)
            wall[kind].append(plan.total_time)
            robustness[kind].append(plan.robustness)
            iterations[kind].append(plan.iterations)
            guess[kind].append(plan.guess_time)
            margin[kind].append(plan.guess_robustness)
            verified.append(plan.success and plan.robustness >= plan.kappa - KAPPA_TOLERANCE)
    checks.require("plans_verified_at_least_kappa", all(verified),
                   f"robustness {robustness}")
    figures: dict = {
        "repeats": repeats, "load_average_before": load_before,
        "load_average": os.getloadavg(),
        "plan_wall_s": {kind: statistics.median(times) for kind, times in wall.items()},
        "plan_cpu_s": {kind: statistics.median(times) for kind, times in cpu.items()},
        "robustness": {kind: statistics.median(values) for kind, values in robustness.items()},
        "iterations": {kind: statistics.median(values) for kind, values in iterations.items()},
        "guess_wall_s": {kind: statistics.median(times) for kind, times in guess.items()},
        "guess_margin": {kind: statistics.median(values) for kind, values in margin.items()},
        "target_ratio": TARGET_RATIO, "options": options,
        "openblas_num_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
    }
    figures["wall_ratio"] = figures["plan_wall_s"]["arm"] / figures["plan_wall_s"]["handover"]
    figures["cpu_ratio"] = figures["plan_cpu_s"]["arm"] / figures["plan_cpu_s"]["handover"]
    # each repeat's two plans ran back to back: their ratio cancels a load that drifts
    # between repeats, which the ratio of the medians does not
    figures["pair_ratios"] = {
        "wall": [a / h for a, h in zip(wall["arm"], wall["handover"], strict=True)],
        "cpu": [a / h for a, h in zip(cpu["arm"], cpu["handover"], strict=True)]}
    figures["pair_ratio_median"] = {key: statistics.median(values)
                                    for key, values in figures["pair_ratios"].items()}
    # the target sits near this machine's noise: a verdict only when the median's whole
    # 95 % interval lies on one side of it (None below 3 repeats)
    figures["pair_ratio_interval"] = {key: median_interval(values)
                                      for key, values in figures["pair_ratios"].items()}
    figures["target"] = {key: verdict(interval, TARGET_RATIO)
                         for key, interval in figures["pair_ratio_interval"].items()}
    if locked:
        with tempfile.TemporaryDirectory() as scratch:
            plan = load_mission(locked_mission(Path(scratch))).plan(options=options)
        figures["locked_arm"] = {"robustness": plan.robustness, "success": plan.success,
                                 "message": plan.message, "plan_wall_s": plan.total_time,
                                 "iterations": plan.iterations}
        checks.require("locked_arm_below_kappa", plan.robustness < plan.kappa,
                       f"the locked arm verified {plan.robustness}")
    return finish(out, figures, checks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-locked", action="store_true",
                        help="skip planning the mission with the arm locked")
    parser.add_argument("--out", type=Path, default=OUT)
    parser.add_argument("--threads", type=int, default=None,
                        help="the planner option threads for both missions (default: its)")
    arguments = parser.parse_args()
    result = run(arguments.repeats, not arguments.no_locked, arguments.out, arguments.threads)
    print(json.dumps({key: value for key, value in result.items() if key != "checks"}))
    wall, cpu = result["plan_wall_s"], result["plan_cpu_s"]
    print(f"plan wall: arm {wall['arm']:.2f} s, handover {wall['handover']:.2f} s, ratio "
          f"{result['wall_ratio']:.2f}; cpu: arm {cpu['arm']:.2f} s, handover "
          f"{cpu['handover']:.2f} s, ratio {result['cpu_ratio']:.2f} (target <= "
          f"{TARGET_RATIO}); load average {result['load_average']}")
    pairs = result["pair_ratio_median"]
    print(f"median of the repeats' own ratios: wall {pairs['wall']:.2f}, cpu {pairs['cpu']:.2f}")
    for key, interval in result["pair_ratio_interval"].items():
        spread = "" if interval is None else f" [{interval[0]:.2f}, {interval[1]:.2f}]"
        print(f"  {key}: 95 % interval of that median{spread}; target "
              f"{result['target'][key]}")
    print(f"arm: {result['iterations']['arm']:g} IPOPT iterations (handover "
          f"{result['iterations']['handover']:g}), MILP {result['guess_wall_s']['arm']:.2f} s "
          f"at r = {result['guess_margin']['arm']:.3f}")
    if "locked_arm" in result:
        print(f"locked arm: robustness {result['locked_arm']['robustness']:.3f}")
    print(f"written to {arguments.out}")


if __name__ == "__main__":
    main()
