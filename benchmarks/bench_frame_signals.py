"""Benchmark: what frame signals (`tool.position`) cost the exact evaluator. On K perturbed
flights: the handover (no frame signal) with today's signal lookup against the lookup
before frame signals existed, alternating in the same run (the hot path must not slow
down), and the tool-tip handover against the handover (the price of the kinematics)."""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from benchmarks.bench_robustness import random_trajectories
from benchmarks.figures import RESULTS, Checks, finish
from stlmission.compiler import ir
from stlmission.compiler.semantics.expressions import MonitorError, NumpyAlgebra
from stlmission.mission import load_mission

ROOT = Path(__file__).resolve().parents[1]
OUT = RESULTS / "frame_signals.json"
FLIGHT = ROOT / "specs" / "examples" / "handover_trajectory.csv"


def previous_signal(self: NumpyAlgebra, signals: Mapping[str, np.ndarray],
                    ref: ir.SignalRef) -> np.ndarray:
    """`NumpyAlgebra.signal` as it was before frame signals (no frame check)."""
    if ref.name not in signals:
        raise MonitorError(f"the formula needs signal '{ref.name}', which is not given")
    value = signals[ref.name]
    if ref.component is None:
        return value
    return value[ref.component : ref.component + 1]


def _median_time(run: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        run()
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def run(samples: int, repeats: int, out: Path) -> dict:
    handover = load_mission(ROOT / "specs" / "handover.stl")
    tool = load_mission(ROOT / "specs" / "handover_tool.stl")
    batch = random_trajectories(pd.read_csv(FLIGHT), samples, seed=0)
    checks = Checks()

    today = NumpyAlgebra.signal
    current, previous = [], []
    expected = handover.robustness(batch)
    for _ in range(repeats):  # alternate, so drifts of the machine hit both alike
        NumpyAlgebra.signal = previous_signal
        previous.append(_median_time(lambda: handover.robustness(batch), 1))
        before = handover.robustness(batch)
        NumpyAlgebra.signal = today
        current.append(_median_time(lambda: handover.robustness(batch), 1))
    checks.require("the previous lookup gives the same robustness",
                   np.array_equal(before, expected))
    tool_time = _median_time(lambda: tool.robustness(batch), repeats)
    tool_values = tool.robustness(batch)
    checks.require("the tool-tip robustness is finite", bool(np.isfinite(tool_values).all()))
    figures = {
        "samples": samples,
        "repeats": repeats,
        "handover_today_median_s": statistics.median(current),
        "handover_previous_lookup_median_s": statistics.median(previous),
        "hot_path_ratio": statistics.median(current) / statistics.median(previous),
        "handover_tool_median_s": tool_time,
        "tool_over_handover": tool_time / statistics.median(current),
    }
    return finish(out, figures, checks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=15_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", type=Path, default=OUT)
    arguments = parser.parse_args()
    result = run(arguments.samples, arguments.repeats, arguments.out)
    print(f"exact robustness, K = {result['samples']} flights (median of {result['repeats']}):")
    print(f"  handover: {result['handover_today_median_s']:.3f} s, with the lookup before "
          f"frame signals {result['handover_previous_lookup_median_s']:.3f} s "
          f"(ratio {result['hot_path_ratio']:.3f})")
    print(f"  handover_tool: {result['handover_tool_median_s']:.3f} s "
          f"(x{result['tool_over_handover']:.2f} the handover)")
    print(f"  written to {arguments.out}")


if __name__ == "__main__":
    main()
