"""The front end's public entry points: mission files and lone formulas to IR."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from stlmission.compiler import ir
from stlmission.compiler.language.parse import parse_formula_text, parse_mission_text
from stlmission.compiler.language.resolve import load_declarations, resolve_formula, resolve_mission
from stlmission.compiler.normalize import normalize


def load_mission_ir(path: str | Path, params: Mapping[str, str | float] | None = None
                    ) -> ir.Mission:
    """Read, parse and check a mission file (with its includes); ``params`` override
    params by name, as ``{"v_max": "0.3 m/s"}`` or ``{"w": 0.0}``."""
    path = Path(path)
    declarations = load_declarations(path)
    return resolve_mission(declarations, str(path), params, path.read_text())


def parse_mission_ir(text: str, file: str = "<mission>",
                     params: Mapping[str, str | float] | None = None) -> ir.Mission:
    """Parse and check mission text; ``file`` names it in errors and anchors relative
    paths (vehicle, includes)."""
    declarations = parse_mission_text(text, file)
    if any(getattr(d, "kind", None) == "include" for d in declarations):
        return load_mission_ir(file, params) if Path(file).exists() else resolve_mission(
            declarations, file, params, text)
    return resolve_mission(declarations, file, params, text)


def parse_formula(text: str, signals: list[str] | tuple[str, ...], step: float = 1.0
                  ) -> ir.Formula:
    """A lone formula over plain (dimensionless) signals, normalised for evaluation.

    Intervals are in seconds (``always[0 s, 2 s]``) and must land on the ``step`` [s]
    grid. Example: ``parse_formula("always[0 s, 2 s] (x >= 0.5)", signals=["x"])``.
    """
    node = parse_formula_text(text)
    return normalize(resolve_formula(node, signals, step), step)
