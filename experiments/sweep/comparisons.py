"""Plans side by side along one axis the sweep varies (w, the planner method, a param, a
plan option; the uncertainty level is `risk_findings`'): the table of every figure per
value, every other axis that tells plans apart (mission, params, method, options, w)
fixed, and its sentences (`comparison_words`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pandas as pd

from stlmission.experiments.sweep.comparison_words import (
    Metric,
    change_words,
    overall_sentence,
)
from stlmission.experiments.sweep.plan_findings import PLAN_METRICS
from stlmission.experiments.sweep.plan_labels import axis_name, identity_columns, value_text

__all__ = ["Comparison", "compare_plans"]


@dataclass(frozen=True)
class Comparison:
    """One axis the sweep varies (``w``, a param, or ``level``): a side-by-side table and
    the sentences saying what changed from one value to the other."""

    axis: str
    table: pd.DataFrame
    sentences: tuple[str, ...]
    overall: str = ""  # one sentence over every setting of the other axes (the summary's)


def _metrics(plans: pd.DataFrame) -> list[Metric]:
    metrics = [m for m in PLAN_METRICS if m[0] in plans and plans[m[0]].notna().any()]
    if not any(m[0] == "energy_normalised" for m in metrics) and "energy" in plans:
        metrics.insert(1, ("energy", "energy", "J", 1.0, ".4g"))  # no hover reference
    return metrics


def compare_plans(plans: pd.DataFrame, axis: str, title: str) -> Comparison | None:
    """Plans (`plan_findings.plan_table`) side by side along ``axis`` (a column), every
    other column that tells plans apart fixed (`plan_labels.identity_columns`); None when
    ``axis`` has fewer than two values."""
    values = sorted(plans[axis].dropna().unique(), key=str)
    if len(values) < 2:
        return None
    others = [c for c in identity_columns(plans) if c != axis]
    metrics = _metrics(plans)
    rows, sentences = [], []
    changes: dict[tuple[object, int], list[tuple[float, float]]] = {}
    groups = (plans.groupby(others, dropna=False, sort=True) if others
              else [((), plans)])
    for key, part in groups:
        key = key if isinstance(key, tuple) else (key,)
        fixed = " ".join(f"{axis_name(c)}={value_text(v)}"
                         for c, v in zip(others, key, strict=True) if not _missing(v))
        part = part[part[axis].notna()]
        twins = part[part[axis].duplicated(keep=False)]
        if len(twins):  # plans the records cannot tell apart (e.g. two package versions)
            sentences.append(
                f"{axis_name(axis)}{f' ({fixed})' if fixed else ''}: not compared; the plans "
                f"{', '.join(map(str, twins['label']))} have the same settings.")
            continue
        by = part.set_index(axis)
        for column, name, unit, scale, _ in metrics:
            row = {"with": fixed or "all", "figure": f"{name} [{unit}]"}
            for value in values:
                row[f"{axis_name(axis)}={value_text(value)}"] = (
                    float(by[column].get(value, math.nan)) * scale)
            rows.append(row)
        base = values[0]
        for value in values[1:]:
            if base not in by.index or value not in by.index:
                continue
            words = [change_words(name, unit, float(by.at[base, column]) * scale,
                                  float(by.at[value, column]) * scale, spec)
                     for column, name, unit, scale, spec in metrics]
            for m, (column, _, _, scale, _) in enumerate(metrics):
                changes.setdefault((value, m), []).append(
                    (float(by.at[base, column]) * scale, float(by.at[value, column]) * scale))
            where = f" ({fixed})" if fixed else ""
            sentences.append(f"{axis_name(axis)} = {value_text(value)} vs "
                             f"{value_text(base)}{where}: " + ", ".join(words) + ".")
    compared = {value: len(changes.get((value, 0), [])) for value in values[1:]}
    overall = " ".join(
        overall_sentence(axis, value, values[0], metrics, changes, compared[value],
                         groups.ngroups if others else 1)
        for value in values[1:] if compared[value])
    return Comparison(title, pd.DataFrame(rows), tuple(sentences), overall)


def _missing(value: object) -> bool:
    try:
        return bool(pd.isna(value))
    except (TypeError, ValueError):
        return False
