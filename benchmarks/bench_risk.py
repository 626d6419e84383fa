"""Benchmark: risk analysis of a handover plan at the paper's four uncertainty levels.

All four levels of eq. humanPoses at K = 15,000 operator poses each (60,000 exact
robustness evaluations of the handover formula on one fixed 171-sample trajectory):
median wall-clock time of `analyse_risk` (sampling, vectorised robustness, risk tables)
over repeats and its peak traced memory (tracemalloc, NumPy allocations included), and
in the same run the straightforward alternative: `Mission.robustness` called once per
realisation, timed on a subset (default 300 poses of level 1) and extrapolated linearly
to 4 x 15,000. The trajectory is the shipped example handover flight
(specs/examples/handover_trajectory.csv) when present, else the hand-made plan of
tests/test_risk.py.
Run: python -m benchmarks.bench_risk  (writes benchmarks/results/risk.json)
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pandas as pd

from benchmarks.figures import write_figures
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.experiments.risk.analysis import (
    analyse_risk,
    paper_levels,
    piecewise_linear_trajectory,
    sample_frame_poses,
)
from stlmission.mission import load_mission

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "risk.json"
EXAMPLE = ROOT / "specs" / "examples" / "handover_trajectory.csv"

WAYPOINTS = [(-1.8, 0.0, 1.0), (-1.5, 1.5, 1.2), (2.4, 2.0, 1.3), (1.9, 1.5, 1.2),
             (1.0, 1.0, 1.0), (0.9, 0.9, 1.0)]
TIMES = [0.0, 1.2, 3.5, 10.0, 13.5, 17.0]


def handover_trajectory() -> tuple[pd.DataFrame, str]:
    """The benchmark's trajectory and where it comes from."""
    if EXAMPLE.exists():
        return pd.read_csv(EXAMPLE), str(EXAMPLE.relative_to(ROOT))
    return piecewise_linear_trajectory(WAYPOINTS, TIMES, 0.1, 17.0), "piecewise-linear"


def run(samples: int = 15_000, repeats: int = 5, loop_subset: int = 300,
        write: bool = True) -> dict:
    """Time and measure; return the figures (and write them to ``RESULTS``)."""
    mission = load_mission(ROOT / "specs" / "handover.stl")
    trajectory, source = handover_trajectory()
    levels = paper_levels()
    analyse_risk(mission.compiled, trajectory, samples=200, levels=levels)  # warm caches

    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        result = analyse_risk(mission.compiled, trajectory, samples=samples, levels=levels)
        times.append(time.perf_counter() - start)

    tracemalloc.start()
    analyse_risk(mission.compiled, trajectory, samples=samples, levels=levels)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()

    # one by one: Mission.robustness per realisation, on a subset of level 1
    # (the same draws as analyse_risk's level 1: seed 0, first child of the SeedSequence)
    poses = sample_frame_poses(levels[0].uncertainties[0], samples, np.random.default_rng(
        np.random.SeedSequence(0).spawn(len(levels))[0]))
    start = time.perf_counter()
    single = [mission.robustness(trajectory, frames={
        "operator": FramePose(poses.position[i], poses.rotation[i])})
        for i in range(loop_subset)]
    loop_subset_s = time.perf_counter() - start
    batch_rho = result.samples.loc[result.samples["level"] == levels[0].name, "robustness"]
    assert np.allclose(single, batch_rho.to_numpy()[:loop_subset], atol=1e-12)
    loop_total = loop_subset_s * len(levels) * samples / loop_subset

    exact = result.table[result.table["semantics"] == "exact"]
    figures = {
        "levels": len(levels),
        "samples_per_level": samples,
        "trajectory": source,
        "trajectory_samples": int(len(trajectory)),
        "repeats": repeats,
        "vectorised_median_s": statistics.median(times),
        "vectorised_times_s": times,
        "target_s": 2.0,
        "peak_traced_memory_mib": peak / 2**20,
        "one_by_one_subset": loop_subset,
        "one_by_one_subset_s": loop_subset_s,
        "one_by_one_extrapolated_s": loop_total,
        "speedup": loop_total / statistics.median(times),
        "violation_probability": dict(zip(exact["level"], exact["violation_probability"],
                                          strict=False)),
        "cpu_count": os.cpu_count(),
        "machine": platform.machine(),
        "python": platform.python_version(),
        "numpy": np.__version__,
    }
    if write:
        write_figures(RESULTS, figures)
    return figures


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
