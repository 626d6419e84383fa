"""Benchmark: plan the handover for each approach with both methods, in process and as
the whole `stlmission plan` command (see README, Benchmarks)."""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.figures import RESULTS, Checks, finish
from stlmission.mission import load_mission

ROOT = Path(__file__).resolve().parents[1]
OUT = RESULTS / "planner.json"
# verified robustness may sit this far below kappa and still meet it (IPOPT's tolerance)
KAPPA_TOLERANCE = 1e-6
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


def run(repeats: int = 3, smooth: bool = True, approaches: tuple[str, ...] = APPROACHES,
        command: bool = True, out: Path = OUT) -> dict:
    """Plans each of ``approaches`` ``repeats`` times per method (and runs the command as
    often when ``command``); medians [s]. Checks every successful plan, and every exact
    plan, verifies at robustness >= kappa, and every exact command exits with status 0."""
    rows = []
    verified: list[tuple[str, bool, float, float]] = []  # method, success, rho, kappa
    exits: list[int] = []
    for approach in approaches:
        mission = load_mission(ROOT / "specs" / "handover.stl", {"approach": approach})
        for method in ("exact", "smooth") if smooth else ("exact",):
            plans = [mission.plan(method=method) for _ in range(repeats)]
            verified += [(method, p.success, p.robustness, p.kappa) for p in plans]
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
                "kappa": plans[-1].kappa,
                "warm_start": plans[-1].guess,
            })
            if command:
                with tempfile.TemporaryDirectory() as folder:
                    times = [command_time(approach, Path(folder), method)
                             for _ in range(repeats)]
                rows[-1]["plan_written_s"] = statistics.median(t[0] for t in times)
                rows[-1]["command_s"] = statistics.median(t[1] for t in times)
                rows[-1]["command_all_s"] = [t[1] for t in times]
                rows[-1]["command_exit"] = [t[2] for t in times]
                if method == "exact":
                    exits += [t[2] for t in times]
            print(json.dumps(rows[-1]))
    checks = Checks()
    checks.require("exact_verified_at_least_kappa", all(
        rho >= kappa - KAPPA_TOLERANCE for method, _, rho, kappa in verified
        if method == "exact"), "an exact plan verified below kappa")
    checks.require("successful_verified_at_least_kappa", all(
        rho >= kappa - KAPPA_TOLERANCE for _, success, rho, kappa in verified if success),
        "a plan reported success below kappa")
    if command:
        checks.require("exact_commands_exit_0", all(code == 0 for code in exits),
                       f"exit statuses {exits}")
    figures = {"start_up_s": start_up_time(), "rows": rows,
               "targets": {"exact_total_s": 5.0, "smooth_total_s": 20.0,
                           "exact_verified_min": 0.2}}
    return finish(out, figures, checks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-smooth", action="store_true")
    parser.add_argument("--approaches", default=",".join(APPROACHES),
                        help="comma-separated approach preferences (default: all three)")
    parser.add_argument("--no-command", action="store_true",
                        help="skip timing the `stlmission plan` command")
    parser.add_argument("--out", type=Path, default=OUT)
    arguments = parser.parse_args()
    result = run(arguments.repeats, not arguments.no_smooth,
                 tuple(arguments.approaches.split(",")), not arguments.no_command,
                 arguments.out)
    print(f"python start-up {result['start_up_s']:.2f} s")
    for row in result["rows"]:
        print(f"{row['approach']:>5} {row['method']:>6}: {row['status']}, "
              f"{row['iterations']:.0f} it, build {row['build_s']:.2f} s, solve "
              f"{row['solve_s']:.2f} s, total {row['total_s']:.2f} s, robustness optimiser "
              f"{row['optimizer_robustness']:.3f} verified {row['verified_robustness']:.3f}"
              + (f"; command: plan written {row['plan_written_s']:.2f} s, exit "
                 f"{row['command_s']:.2f} s" if "command_s" in row else ""))
    print(f"written to {arguments.out}")


if __name__ == "__main__":
    main()
