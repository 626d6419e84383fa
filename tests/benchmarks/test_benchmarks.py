"""Benchmarks, run on demand: pytest -m benchmark -s. They print and write figures;
they assert correctness, never wall-clock time."""

import pytest


@pytest.mark.benchmark
def test_robustness_benchmark():
    from benchmarks.bench_robustness import run

    figures = run()
    print(figures)
    assert figures["samples"] == 15_000
