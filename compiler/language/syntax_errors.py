"""Lark's parse errors in words: `syntax_error` turns an `UnexpectedInput` into a
`MissionSyntaxError` at the offending token, naming what was expected (or the bracket
left open). Used by `parse` only."""

from __future__ import annotations

from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput

from stlmission.compiler.language.errors import MissionSyntaxError, SourceSpan, source_lines

_TERMINAL_WORDS = {
    "RSQB": "`]`",
    "LSQB": "`[`",
    "RPAR": "`)`",
    "LPAR": "`(`",
    "RBRACE": "`}`",
    "LBRACE": "`{`",
    "COMMA": "`,`",
    "NAME": "a name",
    "NUMBER": "a number",
    "UNIT": "a unit",
    "STRING": "a quoted file name",
    "CMP": "a comparison (<=, >=)",
    "ADD": "`+` or `-`",
    "MUL": "`*` or `/`",
    "EQUAL": "`=`",
    "MINUS": "`-`",
    "__ANON_0": "`:=`",
}

_CLOSERS = {"[": "]", "(": ")", "{": "}"}
_CLOSER_TERMINALS = {"]": "RSQB", ")": "RPAR", "}": "RBRACE"}


def syntax_error(error: UnexpectedInput, text: str, file: str) -> MissionSyntaxError:
    lines = source_lines(text)
    if isinstance(error, UnexpectedCharacters):
        line, column = error.line, error.column
        char = text[error.pos_in_stream] if error.pos_in_stream < len(text) else ""
        span = SourceSpan(file, line, column, line, column + 1)
        shown = f"`{char}`" if char.isprintable() else f"U+{ord(char):04X}" if char else "``"
        return MissionSyntaxError(span, f"unexpected character {shown}")
    if isinstance(error, UnexpectedEOF):
        offset = len(text)
        line = max(len(lines), 1)
        column = len(lines[-1]) + 1 if lines else 1
        token_text = "end of the file"
    else:
        token = error.token
        if token.type == "$END":
            offset, token_text = len(text), "end of the file"
            line = max(len(lines), 1)
            column = len(lines[-1]) + 1 if lines else 1
        else:
            offset, line, column = token.start_pos, token.line, token.column
            token_text = f"`{token}`"
    expected = set(getattr(error, "expected", ()) or ())
    opener = _unclosed_bracket(text, offset)
    if opener is not None:
        char, open_line, open_column, what = opener
        closer = _CLOSERS[char]
        if _CLOSER_TERMINALS[closer] in expected:
            # LALR notices a missing closer only at the next token, often on a later
            # line: point just after the previous token instead.
            line, column = _after_previous_token(text, offset)
            span = SourceSpan(file, line, column, line, column + 1)
            return MissionSyntaxError(
                span,
                f"expected `{closer}` to close the {what} opened at {open_line}:{open_column}",
            )
    span = SourceSpan(file, line, column, line, column + max(len(token_text) - 2, 1))
    if {"NAME", "NUMBER"} <= expected:
        return MissionSyntaxError(span, f"unexpected {token_text}; expected a formula or a number")
    words = sorted({_TERMINAL_WORDS.get(t, _keyword(t)) for t in expected})
    words = [w for w in words if w]
    if words and len(words) <= 6:
        return MissionSyntaxError(span, f"unexpected {token_text}; expected {_or_list(words)}")
    return MissionSyntaxError(span, f"unexpected {token_text} here")


def _keyword(terminal: str) -> str:
    if terminal in {"ALWAYS", "EVENTUALLY", "UNTIL", "NEXT", "HOLD"}:
        return f"`{terminal.lower()}`"
    if terminal.isupper() and terminal.isalpha():
        return f"`{terminal.lower()}`"
    return ""


def _or_list(words: list[str]) -> str:
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " or " + words[-1]


def _unclosed_bracket(text: str, offset: int) -> tuple[str, int, int, str] | None:
    """The innermost bracket still open at ``offset``: (char, line, column, what)."""
    stack: list[tuple[str, int, int, str]] = []
    line, column, i = 1, 1, 0
    while i < offset and i < len(text):
        char = text[i]
        if char == "#":
            while i < len(text) and text[i] != "\n":
                i += 1
            continue
        if char == '"':
            end = text.find('"', i + 1)
            end = len(text) if end < 0 else end
            column += end - i + 1
            i = end + 1
            continue
        if char in _CLOSERS:
            stack.append((char, line, column, _bracket_role(text, i)))
        elif char in _CLOSER_TERMINALS and stack and _CLOSERS[stack[-1][0]] == char:
            stack.pop()
        if char == "\n":
            line, column = line + 1, 1
        else:
            column += 1
        i += 1
    return stack[-1] if stack else None


def _bracket_role(text: str, i: int) -> str:
    char = text[i]
    if char == "(":
        return "parenthesis"
    if char == "{":
        return "block"
    before = text[:i].rstrip()
    word = before.split()[-1] if before.split() else ""
    for keyword in ("always", "eventually", "until", "G", "F", "U"):
        if word.endswith(keyword):
            return "interval"
    return "range" if word in {"in", "x", "y", "z"} else "bracket"


def _after_previous_token(text: str, offset: int) -> tuple[int, int]:
    """Line and column just after the last non-blank, non-comment text before offset."""
    end = offset
    while True:
        while end > 0 and text[end - 1].isspace():
            end -= 1
        line_start = text.rfind("\n", 0, end) + 1
        comment = text.find("#", line_start, end)
        if comment >= 0:
            end = comment
            continue
        break
    line = text.count("\n", 0, end) + 1
    return line, end - line_start + 1
