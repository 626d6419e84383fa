"""Text -> surface syntax. The only module that imports Lark (with `syntax_errors`, which
words Lark's parse errors).

Lark's errors are caught here once and become `MissionSyntaxError` with a sentence a
user understands (`syntax_errors.syntax_error`); Lark's trees never leave this module.
The tree is turned into syntax without recursion, so a deep formula reaches the depth
check (`depth.py`) rather than Python's recursion limit.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from dataclasses import replace
from functools import cache
from pathlib import Path

from lark import Lark, Token, v_args
from lark.exceptions import UnexpectedInput, VisitError
from lark.lark import PostLex
from lark.visitors import Transformer_NonRecursive

from stlmission.compiler.language import syntax as s
from stlmission.compiler.language.depth import check_depth
from stlmission.compiler.language.errors import (
    MissionError,
    MissionFileError,
    NumberError,
    SourceSpan,
    UnitMismatchError,
)
from stlmission.compiler.language.limits import MAX_FILE_BYTES, MAX_LINE_CHARACTERS
from stlmission.compiler.language.syntax_errors import syntax_error
from stlmission.compiler.language.units import UNIT_SYMBOLS, UnitError, parse_unit

_GRAMMAR = Path(__file__).with_name("mission.lark")
_WORD = re.compile(r"[A-Za-z_][A-Za-z_0-9]*")


class _UnknownUnit(Exception):
    """An unknown unit met while parsing (`_CheckedUnits`), made a `UnitMismatchError` with
    the file's name by `_run`."""

    def __init__(self, token: Token, error: UnitError):
        super().__init__(str(error))
        self.token = token
        self.error = error

    def mission_error(self, file: str) -> UnitMismatchError:
        token, error = self.token, self.error
        column = token.column + error.offset
        width = len(error.symbol) if error.symbol else len(token)
        return UnitMismatchError(SourceSpan(file, token.line, column, token.line,
                                            column + width), str(error))


class _CheckedUnits(PostLex):
    """Checks each unit (`UNIT`) the parser takes. An unknown one is the error as soon as
    the parser has shifted it (it asks for the next token): before any syntax error it
    leads to further on (``1 km.5``). One the parser refuses (``box x [0, 1] yfoo``: the
    lexer offers units after every range, an LALR state shared with ``e in [a, b]``) stays
    the syntax error it was. A word read as a unit on a later line than its number that is
    no unit is a name: the next declaration's (``param T = 5`` then ``ws = ...`` is a
    missing `:`, not a unit 'ws')."""

    always_accept = ()

    def process(self, stream: Iterator[Token]) -> Iterator[Token]:
        previous = None
        for token in stream:
            unknown = None
            if token.type == "UNIT":
                token, unknown = _checked_unit(token, previous)
            previous = token
            yield token
            if unknown is not None:  # the parser took the unit and wants the next token
                raise unknown


def _checked_unit(token: Token, previous: Token | None) -> tuple[Token, _UnknownUnit | None]:
    """The unit token or a name (see `_CheckedUnits`), and the error of an unknown unit."""
    try:
        parse_unit(str(token))
    except UnitError as error:
        if (previous is not None and token.line > previous.end_line
                and _WORD.fullmatch(token)):
            return Token.new_borrow_pos("NAME", str(token), token), None
        return token, _UnknownUnit(token, error)
    return token, None


@cache
def _parser() -> Lark:
    return Lark(
        _GRAMMAR.read_text(),
        parser="lalr",
        lexer="contextual",
        start=["start", "formula_only"],
        propagate_positions=True,
        maybe_placeholders=True,
        postlex=_CheckedUnits(),
    )


def parse_mission_text(text: str, file: str) -> list[s.Declaration]:
    """Parse a whole mission file into its declarations."""
    return _run(text, file, "start")


def parse_formula_text(text: str, file: str = "<formula>") -> s.Node:
    """Parse a lone formula (no declarations)."""
    return _run(text, file, "formula_only")


def _run(text: str, file: str, start: str):
    text = text.removeprefix("\ufeff")  # a UTF-8 byte order mark says nothing
    _check_size(text, file)
    try:
        tree = _parser().parse(text, start=start)
    except UnexpectedInput as error:
        raise syntax_error(error, text, file) from None
    except _UnknownUnit as error:
        raise error.mission_error(file) from None
    try:
        result = _ToSyntax(file).transform(tree)
    except VisitError as error:
        if isinstance(error.orig_exc, MissionError):
            raise error.orig_exc from None
        raise
    check_depth(result)
    return result


