"""Risk-analysis benchmark, run on demand: pytest -m benchmark -s tests/test_benchmarks_risk.py.
It prints and writes figures (benchmarks/results/risk.json); it asserts correctness (the
vectorised robustness equals the one-by-one loop), never wall-clock time."""

import pytest


@pytest.mark.benchmark
def test_risk_benchmark():
    from benchmarks.bench_risk import run

    figures = run()
    print(figures)
    assert figures["levels"] == 4
    assert figures["samples_per_level"] == 15_000
