"""Benchmark: risk with the loop closed on the handover (issue 14 part 4), the attitude at
its mean. Level 1 of the paper, the pose known at T = 0 s: K re-plans on 2 workers
against plans made from scratch for the first poses in the same run; and the table of
the paper's four levels x observation times (see README, "Risk with the loop closed")."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmarks.figures import RESULTS, Checks, finish
from stlmission.compiler import ir
from stlmission.compiler.planning.planner import plan_mission
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.experiments.risk.adaptive import analyse_adaptive_risk
from stlmission.experiments.risk.analysis import RiskResult
from stlmission.experiments.risk.binomial import violation_probability
from stlmission.experiments.risk.causes import CAUSES
from stlmission.experiments.risk.defaults import DELTA
from stlmission.experiments.risk.replans import HOPELESS_MESSAGE, KEPT_MESSAGE, PoseReplan
from stlmission.experiments.risk.sampling import (
    RiskLevel,
    frame_uncertainty,
    paper_levels,
    sample_frame_poses,
)
from stlmission.mission import Mission, load_mission

ROOT = Path(__file__).resolve().parents[1]
OUT = RESULTS / "risk_adaptive.json"


def mean_attitude(level: RiskLevel) -> RiskLevel:
    """``level`` with its attitude held at its mean (name suffixed _attitude_mean)."""
    u = dataclasses.replace(level.uncertainties[0], rpy_variance=(0.0, 0.0, 0.0))
    return RiskLevel(f"{level.name}_attitude_mean", (u,))


def load_plan(plan_dir: Path) -> tuple[Mission, pd.DataFrame, pd.Series]:
    """specs/handover.stl and the plan folder's trajectory and one-row summary."""
    return (load_mission(ROOT / "specs" / "handover.stl"),
            pd.read_parquet(plan_dir / "trajectory.parquet"),
            pd.read_parquet(plan_dir / "plan.parquet").iloc[0])


def loop_figures(result: RiskResult) -> dict[str, Any]:
    """Open vs closed P(violation), the closed loop's interval, cause split (fractions of
    all K) and counts, the share verified at kappa and the re-plan times [s]."""
    table, rows = result.table, result.samples
    open_row = table[table["loop"] == "open"].iloc[0]
    closed_row = table[table["loop"] == "closed"].iloc[0]
    return {
        "open_violation_probability": float(open_row["violation_probability"]),
        "open_violation_interval": [float(open_row["violation_lower"]),
                                    float(open_row["violation_upper"])],
        "closed_violation_probability": float(closed_row["violation_probability"]),
        "closed_violation_interval": [float(closed_row["violation_lower"]),
                                      float(closed_row["violation_upper"])],
        "cause_split": {name: float(closed_row[f"cause_{name}"]) for name in CAUSES},
        "cause_count": {name: int((rows["cause"] == name).sum()) for name in CAUSES},
        "closed_success_at_kappa": float(rows["success"].mean()),
        "kept_count": int((rows["message"] == KEPT_MESSAGE).sum()),
        "hopeless_kept_count": int(rows["message"].str.startswith(HOPELESS_MESSAGE).sum()),
        "replanned_count": int((~rows["message"].str.startswith("kept:")).sum()),
        "replan_time_median_s": float(rows["replan_time"].median()),
        "replan_time_max_s": float(rows["replan_time"].max()),
        "replan_cpu_s_total": float(rows["replan_cpu_time"].sum()),
        "replan_cpu_s_median_of_replanned": float(
            rows.loc[~rows["message"].str.startswith("kept:"), "replan_cpu_time"].median()),
    }


def machine() -> dict[str, Any]:
    return {"cpu_count": os.cpu_count(), "load_average_1min": os.getloadavg()[0],
            "machine": platform.machine(), "python": platform.python_version()}


def merged(out: Path, section: str, figures: dict[str, Any]) -> dict[str, Any]:
    """The figures already in ``out`` with ``section`` replaced (the level-1 run and the
    table run write one file)."""
    known = json.loads(out.read_text()) if out.exists() else {}
    known.pop("checks", None)
    return {**known, section: figures}


