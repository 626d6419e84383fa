"""Sweep benchmark, run on demand: pytest -m benchmark -s tests/test_benchmarks_sweep.py.
It prints and writes its figures (benchmarks/results/sweep.json): 1 vs 2 workers on 8
independent cells (target ratio <= 0.6) and the per-cell overhead of Dask vs the pool.
It asserts that the figures exist and are sane, never wall-clock targets (the machine is
shared)."""

import json

import pytest


@pytest.mark.benchmark
def test_sweep_benchmark():
    from benchmarks.bench_sweep import RESULTS, run

    figures = run()
    print(json.dumps(figures, indent=2))
    assert figures["cells"] >= 8
    assert figures["time_1_worker"] > 0 and figures["time_2_workers"] > 0
    assert figures["overhead_per_cell_pool"] > 0 and figures["overhead_per_cell_dask"] > 0
    assert json.loads(RESULTS.read_text())["ratio"] == figures["ratio"]