def _check_size(text: str, file: str) -> None:
    """An error for a text beyond the size limits, before Lark spends time on it."""
    if len(text) > MAX_FILE_BYTES:
        raise MissionFileError(
            SourceSpan(file, 1, 1, 1, 2),
            f"the text has {len(text)} characters; the limit is {MAX_FILE_BYTES}",
        )
    for number, line in enumerate(text.split("\n"), start=1):
        if len(line) > MAX_LINE_CHARACTERS:
            column = MAX_LINE_CHARACTERS + 1
            raise MissionFileError(
                SourceSpan(file, number, column, number, column + 1),
                f"line {number} has {len(line)} characters; the limit is "
                f"{MAX_LINE_CHARACTERS}",
            )


# ----------------------------------------------------------------------------- tree -> syntax


def _span(file: str, meta) -> SourceSpan:
    return SourceSpan(file, meta.line, meta.column, meta.end_line, meta.end_column)


def _token_span(file: str, token: Token) -> SourceSpan:
    return SourceSpan(file, token.line, token.column, token.end_line, token.end_column)


@v_args(meta=True)
class _ToSyntax(Transformer_NonRecursive):
    """Builds `syntax` nodes; does no checking beyond the grammar."""

    def __init__(self, file: str):
        super().__init__()
        self.file = file

    def _sp(self, meta) -> SourceSpan:
        return _span(self.file, meta)

    # declarations -------------------------------------------------------------------
    def start(self, meta, children):
        return list(children)

    def formula_only(self, meta, children):
        return children[0]

    def _name(self, token: Token) -> tuple[str, SourceSpan]:
        return str(token), _token_span(self.file, token)

    def mission_decl(self, meta, c):
        return s.MissionDecl(str(c[0]), self._sp(meta), _token_span(self.file, c[0]))

    def vehicle_decl(self, meta, c):
        return s.VehicleDecl(str(c[0])[1:-1], self._sp(meta))

    def horizon_decl(self, meta, c):
        return s.HorizonDecl(c[0], self._sp(meta))

    def step_decl(self, meta, c):
        return s.StepDecl(c[0], self._sp(meta))

    def extend_decl(self, meta, c):
        return s.ExtendDecl(self._sp(meta))

    def include_decl(self, meta, c):
        return s.IncludeDecl(str(c[0])[1:-1], self._sp(meta))

    def param_decl(self, meta, c):
        name, name_span = self._name(c[0])
        return s.ParamDecl(name, c[1], self._sp(meta), name_span)

    def choice_decl(self, meta, c):
        name, name_span = self._name(c[0])
        default, default_span = self._name(c[1])
        options = tuple(str(o) for o in c[2:])
        return s.ChoiceDecl(name, default, options, self._sp(meta), name_span, default_span)

    def when_decl(self, meta, c):
        return s.WhenBlock(
            str(c[0]), str(c[1]), tuple(c[2:]), self._sp(meta), _token_span(self.file, c[1])
        )

    def frame_decl(self, meta, c):
        name, name_span = self._name(c[0])
        return s.FrameDecl(name, c[1], c[2], self._sp(meta), name_span)

    def region_decl(self, meta, c):
        name, name_span = self._name(c[0])
        frame = s.Name(*self._name(c[2])) if c[2] else None
        return s.RegionDecl(name, c[1], frame, self._sp(meta), name_span)

    def start_decl(self, meta, c):
        return s.StartDecl(c[0], c[1], self._sp(meta))

    def uncertainty_decl(self, meta, c):
        frame, frame_span = self._name(c[0])
        return s.UncertaintyDecl(frame, str(c[1]), c[2], c[3], self._sp(meta), frame_span)

    def def_decl(self, meta, c):
        name, name_span = self._name(c[0])
        return s.DefDecl(name, c[1], self._sp(meta), name_span)

    def plan_decl(self, meta, c):
        return s.PlanDecl(tuple(c), self._sp(meta))

    def minimize(self, meta, c):
        return s.Minimize(c[0], self._sp(meta))

    def kappa(self, meta, c):
        return s.Kappa(c[0], self._sp(meta))

    def smoothing(self, meta, c):
        return s.Smoothing(c[0], self._sp(meta))

    def method(self, meta, c):
        return s.Method(str(c[0]), self._sp(meta))

    def option(self, meta, c):
        name, name_span = self._name(c[0])
        return s.OptionItem(name, c[1], self._sp(meta), name_span)

    # shapes ---------------------------------------------------------------------------
    def box_axes(self, meta, c):
        return s.BoxAxes(c[0], c[1], c[2], _text(c[3]), self._sp(meta))

    def box_corners(self, meta, c):
        return s.BoxCorners(c[0], c[1], self._sp(meta))

    def box_center(self, meta, c):
        return s.BoxCenter(c[0], c[1], self._sp(meta))

    def polytope(self, meta, c):
        return s.PolytopeSyntax(tuple(c), self._sp(meta))

    def halfspace(self, meta, c):
        return s.Halfspace(c[0], c[1], self._sp(meta))

    def range(self, meta, c):
        return s.RangeSyntax(c[0], c[1], self._sp(meta))

    interval = range

    def vector(self, meta, c):
        return s.VectorSyntax(tuple(c[:-1]), _text(c[-1]), self._sp(meta))

    # expressions ----------------------------------------------------------------------
    def number(self, meta, c):
        value = float(c[0])
        if not math.isfinite(value):
            raise NumberError(
                _token_span(self.file, c[0]),
                f"the number {_shortened(str(c[0]))} is not finite: it is beyond the largest "
                "floating-point number (about 1.8e308)",
            )
        mantissa = str(c[0]).lower().partition("e")[0]
        if value == 0 and any(d in mantissa for d in "123456789"):
            raise NumberError(
                _token_span(self.file, c[0]),
                f"the number {_shortened(str(c[0]))} is too small: it rounds to 0",
            )
        return s.Number(value, _text(c[1]), self._sp(meta))

    def name(self, meta, c):
        return s.Name(str(c[0]), self._sp(meta))

    def call(self, meta, c):
        args = tuple(a for a in c[1:] if a is not None)
        return s.CallOp(str(c[0]), args, self._sp(meta))

    def true_(self, meta, c):
        return s.Bool(True, self._sp(meta))

    def false_(self, meta, c):
        return s.Bool(False, self._sp(meta))

    def binary(self, meta, c):
        lhs, op, rhs = c
        if _against_a_unit(lhs, op, rhs):
            rhs = replace(rhs, after_unit=True)
        return s.BinaryOp(str(op), lhs, rhs, self._sp(meta))

    def negate(self, meta, c):
        return s.UnaryOp("-", c[0], self._sp(meta))

    def attribute(self, meta, c):
        return s.Attribute(c[0], str(c[1]), self._sp(meta))

    def index(self, meta, c):
        return s.IndexOp(c[0], c[1], self._sp(meta))

    def implies(self, meta, c):
        return s.BinaryOp("->", c[0], c[1], self._sp(meta))

    def or_(self, meta, c):
        return s.Connective("or", tuple(c), self._sp(meta))

    def and_(self, meta, c):
        return s.Connective("and", tuple(c), self._sp(meta))

    def not_(self, meta, c):
        return s.UnaryOp("not", c[0], self._sp(meta))

    def always(self, meta, c):
        return s.Temporal("always", c[1], (c[2],), self._sp(meta))

    def eventually(self, meta, c):
        return s.Temporal("eventually", c[1], (c[2],), self._sp(meta))

    def until(self, meta, c):
        return s.Temporal("until", c[2], (c[0], c[3]), self._sp(meta))

    def release(self, meta, c):
        return s.Temporal("release", c[2], (c[0], c[3]), self._sp(meta))

    def next_(self, meta, c):
        return s.Temporal("next", None, (c[1],), self._sp(meta))

    def compare(self, meta, c):
        return s.Comparison(c[0], str(c[1]), c[2], c[3], self._sp(meta))

    def scale(self, meta, c):
        return c[0]

    def in_range(self, meta, c):
        return s.Membership(c[0], c[1], False, c[2], self._sp(meta))

    def in_region(self, meta, c):
        return s.Membership(c[0], s.Name(*self._name(c[1])), False, c[2], self._sp(meta))

    def outside_region(self, meta, c):
        return s.Membership(c[0], s.Name(*self._name(c[1])), True, c[2], self._sp(meta))


