"""Errors of the mission language: one base class, one subclass per kind.

Every error carries the source position it is about and one plain sentence. Only the CLI
prints them (with the source line and a caret); the library raises.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class SourceSpan:
    """Where a piece of mission text is: file, 1-based line and column, and its end."""

    file: str
    line: int
    column: int
    end_line: int
    end_column: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.column}"


def source_lines(text: str) -> list[str]:
    """The lines of a mission's text as its spans number them: broken at newlines only (a
    carriage return before one dropped), none after a final newline. `str.splitlines` also
    breaks at form feeds, U+001C-U+001E, U+0085 and U+2028-U+2029, which neither the
    parser nor an editor counts."""
    lines = text.split("\n")
    if text.endswith("\n"):
        lines.pop()
    return [line.removesuffix("\r") for line in lines]


class MissionError(Exception):
    """A problem with a mission, at a place in its text."""

    def __init__(self, span: SourceSpan | None, message: str, hint: str | None = None):
        super().__init__(message)
        self.span = span
        self.message = message
        self.hint = hint

    def __str__(self) -> str:
        where = f"{self.span}: " if self.span is not None else ""
        hint = f" ({self.hint})" if self.hint else ""
        return f"{where}error: {self.message}{hint}"


class MissionSyntaxError(MissionError):
    """The text does not follow the grammar."""


class UnknownNameError(MissionError):
    """A name is used that is not declared (a param, region, frame, predicate, signal)."""


class DuplicateNameError(MissionError):
    """A name is declared twice."""


class ReservedNameError(MissionError):
    """A declaration takes a name the language keeps for itself (``energy``, ...)."""


class UnitMismatchError(MissionError):
    """A number has a missing or wrong unit, or two sides of an operation disagree."""


class IntervalError(MissionError):
    """A time interval is reversed, negative or off the sample grid, or a value range
    (``e in [lo, hi]``) is reversed."""


class HorizonError(MissionError):
    """The formula looks further ahead than the mission's trajectory."""


class RegionError(MissionError):
    """A region is empty or malformed."""


class TypeMismatchError(MissionError):
    """A formula is used where a number is expected, or the other way round."""


class ParamOverrideError(MissionError):
    """A parameter override from the CLI or a sweep names no param or has the wrong unit."""


class MissionFileError(MissionError):
    """A mission, include or vehicle file cannot be read."""


class NumberError(MissionError):
    """A number is not finite, or a size (samples, an interval) is beyond the limits."""


class FormulaDepthError(MissionError):
    """A formula nests deeper than the documented limit (`limits.MAX_DEPTH`)."""


class FormulaArgumentError(MissionError, ValueError):
    """A bad argument to the Python API (``parse_formula(step=0)``); no place in a text."""


class MissionErrors(MissionError):
    """Several errors found in one pass, sorted by position; the first is the message."""

    def __init__(self, errors: list[MissionError]):
        ordered = sorted(
            errors,
            key=lambda e: (e.span.file, e.span.line, e.span.column) if e.span else ("", 0, 0),
        )
        first = ordered[0]
        super().__init__(first.span, first.message, first.hint)
        self.errors = ordered


def raise_collected(errors: list[MissionError]) -> None:
    """Raise nothing, the single error, or all of them together; an error met twice (a
    bad param read by two declarations) is raised once."""
    seen: set[tuple[SourceSpan | None, str]] = set()
    unique = []
    for error in errors:
        if (error.span, error.message) not in seen:
            seen.add((error.span, error.message))
            unique.append(error)
    errors = unique
    if len(errors) == 1:
        raise errors[0]
    if errors:
        raise MissionErrors(errors)


def suggest(name: str, known: Iterable[str]) -> str | None:
    """A "did you mean" hint: the closest of ``known`` to ``name``, if any is close."""
    matches = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    return f"did you mean '{matches[0]}'?" if matches else None


def unknown_name(name: str, span: SourceSpan, what: str, known: Iterable[str]
                 ) -> UnknownNameError:
    """The error for an undeclared ``what`` (param, region, frame, name) with a hint."""
    return UnknownNameError(span, f"unknown {what} '{name}'", suggest(name, known))


class PlanningError(ValueError):
    """The mission cannot be planned as given (no vehicle, a vehicle kind the planner
    does not support yet, no start state). Not about a place in the text."""
