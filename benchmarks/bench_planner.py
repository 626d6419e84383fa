"""Benchmark: plan the handover for each approach preference with both methods.

Per approach and method: build time, solve time, IPOPT iterations, optimiser and verified
exact robustness, end-to-end planning time (warm start + NLP + verification), and the wall
time of the whole command `stlmission plan specs/handover.stl --method ... --set
approach=...`: from process start to the plan written (both Parquet files; the issue's
target) and to exit (the figure written too). Medians over ``repeats``.
Run: python -m benchmarks.bench_planner [--repeats 3] [--no-smooth]
(writes benchmarks/results/planner.json)
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.figures import write_figures
from stlmission.mission import load_mission

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "planner.json"
APPROACHES = ("left", "front", "above")


def start_up_time() -> float:
    """Seconds for `python -c "import stlmission.compiler.planning.planner"` (the CLI's imports)."""
    started = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import stlmission.compiler.planning.planner, "
                    "stlmission.experiments.cli.plan"], check=True)
    return time.perf_counter() - started


def command_time(approach: str, out: Path, method: str = "exact"
                 ) -> tuple[float, float, int]:
    """Seconds of one `stlmission plan` process for ``approach`` until the plan is written
    (its first line of output, printed once both Parquet files are in place) and until it
    exits (the figure written too), and its exit status: 1 (a plan that is not a success)
    is timed too."""
    command = [str(Path(sys.executable).with_name("stlmission")), "plan",
               str(ROOT / "specs" / "handover.stl"), "--method", method,
               "--set", f"approach={approach}", "--out", str(out)]
    started = time.perf_counter()
    with subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                          text=True) as process:
        process.stdout.readline()
        written = time.perf_counter() - started
        process.stdout.read()
    if process.returncode not in (0, 1):
        raise RuntimeError(f"stlmission plan --method {method} --set approach={approach} "
                           f"failed (exit status {process.returncode})")
    return written, time.perf_counter() - started, process.returncode


def run(repeats: int = 3, smooth: bool = True) -> dict:
    rows = []
    for approach in APPROACHES:
        mission = load_mission(ROOT / "specs" / "handover.stl", {"approach": approach})
        for method in ("exact", "smooth") if smooth else ("exact",):
            plans = [mission.plan(method=method) for _ in range(repeats)]
            rows.append({
                "approach": approach,
                "method": method,
                "repeats": len(plans),
                "success": all(p.success for p in plans),
                "status": plans[-1].status,
                "build_s": statistics.median(p.build_time for p in plans),
                "solve_s": statistics.median(p.solve_time for p in plans),
                "total_s": statistics.median(p.total_time for p in plans),
                "iterations": statistics.median(p.iterations for p in plans),
                "optimizer_robustness": plans[-1].optimizer_robustness,
                "verified_robustness": plans[-1].robustness,
                "smooth_robustness": plans[-1].smooth_robustness,
                "warm_start": plans[-1].guess,
            })
            with tempfile.TemporaryDirectory() as out:
                times = [command_time(approach, Path(out), method) for _ in range(repeats)]
            rows[-1]["plan_written_s"] = statistics.median(t[0] for t in times)
            rows[-1]["command_s"] = statistics.median(t[1] for t in times)
            rows[-1]["command_all_s"] = [t[1] for t in times]
            rows[-1]["command_exit"] = [t[2] for t in times]
            print(json.dumps(rows[-1]))
    figures = {"start_up_s": start_up_time(), "rows": rows,
               "targets": {"exact_total_s": 5.0, "smooth_total_s": 20.0,
                           "exact_verified_min": 0.2}}
    write_figures(RESULTS, figures)
    return figures


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-smooth", action="store_true")
    options = parser.parse_args()
    result = run(options.repeats, not options.no_smooth)
    print(f"python start-up {result['start_up_s']:.2f} s")
    for row in result["rows"]:
        print(f"{row['approach']:>5} {row['method']:>6}: {row['status']}, "
              f"{row['iterations']:.0f} it, build {row['build_s']:.2f} s, solve "
              f"{row['solve_s']:.2f} s, total {row['total_s']:.2f} s, robustness optimiser "
              f"{row['optimizer_robustness']:.3f} verified {row['verified_robustness']:.3f}"
              + (f"; command: plan written {row['plan_written_s']:.2f} s, exit "
                 f"{row['command_s']:.2f} s" if "command_s" in row else ""))
    print(f"written to {RESULTS}")