def _text(token: Token | None) -> str | None:
    """An optional token's text (a unit, already checked by `_CheckedUnits`)."""
    return None if token is None else str(token)


def _shortened(text: str, keep: int = 40) -> str:
    """``text`` as an error quotes it: at most ``keep`` characters."""
    return text if len(text) <= keep else text[: keep - 3] + "..."


def _against_a_unit(lhs: s.Node, op: Token, rhs: s.Node) -> bool:
    """Whether ``lhs op rhs`` is a name written against a number's unit, without a space:
    ``1 m/h``, ``2 N*ft`` (the unit token takes only known symbols after `/` and `*`, so
    that ``2 m/T`` still divides by a param T). A unit symbol there (``1 m/s/s``) is not."""
    if str(op) not in {"*", "/"} or not isinstance(rhs, s.Name) or rhs.name in UNIT_SYMBOLS:
        return False
    last = lhs
    while isinstance(last, s.BinaryOp | s.UnaryOp):
        last = last.rhs if isinstance(last, s.BinaryOp) else last.arg
    if not isinstance(last, s.Number) or last.unit is None:
        return False
    # no space (and no parenthesis) between the unit, the operator and the name
    return ((last.span.end_line, last.span.end_column) == (op.line, op.column)
            and (op.end_line, op.end_column) == (rhs.span.line, rhs.span.column))