def run(plan_dir: Path, samples: int = 500, from_scratch: int = 100, workers: int = 2,
        observe_at: float = 0.0, out: Path = OUT, samples_dir: Path | None = None,
        keep_verified: bool = False, log: Path | None = None) -> dict:
    """Times K = ``samples`` closed-loop re-plans on ``workers`` processes and
    ``from_scratch`` plans made from scratch, one by one in this process, for the first
    poses of the same draw; the ratio compares the two in this run. ``keep_verified``:
    poses the plan already satisfies at kappa keep it (not re-planned). ``log``: a JSON
    line per pose as it comes (a run cut short keeps what it did)."""
    mission, trajectory, summary = load_plan(plan_dir)
    level = mean_attitude(paper_levels(frame_uncertainty(mission.ir, "operator"))[0])
    u = level.uncertainties[0]

    start = time.perf_counter()
    result, _ = analyse_adaptive_risk(mission, trajectory, summary, [level], samples,
                                      seed=0, observe_at=observe_at, workers=workers,
                                      progress=True, keep_verified=keep_verified,
                                      on_replan=None if log is None else logger(log))
    adaptive_s = time.perf_counter() - start
    print(json.dumps({"adaptive_wall_s": adaptive_s, **loop_figures(result)}), flush=True)
    if samples_dir is not None:
        samples_dir.mkdir(parents=True, exist_ok=True)
        result.samples.to_parquet(samples_dir / f"{level.name}_T{observe_at:g}.parquet")

    poses = sample_frame_poses(u, samples, np.random.default_rng(
        np.random.SeedSequence(0).spawn(1)[0]))
    rows = result.samples
    checks = Checks()
    checks.require("same_poses_in_both_loops", bool(np.allclose(
        rows["operator_x"], poses.position[:, 0])), "the loops were scored on other poses")
    replanned = int((~rows["message"].str.startswith("kept:")).sum())
    figures = {
        "mission": "specs/handover.stl",
        "level": level.name,
        "position_variance_m2": list(u.position_variance),
        "rpy_variance_rad2": list(u.rpy_variance),
        "observe_at_s": observe_at,
        "samples": samples,
        "workers": workers,
        "keep_verified": keep_verified,
        **loop_figures(result),
        "adaptive_wall_s": adaptive_s,
        **machine(),
    }
    known = merged(out, "level1", figures)
    if from_scratch > 0:
        known["from_scratch"] = time_from_scratch(mission, poses, from_scratch)
    if "from_scratch" in known:
        known["level1_vs_from_scratch"] = compared(
            adaptive_s, workers, replanned, known["from_scratch"],
            float(rows["replan_cpu_time"].sum()),
            known["level1"]["replan_cpu_s_median_of_replanned"])
    return finish(out, known, checks)


