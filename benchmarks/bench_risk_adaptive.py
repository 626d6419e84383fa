"""Benchmark: risk with the loop closed on the handover (issue 14 part 4): level 1 of the
paper with the attitude at its mean, the pose known at T = 0 s; K re-plans on 2 workers
against plans made from scratch for the first poses in the same run (see README,
"Risk with the loop closed")."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
import pandas as pd

from benchmarks.figures import RESULTS, Checks, finish
from stlmission.compiler.planning.planner import plan_mission
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.experiments.risk.adaptive import analyse_adaptive_risk
from stlmission.experiments.risk.causes import CAUSES
from stlmission.experiments.risk.sampling import RiskLevel, paper_levels, sample_frame_poses
from stlmission.mission import load_mission

ROOT = Path(__file__).resolve().parents[1]
OUT = RESULTS / "risk_adaptive.json"


def run(plan_dir: Path, samples: int = 500, from_scratch: int = 100, workers: int = 2,
        observe_at: float = 0.0, out: Path = OUT) -> dict:
    """Times K = ``samples`` closed-loop re-plans on ``workers`` processes and
    ``from_scratch`` plans made from scratch, one by one in this process, for the first
    poses of the same draw; the ratio compares the two in this run."""
    mission = load_mission(ROOT / "specs" / "handover.stl")
    trajectory = pd.read_parquet(plan_dir / "trajectory.parquet")
    summary = pd.read_parquet(plan_dir / "plan.parquet").iloc[0]
    u = dataclasses.replace(paper_levels()[0].uncertainties[0], rpy_variance=(0.0, 0.0, 0.0))
    level = RiskLevel("p1_hum_attitude_mean", (u,))

    start = time.perf_counter()
    result, _ = analyse_adaptive_risk(mission, trajectory, summary, [level], samples,
                                      seed=0, observe_at=observe_at, workers=workers,
                                      progress=True)
    adaptive_s = time.perf_counter() - start

    poses = sample_frame_poses(u, samples, np.random.default_rng(
        np.random.SeedSequence(0).spawn(1)[0]))
    start = time.perf_counter()
    scratch = []
    for k in range(min(from_scratch, samples)):
        posed = dataclasses.replace(mission.compiled, poses={
            **mission.compiled.poses,
            "operator": FramePose(poses.position[k], poses.rotation[k])})
        scratch.append(plan_mission(posed).robustness)
    scratch_s = time.perf_counter() - start

    table, rows = result.table, result.samples
    open_row = table[table["loop"] == "open"].iloc[0]
    closed_row = table[table["loop"] == "closed"].iloc[0]
    checks = Checks()
    checks.require("same_poses_in_both_loops", bool(np.allclose(
        rows["operator_x"], poses.position[:, 0])), "the loops were scored on other poses")
    figures = {
        "mission": "specs/handover.stl",
        "level": level.name,
        "position_variance_m2": list(u.position_variance),
        "rpy_variance_rad2": list(u.rpy_variance),
        "observe_at_s": observe_at,
        "samples": samples,
        "workers": workers,
        "open_violation_probability": float(open_row["violation_probability"]),
        "closed_violation_probability": float(closed_row["violation_probability"]),
        "closed_violation_interval": [float(closed_row["violation_lower"]),
                                      float(closed_row["violation_upper"])],
        "cause_split": {name: float(closed_row[f"cause_{name}"]) for name in CAUSES},
        "closed_success_at_kappa": float(rows["success"].mean()),
        "adaptive_wall_s": adaptive_s,
        "from_scratch_plans": len(scratch),
        "from_scratch_wall_s": scratch_s,
        "from_scratch_100_equivalent_s": scratch_s * 100 / max(1, len(scratch)),
        "ratio_adaptive_to_100_from_scratch": adaptive_s / (scratch_s * 100 / max(1, len(
            scratch))),
        "replan_time_median_s": float(rows["replan_time"].median()),
        "cpu_count": os.cpu_count(),
        "machine": platform.machine(),
        "python": platform.python_version(),
    }
    return finish(out, figures, checks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("plan", type=Path, help="a plan folder of specs/handover.stl")
    parser.add_argument("--samples", type=int, default=500)
    parser.add_argument("--from-scratch", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--observe-at", type=float, default=0.0)
    parser.add_argument("--out", type=Path, default=OUT)
    arguments = parser.parse_args()
    print(json.dumps(run(arguments.plan, arguments.samples, arguments.from_scratch,
                         arguments.workers, arguments.observe_at, arguments.out), indent=2))


if __name__ == "__main__":
    main()
