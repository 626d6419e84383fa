"""Benchmark: exact robustness of the handover formula on K perturbed 171-sample flights,
vectorised against a per-trace loop in the same run (see README, Benchmarks)."""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
import pandas as pd

from benchmarks.figures import RESULTS, Checks, finish
from stlmission.mission import load_mission

ROOT = Path(__file__).resolve().parents[1]
OUT = RESULTS / "robustness.json"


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


def run(samples: int = 15_000, repeats: int = 5, loop_subset: int = 300,
        out: Path = OUT) -> dict:
    """Times the batch (median of ``repeats``) and the loop over ``loop_subset`` traces
    (extrapolated to ``samples``) [s]; checks both give the same robustness."""
    mission = load_mission(ROOT / "specs" / "handover.stl")
    base = pd.read_csv(ROOT / "specs" / "examples" / "handover_trajectory.csv")
    batch = random_trajectories(base, samples, seed=0)
    mission.robustness({k: v[:10] for k, v in batch.items()})  # warm caches

    batch_times = []
    for _ in range(repeats):
        start = time.perf_counter()
        values = mission.robustness(batch)
        batch_times.append(time.perf_counter() - start)

    subset = min(loop_subset, samples)
    start = time.perf_counter()
    single = [mission.robustness({k: v[i] for k, v in batch.items()}) for i in range(subset)]
    loop_time = (time.perf_counter() - start) * samples / subset

    checks = Checks()
    checks.require("batch_equals_loop", np.allclose(single, values[:subset]),
                   f"largest difference {np.max(np.abs(np.subtract(single, values[:subset])))}")
    figures = {
        "samples": samples,
        "trajectory_samples": int(base.shape[0]),
        "batch_median_s": statistics.median(batch_times),
        "batch_times_s": batch_times,
        "loop_extrapolated_s": loop_time,
        "loop_subset": subset,
        "speedup": loop_time / statistics.median(batch_times),
        "satisfied_fraction": float(np.mean(values > 0)),
        "target_s": 0.5,
    }
    return finish(out, figures, checks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=15_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--loop-subset", type=int, default=300)
    parser.add_argument("--out", type=Path, default=OUT)
    arguments = parser.parse_args()
    result = run(arguments.samples, arguments.repeats, arguments.loop_subset, arguments.out)
    print(f"exact robustness, K = {result['samples']}, {result['trajectory_samples']} samples:")
    print(f"  batch (median of {len(result['batch_times_s'])}): "
          f"{result['batch_median_s']:.3f} s   (target <= {result['target_s']} s)")
    print(f"  per-trace loop (extrapolated from {result['loop_subset']}): "
          f"{result['loop_extrapolated_s']:.1f} s   speed-up x{result['speedup']:.0f}")
    print(f"  written to {arguments.out}")


if __name__ == "__main__":
    main()
