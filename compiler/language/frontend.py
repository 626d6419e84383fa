"""The front end's public entry points: mission files and lone formulas to IR."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from stlmission.compiler import ir
from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.language.declarations import load_declarations
from stlmission.compiler.language.parse import parse_formula_text
from stlmission.compiler.language.resolve import resolve_formula, resolve_mission
from stlmission.compiler.normalize import normalize


def compile_file(path: str | Path, params: Mapping[str, str | float] | None = None
                 ) -> CompiledMission:
    """Read, parse, check and compile a mission file (with its includes); ``params``
    override params by name, as ``{"v_max": "0.3 m/s"}`` or ``{"w": 0.0}``."""
    path = Path(path)
    text = path.read_text()
    return resolve_mission(load_declarations(path, text), str(path), params, text)


def compile_text(text: str, file: str = "<mission>",
                 params: Mapping[str, str | float] | None = None) -> CompiledMission:
    """Parse, check and compile mission text; ``file`` names it in errors and anchors
    relative paths (vehicle, includes)."""
    return resolve_mission(load_declarations(Path(file), text), file, params, text)


def parse_formula(text: str, signals: list[str] | tuple[str, ...], step: float = 1.0
                  ) -> ir.Formula:
    """A lone formula over plain (dimensionless) signals, normalised for evaluation.

    Intervals are in seconds (``always[0 s, 2 s]``) and must land on the ``step`` [s]
    grid. Example: ``parse_formula("always[0 s, 2 s] (x >= 0.5)", signals=["x"])``.
    """
    node = parse_formula_text(text)
    return normalize(resolve_formula(node, signals, step), step)
