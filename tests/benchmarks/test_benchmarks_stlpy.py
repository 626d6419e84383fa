"""stlpy side-by-side benchmark, on demand (needs `pip install .[bench]`):
pytest -m benchmark -s tests/test_benchmarks_stlpy.py"""

import pytest


@pytest.mark.benchmark
def test_stlpy_benchmark():
    pytest.importorskip("stlpy")
    from benchmarks.bench_stlpy import run

    figures = run()
    ours = [r for r in figures["rows"] if r["tool"] == "stlmission"]
    assert len(ours) == 7
    assert all(r["success"] and r["robustness"] > 0 for r in ours)
