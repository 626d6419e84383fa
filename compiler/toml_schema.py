"""The one loader of the TOML files (vehicle, runtime, disturbances, sweep): reading with a
file-named error, unknown keys with a "did you mean", and a table checked against the
fields of a frozen dataclass (types from the annotations, ranges from field metadata).

Errors are the caller's exception class with ``file: key: plain sentence``; the sweep
config adds line and column (`experiments.sweep.keys`). The choice of a hand-written
checker over pydantic or msgspec is explained in ``docs/sweeps.md``.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import stat
import tomllib
import typing
from collections.abc import Callable, Collection, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stlmission.compiler.language.limits import MAX_FILE_BYTES

__all__ = [
    "HINT",
    "POSITIVE",
    "Rule",
    "Sentences",
    "close_match",
    "did_you_mean",
    "first_unknown",
    "from_table",
    "is_number",
    "number",
    "read_toml",
    "reject_unknown_keys",
    "rules",
]


@dataclass(frozen=True)
class Rule:
    """A check of a field's value: ``test(value)`` or the error ``sentence`` (formatted
    with ``raw``, the value as written)."""

    test: Callable[[Any], bool]
    sentence: str


def rules(*checks: Rule) -> Mapping[str, Any]:
    """Field metadata: ``field(metadata=rules(...))`` checks the value after its type."""
    return {"rules": checks}


# a nan passes this check (it is not <= 0); the disturbance files reject it as no number
POSITIVE = rules(Rule(lambda value: not value <= 0, "must be positive, got {raw}"))


@dataclass(frozen=True)
class Sentences:
    """How one kind of file words its type errors (each formatted with ``raw``), and the
    checks it applies to every value of a type."""

    number: str = "expected a number, got {raw!r}"
    integer: str = "expected an integer, got {raw!r}"
    string: str = "expected a string, got {raw!r}"
    boolean: str = "expected true or false, got {raw!r}"
    vector: str = "expected 3 numbers, got {raw!r}"
    table: str = "expected a table"
    finite: bool = False  # inf and nan are no numbers
    non_empty: bool = False  # "" is no string
    every_float: tuple[Rule, ...] = ()  # checked on every float field before its own rules


def read_toml(path: str | Path, error: type[Exception], what: str) -> dict[str, Any]:
    """The parsed TOML file ``path``; ``error("file: cannot read <what>: ...")`` when it
    cannot be read (missing, a directory, a device or a pipe, over `MAX_FILE_BYTES`) and
    ``error("file: invalid TOML: ...")`` when it does not parse."""
    source = str(path)
    try:
        info = os.stat(source)
        if stat.S_ISDIR(info.st_mode):
            raise error(f"{source}: cannot read {what}: it is a directory")
        if not stat.S_ISREG(info.st_mode):  # a device or a pipe would never end
            raise error(f"{source}: cannot read {what}: not a regular file (a device or a "
                        "pipe)")
        if info.st_size > MAX_FILE_BYTES:
            raise error(f"{source}: cannot read {what}: {info.st_size} bytes, over the "
                        f"{MAX_FILE_BYTES / 1e6:g} MB a {what} may have")
        with open(source, "rb") as stream:
            return tomllib.load(stream)
    except OSError as failure:
        raise error(f"{source}: cannot read {what}: {failure.strerror}") from None
    except tomllib.TOMLDecodeError as failure:
        raise error(f"{source}: invalid TOML: {failure}") from None


def close_match(key: str, known: Iterable[str]) -> str | None:
    """The known key closest to a misspelt ``key``, or None."""
    close = difflib.get_close_matches(key, list(known), n=1)
    return close[0] if close else None


HINT = " (did you mean '{}'?)"


def did_you_mean(key: str, known: Iterable[str], hint: str = HINT) -> str:
    """`` (did you mean 'k'?)`` (``hint`` with the closest known key), or ``""``."""
    close = close_match(key, known)
    return hint.format(close) if close else ""


def first_unknown(table: Mapping[str, Any], known: Collection[str]) -> str | None:
    """The first key of ``table`` not in ``known``, or None."""
    return next((key for key in table if key not in known), None)


def reject_unknown_keys(table: Mapping[str, Any], known: Collection[str], where: str,
                        error: type[Exception], separator: str = ".",
                        hint: str = HINT) -> None:
    """Raise ``error("where.key: unknown key (did you mean ...?)")`` for a key not known
    (``separator`` joins ``where`` and the key; ``hint`` formats the closest known key)."""
    key = first_unknown(table, known)
    if key is not None:
        raise error(f"{where}{separator}{key}: unknown key{did_you_mean(key, known, hint)}")


def from_table(cls: type, table: Mapping[str, Any], source: str, prefix: str,
               error: type[Exception], sentences: Sentences = Sentences(),
               defaults: Mapping[str, Any] | None = None) -> Any:
    """An instance of the dataclass ``cls`` from ``table`` (a TOML table named ``prefix``).

    A field's annotation decides its type check: ``float``, ``int``, ``bool``, ``str``,
    ``tuple[float, float, float]``, a ``Mapping`` (any table, copied) or another dataclass
    (a nested table, checked the same way); its metadata (`rules`) the checks of its value.
    A field with a default (in the dataclass or in ``defaults``) may be absent; an unknown
    key is an error naming the closest known one. Errors are ``error("source:
    prefix.key: sentence")``.
    """
    fields = {f.name: f for f in dataclasses.fields(cls)}
    types = typing.get_type_hints(cls)
    reject_unknown_keys(table, fields, f"{source}: {prefix}", error)
    values: dict[str, Any] = dict(defaults or {})
    for name, spec in fields.items():
        where = f"{source}: {prefix}.{name}"
        if name not in table:
            if (name not in values and spec.default is dataclasses.MISSING
                    and spec.default_factory is dataclasses.MISSING):
                raise error(f"{where}: missing key")
            continue
        raw = table[name]
        kind = types[name]
        if dataclasses.is_dataclass(kind):
            if not isinstance(raw, Mapping):
                raise error(f"{where}: {sentences.table}")
            values[name] = from_table(kind, raw, source, f"{prefix}.{name}", error, sentences)
            continue
        values[name] = _typed(kind, raw, sentences, where, error)
        checks = (*(sentences.every_float if kind is float else ()),
                  *spec.metadata.get("rules", ()))
        for check in checks:
            if not check.test(values[name]):
                raise error(f"{where}: {check.sentence.format(raw=raw)}")
    return cls(**values)


def _typed(kind: Any, raw: Any, sentences: Sentences, where: str,
           error: type[Exception]) -> Any:
    """``raw`` checked against the annotation ``kind``."""
    if typing.get_origin(kind) is Mapping or kind is Mapping:
        if not isinstance(raw, Mapping):
            raise error(f"{where}: {sentences.table}")
        return dict(raw)
    if typing.get_origin(kind) is tuple:
        if (not isinstance(raw, list) or len(raw) != len(typing.get_args(kind))
                or not all(_is_number(v, sentences.finite) for v in raw)):
            raise error(f"{where}: {sentences.vector.format(raw=raw)}")
        return tuple(float(v) for v in raw)
    if kind is bool:
        ok = isinstance(raw, bool)
        sentence = sentences.boolean
    elif kind is int:
        ok = isinstance(raw, int) and not isinstance(raw, bool)
        sentence = sentences.integer
    elif kind is str:
        ok = isinstance(raw, str) and bool(raw or not sentences.non_empty)
        sentence = sentences.string
    else:
        ok = _is_number(raw, sentences.finite)
        sentence = sentences.number
    if not ok:
        raise error(f"{where}: {sentence.format(raw=raw)}")
    return float(raw) if kind is float else raw


def is_number(raw: Any, finite: bool = False) -> bool:
    """Whether ``raw`` is a TOML number (a boolean is not; with ``finite``, nor inf or nan)."""
    return _is_number(raw, finite)


def _is_number(raw: Any, finite: bool) -> bool:
    return (not isinstance(raw, bool) and isinstance(raw, int | float)
            and (not finite or math.isfinite(float(raw))))


def number(raw: Any, where: str, error: type[Exception]) -> float:
    """``raw`` as a float; ``error("where: expected a number, got ...")`` for a non-number
    (a boolean is not a number)."""
    if not _is_number(raw, False):
        raise error(f"{where}: expected a number, got {raw!r}")
    return float(raw)
