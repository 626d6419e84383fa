"""The front end's public entry points: mission files and lone formulas to IR.

A `RecursionError` never leaves them: the depth checks keep the front end and the
backends within Python's recursion limit, and should one be missed, the error becomes the
depth error at the top of the text.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TypeVar

from stlmission.compiler import ir
from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.language.declarations import load_declarations
from stlmission.compiler.language.errors import (
    FormulaArgumentError,
    FormulaDepthError,
    SourceSpan,
)
from stlmission.compiler.language.limits import MAX_DEPTH
from stlmission.compiler.language.parse import parse_formula_text
from stlmission.compiler.language.resolve import resolve_formula, resolve_mission
from stlmission.compiler.language.source_files import read_source
from stlmission.compiler.normalize import normalize

T = TypeVar("T")


def compile_file(path: str | Path, params: Mapping[str, str | float] | None = None
                 ) -> CompiledMission:
    """Read, parse, check and compile a mission file (with its includes); ``params``
    override params by name, as ``{"v_max": "0.3 m/s"}`` or ``{"w": 0.0}``."""
    path = Path(path)
    text = read_source(path, str(path))
    return _bounded(str(path), lambda: resolve_mission(
        load_declarations(path, text), str(path), params, text))


def compile_text(text: str, file: str = "<mission>",
                 params: Mapping[str, str | float] | None = None) -> CompiledMission:
    """Parse, check and compile mission text; ``file`` names it in errors and anchors
    relative paths (vehicle, includes)."""
    return _bounded(file, lambda: resolve_mission(
        load_declarations(Path(file), text), file, params, text))


def parse_formula(text: str, signals: list[str] | tuple[str, ...], step: float = 1.0
                  ) -> ir.Formula:
    """A lone formula over plain (dimensionless) signals, normalised for evaluation.

    Intervals are in seconds (``always[0 s, 2 s]``) and must land on the ``step`` [s]
    grid, a positive finite number (else `FormulaArgumentError`, a ValueError). Example:
    ``parse_formula("always[0 s, 2 s] (x >= 0.5)", signals=["x"])``.
    """
    if isinstance(step, bool) or not isinstance(step, numbers.Real) or not (
        math.isfinite(step) and step > 0
    ):
        raise FormulaArgumentError(None, f"the step must be positive and finite, not {step!r}")
    node = parse_formula_text(text)
    return _bounded("<formula>", lambda: normalize(resolve_formula(node, signals, step), step))


def _bounded(file: str, build: Callable[[], T]) -> T:
    try:
        return build()
    except RecursionError:
        raise FormulaDepthError(
            SourceSpan(file, 1, 1, 1, 2),
            f"the mission nests deeper than the backends can walk; the limit is {MAX_DEPTH} "
            "levels",
        ) from None
