"""The axes of a sweep config: ``[params]`` lists (their cartesian product), ``[[zip]]``
groups (lists whose i-th values go together) and ``[plan]`` settings (lists multiply out;
``options`` is a table of planner options, or a list of them). No axis may list a value
(or a ``[[zip]]`` group a combination) twice: it would give the same cells twice."""

from __future__ import annotations

import inspect
import json
from collections.abc import Callable, Collection, Mapping, Sequence
from typing import Any

from stlmission.compiler.toml_schema import did_you_mean
from stlmission.experiments.sweep.cells import OPTIONS
from stlmission.experiments.sweep.keys import KeyLocator

__all__ = ["check_plan_keys", "param_axes", "plan_axes", "plan_keys", "reject_repeats"]


def reject_repeats(values: Sequence[Any], key: str, where: KeyLocator, what: str = "a value",
                   shown: Callable[[Any], str] | None = None) -> None:
    """A `SweepConfigError` at ``key`` when ``values`` has a value twice (equal values are
    the same value: ``0`` and ``0.0`` too); ``shown`` writes the value in the sentence."""
    seen: set[Any] = set()
    for value in values:
        if value in seen:
            raise where.error(key, f"lists {what} twice ({(shown or _shown)(value)})")
        seen.add(value)


def _shown(value: Any) -> str:
    """A value as TOML writes it (an options table as ``{name = value, ...}``)."""
    if isinstance(value, tuple):
        return "{" + ", ".join(f"{k} = {_shown(v)}" for k, v in value) + "}"
    if isinstance(value, bool):
        return "true" if value else "false"
    return json.dumps(value) if isinstance(value, str) else str(value)


def plan_keys() -> tuple[str, ...]:
    """The ``[plan]`` keys of the real stages: the keyword arguments of ``Mission.plan``
    a config can give (``warm_start`` is computed, not configured)."""
    from stlmission.mission import Mission

    return tuple(name for name in inspect.signature(Mission.plan).parameters
                 if name not in ("self", "warm_start"))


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
        reject_repeats([text for text, in texts], key, where)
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
        rows = tuple(zip(*columns, strict=True))
        names = tuple(group)
        reject_repeats(rows, f"zip.{index}", where, "a combination",
                       lambda row, names=names: ", ".join(
                           f"{n} = {_shown(v)}" for n, v in zip(names, row, strict=True)))
        axes.append((names, rows))
    return tuple(axes)


def plan_axes(data: Mapping[str, Any], where: KeyLocator
              ) -> tuple[tuple[str, tuple[Any, ...]], ...]:
    """The ``[plan]`` axes, whatever their keys (a config's own stages read keys of their
    own; `check_plan_keys` holds a config of the real stages to ``Mission.plan``'s)."""
    axes = []
    for name, raw in where.table(data, "plan").items():
        key = f"plan.{name}"
        values = raw if isinstance(raw, list) else [raw]
        if not values:
            raise where.error(key, "is an empty list; give at least one value")
        if name == OPTIONS:  # a table name -> value (or a list of them) for Mission.plan
            tables = tuple(_options_table(v, key, where) for v in values)
            reject_repeats(tables, key, where)
            axes.append((name, tables))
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
        reject_repeats(values, key, where)
        axes.append((name, tuple(values)))
    return tuple(axes)


def check_plan_keys(data: Mapping[str, Any], where: KeyLocator) -> None:
    """The real stages pass ``[plan]`` to ``Mission.plan``: every key must be one of its
    arguments (`plan_keys`) and every ``options`` table valid `PlannerOptions` settings, so
    a typo is an error when the config is read, not a TypeError in every cell."""
    from stlmission.compiler.planning.options import PlannerOptions

    known = plan_keys()
    for name, raw in where.table(data, "plan").items():
        key = f"plan.{name}"
        if name not in known:
            raise where.error(key, _unknown_plan_key(name, known, raw))
        if name != OPTIONS:
            continue
        for table in raw if isinstance(raw, list) else [raw]:
            for option, setting in table.items():
                if option not in PlannerOptions.names():
                    raise where.error(f"{key}.{option}", "unknown planner option"
                                      f"{did_you_mean(option, PlannerOptions.names())}")
                try:
                    PlannerOptions().with_settings({option: setting})
                except ValueError as error:
                    raise where.error(f"{key}.{option}", str(error)) from None


def _unknown_plan_key(name: str, known: Collection[str], raw: Any) -> str:
    """The sentence for an unknown ``[plan]`` key: the options table when it is a planner
    option, else the closest known key."""
    from stlmission.compiler.planning.options import PlannerOptions

    if name in PlannerOptions.names() and not isinstance(raw, dict):
        tables = [f"{{{name} = {_shown(v)}}}" for v in (raw if isinstance(raw, list) else [raw])]
        table = tables[0] if len(tables) == 1 else "[" + ", ".join(tables) + "]"
        return (f"unknown key; '{name}' is a planner option: set it in the options table, "
                f"{OPTIONS} = {table}")
    return f"unknown key{did_you_mean(name, known)}; expected one of {', '.join(sorted(known))}"


def _options_table(value: Any, key: str, where: KeyLocator) -> tuple[tuple[str, Any], ...]:
    """``{nlp_substeps = 3}`` as sorted (name, value) pairs (hashable, in a stable order)."""
    if not isinstance(value, dict) or any(isinstance(v, dict | list) for v in value.values()):
        raise where.error(key, "the planner options are a table of names and numbers, "
                               "strings or booleans, e.g. {nlp_substeps = 3}")
    return tuple(sorted(value.items()))
