"""Planner benchmark, on demand: pytest -m benchmark -s tests/test_benchmarks_planner.py"""

import pytest


@pytest.mark.benchmark
def test_planner_benchmark():
    from benchmarks.bench_planner import run

    figures = run(repeats=3, smooth=True)
    exact = [r for r in figures["rows"] if r["method"] == "exact"]
    assert all(r["verified_robustness"] >= 0.2 for r in exact)
