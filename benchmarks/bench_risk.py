"""Benchmark: risk analysis of the example handover flight at the paper's four uncertainty
levels, vectorised against `Mission.robustness` per realisation in the same run (see
README, Benchmarks)."""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pandas as pd

from benchmarks.figures import RESULTS, Checks, finish
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.experiments.risk.analysis import (
    analyse_risk,
    frame_uncertainty,
    paper_levels,
    sample_frame_poses,
)
from stlmission.experiments.risk.defaults import SAMPLES
from stlmission.mission import load_mission

ROOT = Path(__file__).resolve().parents[1]
OUT = RESULTS / "risk.json"
EXAMPLE = ROOT / "specs" / "examples" / "handover_trajectory.csv"


def run(samples: int = SAMPLES, repeats: int = 5, loop_subset: int = 300,
        out: Path = OUT) -> dict:
    """Times `analyse_risk` (median of ``repeats``) [s], its peak traced memory [MiB] and
    the one-by-one loop over ``loop_subset`` poses of level 1 (extrapolated to all levels);
    checks the loop gives the same robustness and every run the same risk table."""
    mission = load_mission(ROOT / "specs" / "handover.stl")
    trajectory = pd.read_csv(EXAMPLE)
    levels = paper_levels(frame_uncertainty(mission.ir, "operator"))
    analyse_risk(mission.compiled, trajectory, samples=200, levels=levels)  # warm caches

    times, tables = [], []
    for _ in range(repeats):
        start = time.perf_counter()
        result = analyse_risk(mission.compiled, trajectory, samples=samples, levels=levels)
        times.append(time.perf_counter() - start)
        tables.append(result.table)

    tracemalloc.start()
    tables.append(analyse_risk(mission.compiled, trajectory, samples=samples,
                               levels=levels).table)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()

    # one by one on a subset of level 1: the same draws as analyse_risk's level 1 (seed 0,
    # first child of the SeedSequence)
    subset = min(loop_subset, samples)
    poses = sample_frame_poses(levels[0].uncertainties[0], samples, np.random.default_rng(
        np.random.SeedSequence(0).spawn(len(levels))[0]))
    start = time.perf_counter()
    single = [mission.robustness(trajectory, frames={
        "operator": FramePose(poses.position[i], poses.rotation[i])}) for i in range(subset)]
    loop_subset_s = time.perf_counter() - start
    batch_rho = result.samples.loc[result.samples["level"] == levels[0].name, "robustness"]
    loop_total = loop_subset_s * len(levels) * samples / subset

    checks = Checks()
    checks.require("vectorised_equals_loop",
                   np.allclose(single, batch_rho.to_numpy()[:subset], atol=1e-12),
                   "the batch and one-by-one robustness differ")
    checks.require("tables_equal_across_runs", all(t.equals(tables[0]) for t in tables),
                   "analyse_risk gave different risk tables for the same seed")
    exact = result.table[result.table["semantics"] == "exact"]
    figures = {
        "levels": len(levels),
        "samples_per_level": samples,
        "trajectory": str(EXAMPLE.relative_to(ROOT)),
        "trajectory_samples": int(len(trajectory)),
        "repeats": repeats,
        "vectorised_median_s": statistics.median(times),
        "vectorised_times_s": times,
        "target_s": 2.0,
        "peak_traced_memory_mib": peak / 2**20,
        "one_by_one_subset": subset,
        "one_by_one_subset_s": loop_subset_s,
        "one_by_one_extrapolated_s": loop_total,
        "speedup": loop_total / statistics.median(times),
        "violation_probability": dict(zip(exact["level"], exact["violation_probability"],
                                          strict=True)),
        "cpu_count": os.cpu_count(),
        "machine": platform.machine(),
        "python": platform.python_version(),
        "numpy": np.__version__,
    }
    return finish(out, figures, checks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=SAMPLES)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--loop-subset", type=int, default=300)
    parser.add_argument("--out", type=Path, default=OUT)
    arguments = parser.parse_args()
    print(json.dumps(run(arguments.samples, arguments.repeats, arguments.loop_subset,
                         arguments.out), indent=2))


if __name__ == "__main__":
    main()
