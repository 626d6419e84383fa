"""Checks of a sweep config table's values, each failing with a `SweepConfigError` at
the key it is about."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from stlmission.compiler.toml_schema import Rule, first_unknown
from stlmission.experiments.sweep.keys import KeyLocator

__all__ = ["checked_value", "is_int", "reject_unknown"]


def is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def checked_value(table: Mapping[str, Any], name: str, default: Any, rule: Rule, prefix: str,
             where: KeyLocator) -> Any:
    """``table[name]`` (else ``default``) if it passes ``rule``, else the rule's error."""
    value = table.get(name, default)
    if not rule.test(value):
        raise where.error(f"{prefix}.{name}", rule.sentence.format(raw=value))
    return value


def reject_unknown(table: Mapping[str, Any], known: set[str], prefix: str,
                    where: KeyLocator) -> None:
    key = first_unknown(table, known)
    if key is not None:
        raise where.error(f"{prefix}.{key}" if prefix else key,
                          f"unknown {'key' if prefix else 'table or key'}; expected one of "
                          f"{', '.join(sorted(known))}")
