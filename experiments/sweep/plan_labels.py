"""How the report names a plan and an axis: ``approach=left method=smooth w=0.5`` from a
record's mission (when the records hold several), swept params, planner method (when it
varies), other plan options (those that vary), energy weight and seed (when it varies);
``w`` for the energy weight, ``method`` for the planner method, values as written."""

from __future__ import annotations

import json
import math

import pandas as pd

__all__ = ["OPTION_PREFIX", "axis_name", "identity_columns", "option_columns",
           "param_columns", "plan_labels", "value_text", "varies"]

# the columns `option_columns` adds: one per plan option that differs between the records
# (not ``option_``: the planner's summary has columns of that name)
OPTION_PREFIX = "plan_option_"
# plan options with a column of their own (``energy_weight``, ``plan_method``)
_OWN_COLUMNS = ("energy_weight", "method")


def param_columns(frame: pd.DataFrame) -> list[str]:
    """The swept params' columns (``param_<name>``) of a record table."""
    return [c for c in frame.columns if c.startswith("param_")]


def varies(frame: pd.DataFrame, column: str) -> bool:
    """Whether ``column`` of ``frame`` holds more than one value (missing counts as one)."""
    return column in frame and frame[column].nunique(dropna=False) > 1


def _option_text(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return value_text(value)


def _flat_options(text: object) -> dict[str, str]:
    """The plan options of one record (``plan_options``: JSON) as name -> text, the
    ``options`` table's entries by their own names; the energy weight and method left out."""
    if not isinstance(text, str):
        return {}
    try:
        raw = json.loads(text)
    except ValueError:
        return {}
    if not isinstance(raw, dict):
        return {}
    flat: dict[str, str] = {}
    for name, value in raw.items():
        if name in _OWN_COLUMNS:
            continue
        if isinstance(value, dict):
            for inner, inner_value in value.items():
                flat[str(inner) if inner not in raw else f"{name}.{inner}"] = _option_text(
                    inner_value)
        else:
            flat[str(name)] = _option_text(value)
    return flat


def option_columns(frame: pd.DataFrame) -> pd.DataFrame:
    """The plan options that differ between the rows of ``frame`` (besides the energy
    weight and the method), one text column ``plan_option_<name>`` each ("" where a row
    does not set it); no columns when the records carry no ``plan_options`` or all the
    same."""
    if "plan_options" not in frame or not len(frame):
        return pd.DataFrame(index=frame.index)
    parsed = {text: _flat_options(text) for text in frame["plan_options"].dropna().unique()}
    names = sorted({name for options in parsed.values() for name in options})
    varying = [name for name in names
               if len({options.get(name, "") for options in parsed.values()}) > 1]
    return pd.DataFrame({
        f"{OPTION_PREFIX}{name}": frame["plan_options"].map(
            {text: options.get(name, "") for text, options in parsed.items()})
        for name in varying}, index=frame.index)


def identity_columns(frame: pd.DataFrame) -> list[str]:
    """The columns of ``frame`` that tell its plans apart and vary in it: mission, the
    params, planner method, plan options (`option_columns`, when added), energy weight."""
    candidates = ["mission", *param_columns(frame), "plan_method",
                  *(c for c in frame.columns if c.startswith(OPTION_PREFIX)), "energy_weight"]
    return [c for c in dict.fromkeys(candidates) if varies(frame, c)]


def plan_labels(frame: pd.DataFrame) -> pd.Series:
    """A short label per row: the mission (when the rows hold several), the swept params,
    the method and the other plan options (when they vary), w, and the seed (when the rows
    have several), e.g. ``approach=left method=smooth w=0.5``. Rows of different plans
    (``plan_key``) that would share a label get the plan key's start too."""
    if not len(frame):
        return pd.Series([], dtype=str, index=frame.index)
    options = option_columns(frame)
    options = options.drop(columns=[c for c in options.columns if c in frame])
    frame = pd.concat([frame, options], axis=1) if options.shape[1] else frame
    options = frame[[c for c in frame.columns if c.startswith(OPTION_PREFIX)]]
    params = param_columns(frame)
    missions = varies(frame, "mission")
    method = "plan_method" in frame and frame["plan_method"].fillna("").nunique() > 1
    seeds = "seed" in frame.columns and frame["seed"].nunique() > 1

    def label(row: pd.Series) -> str:
        parts = [f"{row['mission']}"] if missions and pd.notna(row["mission"]) else []
        parts += [f"{c[len('param_'):]}={row[c]}" for c in params if pd.notna(row[c])]
        if method and pd.notna(row["plan_method"]) and row["plan_method"] != "":
            parts.append(f"method={row['plan_method']}")
        parts += [f"{c[len(OPTION_PREFIX):]}={row[c]}" for c in options.columns
                  if pd.notna(row[c]) and row[c] != ""]
        weight = row.get("energy_weight", math.nan)
        if weight is not None and not pd.isna(weight):
            parts.append(f"w={float(weight):g}")
        if seeds:
            parts.append(f"seed={row['seed']}")
        if not parts:
            parts.append(str(row.get("mission", "")))
        return " ".join(parts)

    # a label per distinct plan, then spread over the rows (a flights or samples table has
    # hundreds of thousands of rows and a few plans)
    keys = [*params, *options.columns,
            *(c for c in ("mission", "plan_method", "energy_weight", "seed", "plan_key")
              if c in frame)]
    if not keys:
        return frame.apply(label, axis=1)
    plans = frame[keys].drop_duplicates()
    labels = plans.apply(label, axis=1)
    if "plan_key" in plans:  # different plans under one label: name the plan too
        key = plans["plan_key"].where(plans["plan_key"].notna(), "").astype(str)
        shared = key[key != ""].groupby(labels[key != ""]).transform("nunique") > 1
        shared = shared.reindex(labels.index, fill_value=False)
        labels = labels.where(~shared, labels + " plan=" + key.str[:8])
    plans = plans.assign(_label=labels.array)
    rows = frame[keys].merge(plans, on=keys, how="left")
    return rows["_label"].set_axis(frame.index).rename(None)


def axis_name(column: str) -> str:
    """An axis as the sentences name it: ``w`` for the energy weight, ``method`` for the
    planner method, else the param or plan option."""
    if column == "energy_weight":
        return "w"
    if column == "plan_method":
        return "method"
    return column.removeprefix("param_").removeprefix(OPTION_PREFIX)


def value_text(value: object) -> str:
    """An axis value as the sentences write it (floats without trailing zeros)."""
    return f"{value:g}" if isinstance(value, float) else str(value)
