"""Where benchmark figures go: ``benchmarks/results/<name>.json`` (git-ignored)."""

from __future__ import annotations

import json
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def write_figures(path: Path, figures: dict) -> None:
    """Writes ``figures`` as indented JSON to ``path``, creating its folder; non-JSON
    numbers (NumPy floats) are written as floats."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(figures, indent=2, default=float) + "\n")
