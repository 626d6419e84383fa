"""Where benchmark figures go (``benchmarks/results/<name>.json``, git-ignored) and the
correctness checks every benchmark records beside them."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).resolve().parent / "results"


class Checks:
    """The correctness claims a benchmark's figures rely on, by name: each held or not."""

    def __init__(self) -> None:
        self.held: dict[str, bool] = {}
        self.details: dict[str, str] = {}

    def require(self, name: str, held: bool, detail: str = "") -> None:
        """Records whether claim ``name`` held; ``detail`` says what was seen if not."""
        self.held[name] = bool(held)
        if not held:
            self.details[name] = detail

    def failed(self) -> list[str]:
        return [name for name, held in self.held.items() if not held]


def write_figures(path: Path, figures: dict[str, Any]) -> None:
    """Writes ``figures`` as indented JSON to ``path``, creating its folder; non-JSON
    numbers (NumPy floats) are written as floats."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(figures, indent=2, default=float) + "\n")


def finish(path: Path, figures: dict[str, Any], checks: Checks) -> dict[str, Any]:
    """Writes ``figures`` with the checks under ``"checks"`` to ``path`` (kept even when a
    check failed, to see why), then raises AssertionError naming every failed check."""
    figures = {**figures, "checks": dict(checks.held)}
    write_figures(path, figures)
    if checks.failed():
        raise AssertionError("benchmark checks failed: " + "; ".join(
            f"{name} ({checks.details[name]})" for name in checks.failed()))
    return figures
