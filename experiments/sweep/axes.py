"""The axes of a sweep config: ``[params]`` lists (their cartesian product), ``[[zip]]``
groups (lists whose i-th values go together) and ``[plan]`` settings (lists multiply out;
``options`` is a table of planner options, or a list of them)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from stlmission.experiments.sweep.cells import OPTIONS
from stlmission.experiments.sweep.keys import KeyLocator

__all__ = ["param_axes", "plan_axes"]


def _param_value(value: Any, key: str, where: KeyLocator) -> str:
    if isinstance(value, bool) or not isinstance(value, str | int | float):
        raise where.error(key, "a param value is a string like \"0.3 m/s\" or a number")
    return str(value)


def param_axes(data: Mapping[str, Any], where: KeyLocator
                ) -> tuple[tuple[tuple[str, ...], tuple[tuple[str, ...], ...]], ...]:
    axes: list[tuple[tuple[str, ...], tuple[tuple[str, ...], ...]]] = []
    seen: set[str] = set()
    for name, raw in where.table(data, "params").items():
        key = f"params.{name}"
        values = raw if isinstance(raw, list) else [raw]
        if not values:
            raise where.error(key, "is an empty list; give at least one value")
        texts = tuple((_param_value(v, key, where),) for v in values)
        if len(set(texts)) != len(texts):
            raise where.error(key, "lists a value twice")
        axes.append(((name,), texts))
        seen.add(name)
    groups = data.get("zip", [])
    if isinstance(groups, dict):
        groups = [groups]
    if not isinstance(groups, list):
        raise where.error("zip", "must be an array of tables: [[zip]]")
    for index, group in enumerate(groups):
        if not isinstance(group, dict) or not group:
            raise where.error(f"zip.{index}", "a [[zip]] group is a table of equal-length lists")
        lengths = set()
        columns = []
        for name, raw in group.items():
            key = f"zip.{index}.{name}"
            if name in seen:
                raise where.error(key, f"param '{name}' is already swept elsewhere")
            if not isinstance(raw, list) or not raw:
                raise where.error(key, "must be a non-empty list")
            lengths.add(len(raw))
            if len(lengths) > 1:
                raise where.error(key, f"has {len(raw)} values but the other lists of this "
                                       f"[[zip]] group have {min(lengths - {len(raw)})}; "
                                       f"zipped lists must have equal lengths")
            columns.append(tuple(_param_value(v, key, where) for v in raw))
            seen.add(name)
        axes.append((tuple(group), tuple(zip(*columns, strict=True))))
    return tuple(axes)


def plan_axes(data: Mapping[str, Any], where: KeyLocator
               ) -> tuple[tuple[str, tuple[Any, ...]], ...]:
    axes = []
    for name, raw in where.table(data, "plan").items():
        key = f"plan.{name}"
        values = raw if isinstance(raw, list) else [raw]
        if not values:
            raise where.error(key, "is an empty list; give at least one value")
        if name == OPTIONS:  # a table name -> value (or a list of them) for Mission.plan
            axes.append((name, tuple(_options_table(v, key, where) for v in values)))
            continue
        for value in values:
            if isinstance(value, dict | list):
                raise where.error(key, "a planner option is a number, string or boolean")
        if name == "energy_weight" and not all(
                isinstance(v, int | float) and not isinstance(v, bool) and v >= 0
                for v in values):
            raise where.error(key, "the energy weight w must be a non-negative number")
        if name == "method" and not all(isinstance(v, str) for v in values):
            raise where.error(key, "the method is a string such as \"exact\" or \"smooth\"")
        axes.append((name, tuple(values)))
    return tuple(axes)


def _options_table(value: Any, key: str, where: KeyLocator) -> tuple[tuple[str, Any], ...]:
    """``{nlp_substeps = 3}`` as sorted (name, value) pairs (hashable, in a stable order)."""
    if not isinstance(value, dict) or any(isinstance(v, dict | list) for v in value.values()):
        raise where.error(key, "the planner options are a table of names and numbers, "
                               "strings or booleans, e.g. {nlp_substeps = 3}")
    return tuple(sorted(value.items()))
