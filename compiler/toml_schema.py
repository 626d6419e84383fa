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
import tomllib
import typing
from collections.abc import Collection, Iterable, Mapping
from pathlib import Path
from typing import Any

__all__ = [
    "HINT",
    "POSITIVE",
    "close_match",
    "did_you_mean",
    "from_table",
    "number",
    "read_toml",
    "reject_unknown_keys",
]

# field metadata: ``field(metadata=POSITIVE)`` asks for a value > 0 (numbers default to >= 0)
POSITIVE: Mapping[str, Any] = {"positive": True}


def read_toml(path: str | Path, error: type[Exception], what: str) -> dict[str, Any]:
    """The parsed TOML file ``path``; ``error("file: cannot read <what>: ...")`` when it
    cannot be read and ``error("file: invalid TOML: ...")`` when it does not parse."""
    source = str(path)
    try:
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


def reject_unknown_keys(table: Mapping[str, Any], known: Collection[str], where: str,
                        error: type[Exception], separator: str = ".",
                        hint: str = HINT) -> None:
    """Raise ``error("where.key: unknown key (did you mean ...?)")`` for a key not known
    (``separator`` joins ``where`` and the key; ``hint`` formats the closest known key)."""
    for key in table:
        if key not in known:
            raise error(f"{where}{separator}{key}: unknown key{did_you_mean(key, known, hint)}")


def from_table(cls: type, table: Mapping[str, Any], source: str, prefix: str,
               error: type[Exception]) -> Any:
    """An instance of the dataclass ``cls`` from ``table`` (a TOML table named ``prefix``).

    A field's annotation decides its check: ``float`` (a number >= 0, > 0 with
    `POSITIVE` metadata), ``int``, ``bool``, ``str``, a ``Mapping`` (any table, copied), or
    another dataclass (a nested table, checked the same way). A field with a default may
    be absent; an unknown key is an error naming the closest known one.
    """
    fields = {f.name: f for f in dataclasses.fields(cls)}
    types = typing.get_type_hints(cls)
    reject_unknown_keys(table, fields, f"{source}: {prefix}", error)
    values: dict[str, Any] = {}
    for name, spec in fields.items():
        where = f"{source}: {prefix}.{name}"
        if name not in table:
            if (spec.default is dataclasses.MISSING
                    and spec.default_factory is dataclasses.MISSING):
                raise error(f"{where}: missing key")
            continue
        values[name] = _checked(types[name], table[name], where, error)
        if spec.metadata.get("positive") and values[name] <= 0:
            raise error(f"{where}: must be positive, got {table[name]}")
    return cls(**values)


def _checked(kind: Any, raw: Any, where: str, error: type[Exception]) -> Any:
    if dataclasses.is_dataclass(kind):
        if not isinstance(raw, Mapping):
            raise error(f"{where}: expected a table")
        source, _, prefix = where.rpartition(": ")
        return from_table(kind, raw, source, prefix, error)
    if typing.get_origin(kind) is Mapping or kind is Mapping:
        if not isinstance(raw, Mapping):
            raise error(f"{where}: expected a table")
        return dict(raw)
    if kind is bool:
        if not isinstance(raw, bool):
            raise error(f"{where}: expected true or false, got {raw!r}")
        return raw
    if kind is int:
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise error(f"{where}: expected an integer, got {raw!r}")
        return raw
    if kind is str:
        if not isinstance(raw, str):
            raise error(f"{where}: expected a string, got {raw!r}")
        return raw
    value = number(raw, where, error)
    if value < 0.0:
        raise error(f"{where}: must be >= 0, got {raw}")
    return value


def number(raw: Any, where: str, error: type[Exception], finite: bool = False) -> float:
    """``raw`` as a float; ``error("where: expected a number, got ...")`` for a non-number
    (a boolean is not a number; with ``finite``, neither is inf or nan)."""
    if isinstance(raw, bool) or not isinstance(raw, int | float) or (
            finite and not math.isfinite(float(raw))):
        raise error(f"{where}: expected a number, got {raw!r}")
    return float(raw)
