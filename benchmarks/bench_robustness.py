"""Benchmark: exact robustness of the handover formula for K = 15,000 trajectories.

Random trajectories of 171 samples: the shipped example flight plus smooth random
perturbations. Times the vectorised batch evaluation (median of repeats) and, in the
same run, a straightforward per-trace loop over a subset (extrapolated to K).
Run: python -m benchmarks.bench_robustness  (writes benchmarks/results/robustness.json)
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import numpy as np
import pandas as pd

from benchmarks.figures import write_figures
from stlmission.mission import load_mission

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "robustness.json"


def random_trajectories(base: pd.DataFrame, count: int, seed: int) -> dict[str, np.ndarray]:
    """``count`` perturbed copies of ``base``: each column plus a random smooth offset."""
    rng = np.random.default_rng(seed)
    t = base["t"].to_numpy()
    phase = rng.uniform(0, 2 * np.pi, (count, 1))
    out = {}
    for column in base.columns:
        values = base[column].to_numpy()
        amplitude = 0.2 * (np.std(values) + 0.05)
        wave = amplitude * rng.standard_normal((count, 1)) * np.sin(0.4 * t + phase)
        out[column] = values[None, :] + wave
    return out


def run(samples: int = 15_000, repeats: int = 5, loop_subset: int = 300) -> dict:
    mission = load_mission(ROOT / "specs" / "handover.stl")
    base = pd.read_csv(ROOT / "specs" / "examples" / "handover_trajectory.csv")
    batch = random_trajectories(base, samples, seed=0)
    mission.robustness({k: v[:10] for k, v in batch.items()})  # warm caches

    batch_times = []
    for _ in range(repeats):
        start = time.perf_counter()
        values = mission.robustness(batch)
        batch_times.append(time.perf_counter() - start)

    start = time.perf_counter()
    single = [mission.robustness({k: v[i] for k, v in batch.items()})
              for i in range(loop_subset)]
    loop_time = (time.perf_counter() - start) * samples / loop_subset
    assert np.allclose(single, values[:loop_subset])

    figures = {
        "samples": samples,
        "trajectory_samples": int(base.shape[0]),
        "batch_median_s": statistics.median(batch_times),
        "batch_times_s": batch_times,
        "loop_extrapolated_s": loop_time,
        "loop_subset": loop_subset,
        "speedup": loop_time / statistics.median(batch_times),
        "satisfied_fraction": float(np.mean(values > 0)),
        "target_s": 0.5,
    }
    write_figures(RESULTS, figures)
    return figures


if __name__ == "__main__":
    result = run()
    print(f"exact robustness, K = {result['samples']}, {result['trajectory_samples']} samples:")
    print(f"  batch (median of {len(result['batch_times_s'])}): "
          f"{result['batch_median_s']:.3f} s   (target <= {result['target_s']} s)")
    print(f"  per-trace loop (extrapolated from {result['loop_subset']}): "
          f"{result['loop_extrapolated_s']:.1f} s   speed-up x{result['speedup']:.0f}")
    print(f"  written to {RESULTS}")
