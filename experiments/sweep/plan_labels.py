"""How the report names a plan and an axis: ``approach=left w=0.5`` from a record's swept
params and energy weight, ``w`` for the energy weight, values as written."""

from __future__ import annotations

import math

import pandas as pd

__all__ = ["axis_name", "param_columns", "plan_labels", "value_text"]


def param_columns(frame: pd.DataFrame) -> list[str]:
    """The swept params' columns (``param_<name>``) of a record table."""
    return [c for c in frame.columns if c.startswith("param_")]


def plan_labels(frame: pd.DataFrame) -> pd.Series:
    """A short label per row: the swept params and w (and the seed when the rows have
    several), e.g. ``approach=left w=0.5``."""
    params = param_columns(frame)
    seeds = "seed" in frame.columns and frame["seed"].nunique() > 1

    def label(row: pd.Series) -> str:
        parts = [f"{c[len('param_'):]}={row[c]}" for c in params if pd.notna(row[c])]
        weight = row.get("energy_weight", math.nan)
        if weight is not None and not pd.isna(weight):
            parts.append(f"w={float(weight):g}")
        if seeds:
            parts.append(f"seed={row['seed']}")
        if not parts:
            parts.append(str(row.get("mission", "")))
        return " ".join(parts)

    if not len(frame):
        return pd.Series([], dtype=str)
    # a label per distinct plan, then spread over the rows (a flights or samples table has
    # hundreds of thousands of rows and a few plans)
    keys = [*params, *(c for c in ("energy_weight", "seed", "mission") if c in frame)]
    if not keys:
        return frame.apply(label, axis=1)
    plans = frame[keys].drop_duplicates()
    plans = plans.assign(_label=plans.apply(label, axis=1).array)
    rows = frame[keys].merge(plans, on=keys, how="left")
    return rows["_label"].set_axis(frame.index).rename(None)


def axis_name(column: str) -> str:
    """An axis as the sentences name it: ``w`` for the energy weight, else the param."""
    return "w" if column == "energy_weight" else column.removeprefix("param_")


def value_text(value: object) -> str:
    """An axis value as the sentences write it (floats without trailing zeros)."""
    return f"{value:g}" if isinstance(value, float) else str(value)
