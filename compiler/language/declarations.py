"""Declarations of a mission: reading includes, selecting `when` blocks, and sorting the
declarations into tables by kind, each name declared once."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from stlmission.compiler.language import syntax as s
from stlmission.compiler.language.errors import (
    DuplicateNameError,
    MissionError,
    MissionFileError,
    ParamOverrideError,
    ReservedNameError,
    UnknownNameError,
    suggest,
)
from stlmission.compiler.language.parse import parse_mission_text
from stlmission.compiler.language.source_files import read_source
from stlmission.compiler.language.units import UNIT_SYMBOLS

# Names of the plan objective's terms (`minimize w * energy - robustness`).
RESERVED = frozenset({"energy", "robustness"})

# Declarations a mission has at most once, by their keyword.
_SINGLE_KEYWORDS: dict[type, str] = {
    s.MissionDecl: "mission", s.VehicleDecl: "vehicle", s.HorizonDecl: "horizon",
    s.StepDecl: "step", s.ExtendDecl: "extend", s.StartDecl: "start", s.PlanDecl: "plan",
}

Named = s.ParamDecl | s.ChoiceDecl | s.DefDecl | s.RegionDecl | s.FrameDecl


@dataclass
class Declarations:
    """The declarations that count (after `when` selection), by kind and name."""

    singles: dict[str, s.Declaration] = field(default_factory=dict)  # keyword -> declaration
    params: dict[str, s.ParamDecl | s.ChoiceDecl] = field(default_factory=dict)
    defs: dict[str, s.DefDecl] = field(default_factory=dict)
    regions: dict[str, s.RegionDecl] = field(default_factory=dict)
    frames: dict[str, s.FrameDecl] = field(default_factory=dict)
    uncertainties: list[s.UncertaintyDecl] = field(default_factory=list)


def load_declarations(path: Path, text: str | None = None) -> list[s.Declaration]:
    """Parse a mission file (or ``text`` given as its contents) and the files it
    includes, in order; includes are relative to ``path``."""
    text = read_source(path, str(path)) if text is None else text
    return _expand_includes(parse_mission_text(text, str(path)), path, [])


def declared_params(declarations: list[s.Declaration]) -> dict[str, bool]:
    """The params that ``declarations`` (`load_declarations`') declare, also inside `when`
    blocks: name -> whether it is a ``choice`` (one that picks `when` blocks)."""
    names: dict[str, bool] = {}
    pending = list(declarations)
    while pending:
        entry = pending.pop(0)
        if isinstance(entry, s.WhenBlock):
            pending[:0] = entry.body
        elif isinstance(entry, s.ChoiceDecl | s.ParamDecl):
            names[entry.name] = isinstance(entry, s.ChoiceDecl)
    return names


def _expand_includes(declarations: list[s.Declaration], path: Path,
                     chain: list[Path]) -> list[s.Declaration]:
    out: list[s.Declaration] = []
    for declaration in declarations:
        if not isinstance(declaration, s.IncludeDecl):
            out.append(declaration)
            continue
        try:
            target = (path.parent / declaration.path).resolve()
        except (OSError, ValueError, RuntimeError):  # a NUL byte, a symlink loop
            target = None
        if target is None or not target.exists():
            raise MissionFileError(
                declaration.span, f"cannot read the included file '{declaration.path}'"
            )
        if target in chain or target == path.resolve():
            raise MissionFileError(declaration.span, f"'{declaration.path}' includes itself")
        text = read_source(target, declaration.path, declaration.span)
        included = parse_mission_text(text, str(target))
        out.extend(_expand_includes(included, target, [*chain, path.resolve()]))
    return out


def collect(items: list[s.Declaration], overrides: Mapping[str, str | float],
            errors: list[MissionError]) -> Declarations:
    """Sort the declarations into tables; problems are appended to ``errors``."""
    found = Declarations()
    for declaration in _select(items, _choice_values(items, overrides, errors), errors):
        match declaration:
            case s.ParamDecl() | s.ChoiceDecl():
                _unique(found.params, declaration, "param", errors)
            case s.DefDecl():
                _unique(found.defs, declaration, "name", errors)
            case s.RegionDecl():
                _unique(found.regions, declaration, "region", errors)
            case s.FrameDecl():
                _unique(found.frames, declaration, "frame", errors)
            case s.UncertaintyDecl():
                found.uncertainties.append(declaration)
            case s.IncludeDecl():
                pass  # already expanded by `load_declarations`
            case _:
                keyword = _SINGLE_KEYWORDS[type(declaration)]
                _unique_single(found.singles, keyword, declaration, errors)
    for name in overrides:
        if name not in found.params:
            errors.append(ParamOverrideError(
                None, f"--set {name}: the mission has no param '{name}'",
                suggest(name, found.params),
            ))
    return found


def _select(items: list[s.Declaration], choices: dict[str, tuple[str, tuple[str, ...]]],
            errors: list[MissionError]) -> list[s.Declaration]:
    """Declarations with `when` blocks kept only where their choice matches."""
    out: list[s.Declaration] = []

    def visit(entries) -> None:
        for entry in entries:
            if not isinstance(entry, s.WhenBlock):
                out.append(entry)
            elif entry.choice not in choices:
                errors.append(UnknownNameError(
                    entry.span, f"`when` names '{entry.choice}', which is no choice param"
                ))
            elif entry.value not in choices[entry.choice][1]:
                errors.append(UnknownNameError(
                    entry.value_span,
                    f"'{entry.value}' is not one of the choices of '{entry.choice}' "
                    f"({', '.join(choices[entry.choice][1])})",
                ))
            elif entry.value == choices[entry.choice][0]:
                visit(entry.body)

    visit(items)
    return out


def _choice_values(items: list[s.Declaration], overrides: Mapping[str, str | float],
                   errors: list[MissionError]) -> dict[str, tuple[str, tuple[str, ...]]]:
    """Each choice param (in any `when` block) -> (its value, its options)."""
    found: dict[str, tuple[str, tuple[str, ...]]] = {}

    def visit(entries) -> None:
        for entry in entries:
            if isinstance(entry, s.WhenBlock):
                visit(entry.body)
            elif isinstance(entry, s.ChoiceDecl):
                value, options = entry.default, entry.options
                if value not in options:
                    errors.append(UnknownNameError(
                        entry.default_span,
                        f"the default '{value}' is not among the choices ({', '.join(options)})",
                    ))
                if entry.name in overrides:
                    given = str(overrides[entry.name]).strip()
                    if given in options:
                        value = given
                    else:
                        errors.append(ParamOverrideError(
                            entry.name_span,
                            f"--set {entry.name}={given}: '{given}' is not one of "
                            f"{', '.join(options)}",
                        ))
                # an invalid value (already an error) selects no `when` block: the names
                # declared in them would be unknown everywhere, so the rest of the mission
                # is checked with a valid option (the default, else the first)
                if value not in options and options:
                    value = options[0]
                found[entry.name] = (value, options)

    visit(items)
    return found


def _unique(table: dict[str, Named], declaration: Named, what: str,
            errors: list[MissionError]) -> None:
    name, span = declaration.name, declaration.name_span
    if name in UNIT_SYMBOLS and not isinstance(declaration, s.ChoiceDecl):
        errors.append(DuplicateNameError(span, f"'{name}' is a unit symbol; choose another name"))
        return
    if name in RESERVED:
        errors.append(ReservedNameError(
            span, f"'{name}' is reserved: it names a term of the plan objective; "
            "choose another name"
        ))
    if name in table:
        first = table[name].span
        errors.append(DuplicateNameError(
            span, f"{what} '{name}' is already declared at {first.line}:{first.column}"
        ))
        return
    table[name] = declaration


def _unique_single(table: dict[str, s.Declaration], keyword: str, declaration: s.Declaration,
                   errors: list[MissionError]) -> None:
    if keyword in table:
        span = declaration.name_span if isinstance(declaration, s.MissionDecl) else declaration.span
        first = table[keyword].span
        errors.append(DuplicateNameError(
            span, f"`{keyword}` '{keyword}' is already declared at {first.line}:{first.column}"
        ))
        return
    table[keyword] = declaration
