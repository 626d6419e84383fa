"""Where a key of a sweep config is: tomllib gives no positions, so the line and column of
a dotted key are found in the text, and `SweepConfigError` points there."""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from stlmission.compiler.language.errors import MissionError, SourceSpan, source_lines

__all__ = ["KeyLocator", "SweepConfigError", "position_of"]


class SweepConfigError(MissionError):
    """A problem in a sweep config, at the line of the key it is about."""


class KeyLocator:
    """Find the line and column of a dotted key in TOML text (tables, arrays of tables,
    dotted keys, inline tables' first level)."""

    _HEADER = re.compile(r"^\s*(\[\[?)\s*([^\]]+?)\s*\]\]?")
    _KEY = re.compile(r"^(\s*)([A-Za-z0-9_\-\"'.]+(?:\s*\.\s*[A-Za-z0-9_\-\"']+)*)\s*=")

    def __init__(self, path: Path, text: str):
        self.path = path
        self.lines = source_lines(text)
        self.positions: dict[str, tuple[int, int, int]] = {}
        table: list[str] = []
        counters: dict[str, int] = {}
        for number, line in enumerate(self.lines, start=1):
            stripped = line.split("#", 1)[0] if '"' not in line else line
            header = self._HEADER.match(stripped)
            if header:
                parts = _split_key(header.group(2))
                key = ".".join(parts)
                if header.group(1) == "[[":
                    index = counters.get(key, 0)
                    counters[key] = index + 1
                    table = [*parts, str(index)]
                    self._remember(key, number, line, header.group(2))
                else:
                    table = parts
                self._remember(".".join(table), number, line, header.group(2))
                continue
            match = self._KEY.match(stripped)
            if match:
                parts = _split_key(match.group(2))
                self._remember(".".join([*table, *parts]), number, line, match.group(2))
                rest = stripped[match.end():]
                for inner in re.finditer(r"([A-Za-z0-9_]+)\s*=", rest):
                    if rest.lstrip().startswith(("{", "[")):
                        self._remember(".".join([*table, *parts, inner.group(1)]), number,
                                       line, inner.group(1))

    def _remember(self, key: str, number: int, line: str, token: str) -> None:
        if key in self.positions:
            return
        column = line.find(token.strip()) + 1 or 1
        self.positions[key] = (number, column, column + len(token.strip()))

    def span(self, key: str) -> SourceSpan:
        """The span of ``key`` or of its nearest enclosing table that appears in the text."""
        parts = key.split(".")
        while parts:
            found = self.positions.get(".".join(parts))
            if found:
                line, column, end = found
                return SourceSpan(str(self.path), line, column, line, end)
            parts.pop()
        return SourceSpan(str(self.path), 1, 1, 1, 2)

    def table(self, data: Mapping[str, Any], key: str) -> dict[str, Any]:
        """``data[key]`` (empty when absent), which must be a table."""
        value = data.get(key, {})
        if not isinstance(value, dict):
            raise self.error(key, "must be a table")
        return value

    def error(self, key: str, sentence: str) -> SweepConfigError:
        return SweepConfigError(self.span(key), f"{key}: {sentence}")


def _split_key(text: str) -> list[str]:
    return [part.strip().strip("\"'") for part in text.split(".")]


def position_of(message: str, text: str) -> tuple[int, int]:
    """Line and column of a tomllib error message ("at line L, column C", or "at end of
    document": the last line)."""
    match = re.search(r"line (\d+), column (\d+)", message)
    if match:
        return int(match.group(1)), int(match.group(2))
    lines = source_lines(text.rstrip("\n")) or [""]
    return len(lines), len(lines[-1]) + 1
