"""Plans side by side along one axis the sweep varies (w, a param; the uncertainty level
is `risk_findings`'): the table of every figure per value, the other swept axes fixed, and
its sentences (`comparison_words`)."""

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
from stlmission.experiments.sweep.plan_labels import axis_name, param_columns, value_text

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
    """Plans (`plan_findings.plan_table`) side by side along ``axis`` (a column), the
    other swept columns fixed; None when ``axis`` has fewer than two values."""
    values = sorted(plans[axis].dropna().unique(), key=str)
    if len(values) < 2:
        return None
    others = [c for c in (*param_columns(plans), "energy_weight") if c != axis
              and c in plans and plans[c].nunique() > 1]
    metrics = _metrics(plans)
    rows, sentences = [], []
    changes: dict[tuple[object, int], list[tuple[float, float]]] = {}
    groups = plans.groupby(others) if others else [((), plans)]
    for key, part in groups:
        key = key if isinstance(key, tuple) else (key,)
        fixed = " ".join(f"{axis_name(c)}={v}" for c, v in zip(others, key, strict=True))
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
    overall = " ".join(
        overall_sentence(axis, value, values[0], metrics, changes, len(groups))
        for value in values[1:] if any(key[0] == value for key in changes))
    return Comparison(title, pd.DataFrame(rows), tuple(sentences), overall)
