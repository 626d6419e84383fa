"""The replanner benchmark (run with -m benchmark)."""

import pytest


@pytest.mark.benchmark
def test_replanner_benchmark(tmp_path):
    from benchmarks.bench_replanner import run

    result = run(50, tmp_path / "replanner.json")
    assert result["triggered_runs"] > 0
    assert result["recovered_runs"] == result["triggered_runs"]
    assert result["runs_with_collision"] == 0  # no critical predicate violated in flight
    assert result["solve_time_median_s"] <= result["target_median_s"]
    assert result["solve_time_max_s"] <= result["target_max_s"]
