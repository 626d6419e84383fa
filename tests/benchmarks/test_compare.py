"""The A/B harness runs the command in each checkout with that checkout's interpreter and
compares the figure each run wrote."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from benchmarks.compare import compare, main, metric

SCRIPT = """import json, pathlib, sys
pathlib.Path("results").mkdir(exist_ok=True)
# which interpreter ran: the checkout's own .venv/bin/python
assert pathlib.Path(sys.executable).parent.parent.parent == pathlib.Path.cwd(), sys.executable
pathlib.Path("results/figures.json").write_text(json.dumps({"rows": [{"t": %r}, {"t": 1.0}]}))
"""


def _checkout(folder: Path, first: float) -> Path:
    """A checkout whose benchmark writes rows with t = ``first`` and 1.0."""
    (folder / ".venv" / "bin").mkdir(parents=True)
    (folder / ".venv" / "bin" / "python").symlink_to(sys.executable)
    (folder / "bench.py").write_text(SCRIPT % first)
    return folder


def test_each_checkout_runs_its_own_script_with_its_own_python(tmp_path: Path) -> None:
    old, new = _checkout(tmp_path / "old", 3.0), _checkout(tmp_path / "new", 1.0)

    sides = compare(old, new, ["python", "bench.py"], runs=2,
                    results="results/figures.json", key="rows.*.t")

    assert [side.values for side in sides] == [(4.0, 4.0), (2.0, 2.0)]


def test_the_ratio_is_old_median_over_new_median(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    old, new = _checkout(tmp_path / "old", 3.0), _checkout(tmp_path / "new", 1.0)

    main(["--old", str(old), "--new", str(new), "--runs", "1", "--results",
          "results/figures.json", "--metric", "rows.0.t", "--", "python", "bench.py"])

    assert "speed new/old = 3.000" in capsys.readouterr().out


def test_a_dotted_key_reads_nested_figures() -> None:
    figures = {"a": {"b": [{"c": 1}, {"c": 2.5}]}}

    assert metric(figures, "a.b.1.c") == 2.5
    assert metric(figures, "a.b.*.c") == 3.5