def logger(path: Path):
    """Appends each pose's result to ``path`` as one JSON line."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("")

    def write(level: str, replan: PoseReplan) -> None:
        with path.open("a") as stream:
            stream.write(json.dumps({
                "level": level, "sample": replan.sample, "robustness": replan.robustness,
                "success": replan.success, "cause": replan.diagnosis.cause,
                "prefix_bound": replan.diagnosis.prefix_bound,
                "milp_margin": replan.diagnosis.milp_margin, "message": replan.message,
                "solve_time": replan.solve_time, "cpu_time": replan.cpu_time,
                "at_s": time.time()}) + "\n")
    return write


def time_from_scratch(mission: Mission, poses: FramePose, count: int) -> dict[str, Any]:
    """``count`` plans made from scratch, one by one in this process, for the first poses
    of ``poses`` (the level-1 draw): their wall time [s]."""
    start, cpu = time.perf_counter(), time.process_time()
    verified, each = 0, []
    for k in range(min(count, poses.position.shape[0])):
        posed = dataclasses.replace(mission.compiled, poses={
            **mission.compiled.poses,
            "operator": FramePose(poses.position[k], poses.rotation[k])})
        before = time.process_time()
        verified += bool(plan_mission(posed).success)
        each.append(time.process_time() - before)
        print(f"from scratch {k}: {time.perf_counter() - start:.1f} s so far", flush=True)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    count = min(count, poses.position.shape[0])
    return {"plans": count, "verified": verified, "wall_s": wall,
            "per_plan_s": wall / count, "hundred_plans_s": 100 * wall / count,
            "cpu_s": cpu, "cpu_per_plan_s": cpu / count,
            "cpu_per_plan_median_s": float(np.median(each)), "cpu_per_plan_each_s": each,
            **machine()}


def compared(adaptive_s: float, workers: int, replanned: int, scratch: dict[str, Any],
             replan_cpu_s: float, replan_cpu_median_s: float) -> dict[str, float]:
    """The closed-loop analysis' wall time against 100 plans from scratch, the worker
    time per re-planned pose against one plan from scratch, and the same two in CPU time
    (the re-plans' CPU shared by the workers: what the wall clock would be on a machine
    with a free core per worker), by means and by medians (the tails of both are heavy)."""
    return {"ratio_adaptive_to_100_from_scratch": adaptive_s / scratch["hundred_plans_s"],
            "cpu_ratio_adaptive_to_100_from_scratch_by_medians": replanned
            * replan_cpu_median_s / workers / (100 * scratch["cpu_per_plan_median_s"]),
            "cpu_median_replan_to_median_scratch_plan": replan_cpu_median_s
            / scratch["cpu_per_plan_median_s"],
            "worker_s_per_replan_to_scratch_plan": adaptive_s * workers / max(1, replanned)
            / scratch["per_plan_s"],
            "cpu_ratio_adaptive_to_100_from_scratch": replan_cpu_s / workers
            / (100 * scratch["cpu_per_plan_s"]),
            "cpu_per_replan_to_scratch_plan": replan_cpu_s / max(1, replanned)
            / scratch["cpu_per_plan_s"]}


def run_scratch(plan_dir: Path, count: int, samples: int = 500, out: Path = OUT) -> dict:
    """Only the plans from scratch of `run` for a level-1 draw of K = ``samples`` (to run
    beside it, under the same load)."""
    mission, _, _ = load_plan(plan_dir)
    u = mean_attitude(paper_levels(frame_uncertainty(mission.ir, "operator"))[0]).uncertainties[0]
    poses = sample_frame_poses(u, samples, np.random.default_rng(
        np.random.SeedSequence(0).spawn(1)[0]))
    known = merged(out, "from_scratch", time_from_scratch(mission, poses, count))
    if "level1" in known:
        level1 = known["level1"]
        known["level1_vs_from_scratch"] = compared(
            level1["adaptive_wall_s"], level1["workers"], level1["replanned_count"],
            known["from_scratch"], level1["replan_cpu_s_total"],
            level1["replan_cpu_s_median_of_replanned"])
    return finish(out, known, Checks())


def table_cells(observe_at: Sequence[float]) -> list[tuple[int, float]]:
    """(level 1-4, T [s]) of the table, time by time (a run cut short has whole rows)."""
    return [(level, float(t)) for t in observe_at for level in range(1, 5)]


def run_table(plan_dir: Path, samples: int = 100, cells: Sequence[tuple[int, float]] = (),
              workers: int = 2, out: Path = OUT, samples_dir: Path | None = None,
              keep_verified: bool = False) -> dict:
    """Open vs closed loop in each cell (paper level 1-4 with the attitude at its mean,
    observation time T [s]), K = ``samples`` poses per cell (seed 0, so a level's poses
    are the same at every time); the file is rewritten after every cell."""
    mission, trajectory, summary = load_plan(plan_dir)
    levels = [mean_attitude(level) for level in paper_levels(
        frame_uncertainty(mission.ir, "operator"))]
    done: list[dict[str, Any]] = []
    figures: dict[str, Any] = {}
    for number, t in cells:
        level = levels[number - 1]
        start = time.perf_counter()
        result, _ = analyse_adaptive_risk(mission, trajectory, summary, [level], samples,
                                          seed=0, observe_at=t, workers=workers,
                                          keep_verified=keep_verified)
        wall = time.perf_counter() - start
        if samples_dir is not None:
            samples_dir.mkdir(parents=True, exist_ok=True)
            result.samples.to_parquet(samples_dir / f"{level.name}_T{t:g}_K{samples}.parquet")
        done.append({"level": level.name,
                     "position_variance_m2": list(level.uncertainties[0].position_variance),
                     "observe_at_s": t, "samples": samples, "workers": workers,
                     "keep_verified": keep_verified, **loop_figures(result), "wall_s": wall})
        print(json.dumps(done[-1]), flush=True)
        figures = {"mission": "specs/handover.stl", "cells": done, **machine()}
        finish(out, merged(out, "levels", figures), Checks())
    return figures


def table_row(samples: pd.DataFrame, first: int, delta: float = DELTA) -> dict[str, Any]:
    """One cell of the README's levels x T table from its samples.parquet rows: on the
    first ``first`` poses (the draw of K = ``first`` for the same seed: a level's positions
    come first in the draw, so K = 40 is the head of K = 100 with the attitude at its
    mean), open and closed P(violation) with the closed loop's Clopper-Pearson interval at
    1 - ``delta``, causes, the share verified at kappa, the poses solved (or kept
    hopeless) and their re-plan CPU-s."""
    rows = samples.iloc[:first]
    closed = violation_probability(rows["closed_robustness"].to_numpy(float), delta)
    return {"K": len(rows),
            "open": violation_probability(rows["robustness"].to_numpy(float), delta)[0],
            "closed": list(closed), **{name: int((rows["cause"] == name).sum())
                                       for name in CAUSES},
            "verified": float(rows["success"].mean()),
            "solved": int((rows["message"] != KEPT_MESSAGE).sum()),
            "cpu_s": float(rows["replan_cpu_time"].sum())}


def markdown_table(samples_dir: Path, first: int) -> str:
    """The levels x T table (README) over the cells in ``samples_dir`` (`run_table`'s
    files) that hold at least ``first`` poses, each on its first ``first``."""
    lines = ["| level (position variance) | T | open P(viol.) | closed P(viol.) [99 % CP] | "
             "start_violates | proven_unsat. | fell_short | verified at kappa | solved or "
             "kept hopeless | re-plan CPU-s |", "|---" * 10 + "|"]
    cells = {}
    for path in samples_dir.glob("*_T*_K*.parquet"):
        level, t, k = path.stem.rsplit("_", 2)
        if int(k[1:]) >= first:
            cells.setdefault((level, float(t[1:])), path)
    # the names and variances only: any frame's levels have them
    levels = paper_levels(ir.FrameUncertainty("operator", (0.0, 0.0, 0.0)))
    variances = {mean_attitude(lv).name: lv.uncertainties[0].position_variance[0]
                 for lv in levels}
    for level, t in sorted(cells):
        r = table_row(pd.read_parquet(cells[level, t]), first)
        lo, hi = r["closed"][1:]
        lines.append(
            f"| {level.split('_')[0].lstrip('p')} ({variances[level]:g} m^2) | {t:g} s | "
            f"{r['open']:.3f} "
            f"| {r['closed'][0]:.3f} [{lo:.3f}, {hi:.3f}] | {r['start_violates']} | "
            f"{r['proven_unsatisfiable']} | {r['fell_short']} | {r['verified']:.3f} | "
            f"{r['solved']} | {r['cpu_s']:.0f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("plan", type=Path, help="a plan folder of specs/handover.stl")
    parser.add_argument("--samples", type=int, default=500)
    parser.add_argument("--from-scratch", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--observe-at", default="0",
                        help="T [s]; with --levels paper, a comma-separated list")
    parser.add_argument("--levels", choices=("level1", "paper", "scratch"),
                        default="level1",
                        help="level1: level 1 timed against plans from scratch; paper: "
                             "the table of the four levels x observation times; scratch: "
                             "only the --from-scratch plans of level1 (to run beside it)")
    parser.add_argument("--cells", default=None, metavar="L:T,...",
                        help="with --levels paper: the cells in this order (level 1-4 : "
                             "T [s]) instead of every level at every --observe-at")
    parser.add_argument("--samples-dir", type=Path, default=None,
                        help="write each cell's samples.parquet here")
    parser.add_argument("--keep-verified", action="store_true",
                        help="poses the plan already satisfies at kappa keep it")
    parser.add_argument("--log", type=Path, default=None,
                        help="level1: a JSON line per pose as it comes")
    parser.add_argument("--out", type=Path, default=OUT)
    parser.add_argument("--table", type=int, default=None, metavar="K",
                        help="print the levels x T table of the cells in --samples-dir on "
                             "their first K poses, and exit")
    arguments = parser.parse_args()
    if arguments.table is not None:
        if arguments.samples_dir is None:
            parser.error("--table reads the cells of --samples-dir")
        print(markdown_table(arguments.samples_dir, arguments.table))
        return
    times = [float(t) for t in arguments.observe_at.split(",")]
    if arguments.levels == "scratch":
        figures = run_scratch(arguments.plan, arguments.from_scratch, arguments.samples,
                              arguments.out)
    elif arguments.levels == "paper":
        cells = table_cells(times) if arguments.cells is None else [
            (int(level), float(t)) for level, t in
            (cell.split(":") for cell in arguments.cells.split(","))]
        figures = run_table(arguments.plan, arguments.samples, cells, arguments.workers,
                            arguments.out, arguments.samples_dir, arguments.keep_verified)
    else:
        if len(times) != 1:
            parser.error("--levels level1 takes one --observe-at")
        figures = run(arguments.plan, arguments.samples, arguments.from_scratch,
                      arguments.workers, times[0], arguments.out, arguments.samples_dir,
                      arguments.keep_verified, arguments.log)
    print(json.dumps(figures, indent=2))


if __name__ == "__main__":
    main()
