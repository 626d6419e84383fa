"""Energy-weight comparison, on demand:
pytest -m benchmark -s tests/test_benchmarks_energy_weight.py"""

import pytest


@pytest.mark.benchmark
def test_energy_weight_benchmark():
    from benchmarks.bench_energy_weight import run

    rows = run()["rows"]
    assert all(r["success"] for r in rows)  # both weights satisfy the mission
