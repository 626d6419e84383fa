"""The plans a sweep made, from its plans and trajectories records: one row per plan with
its verified robustness [m], margins [m], energy (fraction of hovering), peaks and the
smoothness of the planned trajectory."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from stlmission.experiments.sweep.plan_labels import (
    OPTION_PREFIX,
    option_columns,
    param_columns,
    plan_labels,
)

__all__ = ["PLAN_METRICS", "plan_sentence", "plan_table"]

# plan figures compared across w and params: (column, name, unit, scale, format)
PLAN_METRICS: tuple[tuple[str, str, str, float, str], ...] = (
    ("robustness", "robustness", "m", 1.0, ".3f"),
    ("energy_normalised", "energy", "% of hovering", 100.0, ".2f"),
    ("peak_rotor_speed", "peak rotor speed", "Hz", 1.0, ".1f"),
    ("peak_speed", "peak speed", "m/s", 1.0, ".2f"),
    ("path_length", "path length", "m", 1.0, ".2f"),
    ("rotor_rate_rms", "RMS rotor-speed rate", "Hz/s", 1.0, ".1f"),
    ("acceleration_peak", "peak acceleration", "m/s^2", 1.0, ".2f"),
)


def _smoothness(trajectories: pd.DataFrame | None) -> pd.DataFrame:
    """Per plan_key: RMS of the rotor-speed rate [Hz/s] and the peak acceleration [m/s^2]
    of the planned trajectory (finite differences over t)."""
    if trajectories is None or "t" not in trajectories or "plan_key" not in trajectories:
        return pd.DataFrame(columns=["plan_key", "rotor_rate_rms", "acceleration_peak"])
    rows = []
    for key, part in trajectories.groupby("plan_key"):
        part = part[part["run_id"] == part["run_id"].iloc[0]].sort_values("t")
        t = part["t"].to_numpy(dtype=float)
        row = {"plan_key": key, "rotor_rate_rms": math.nan, "acceleration_peak": math.nan}
        if len(t) > 2:
            dt = np.diff(t)
            rotors = [c for c in part.columns if c.startswith("rotor_speed_")]
            if rotors:
                rate = np.diff(part[rotors].to_numpy(dtype=float), axis=0) / dt[:, None]
                row["rotor_rate_rms"] = float(np.sqrt(np.mean(rate ** 2)))
            velocity = [c for c in ("v_x", "v_y", "v_z") if c in part]
            if velocity:
                accel = np.diff(part[velocity].to_numpy(dtype=float), axis=0) / dt[:, None]
                row["acceleration_peak"] = float(np.linalg.norm(accel, axis=1).max())
        rows.append(row)
    return pd.DataFrame(rows)


def plan_table(plans: pd.DataFrame, trajectories: pd.DataFrame | None) -> pd.DataFrame:
    """One row per plan (the first cell that made it): label, run_id, status, verified,
    robustness [m], margins [m], energy fraction of hovering, peaks, path, smoothness."""
    unique = plans.drop_duplicates("plan_key").copy()
    unique["label"] = plan_labels(unique).to_numpy()
    options = option_columns(unique)
    unique = pd.concat([unique, options.drop(columns=[c for c in options if c in unique])],
                       axis=1)
    unique = unique.merge(_smoothness(trajectories), on="plan_key", how="left")
    margins = sorted(c for c in unique.columns if c.startswith("margin_"))
    unique["verified"] = (unique["success"].fillna(False).astype(bool)
                          & (unique["robustness"] > 0)) if "success" in unique else (
        unique["robustness"] > 0)
    unique["least_margin"] = unique[margins].min(axis=1) if margins else math.nan
    unique["least_margin_predicate"] = _least_margin_predicate(unique, margins)
    metrics = [m[0] for m in PLAN_METRICS if m[0] in unique.columns]
    if "energy_normalised" not in metrics and "energy" in unique:
        metrics.insert(1, "energy")  # [J]: no hovering reference recorded
    columns = ["label", "run_id", "plan_key", "mission", *param_columns(unique),
               "plan_method", *(c for c in unique.columns if c.startswith(OPTION_PREFIX)),
               "energy_weight", "status", "verified", *metrics, "least_margin",
               "least_margin_predicate", *margins]
    return unique[[c for c in dict.fromkeys(columns) if c in unique.columns]
                  ].sort_values("label").reset_index(drop=True)


def _least_margin_predicate(plans: pd.DataFrame, margins: list[str]) -> pd.Series:
    """Per plan the predicate of its least margin ("" for a plan with no margin: its
    mission names no predicate, or the records of another mission carry the columns)."""
    names = pd.Series("", index=plans.index, dtype=object)
    if not margins:
        return names
    values = plans[margins].apply(pd.to_numeric, errors="coerce")
    known = values.notna().any(axis=1)
    if known.any():
        names[known] = values[known].idxmin(axis=1).str[len("margin_"):]
    return names


def plan_sentence(table: pd.DataFrame) -> str:
    """How many plans are verified, and their robustness range [m]."""
    verified = int(table["verified"].sum())
    low, high = table["robustness"].min(), table["robustness"].max()
    span = f"{low:.3f} m" if f"{low:.3f}" == f"{high:.3f}" else f"{low:.3f} to {high:.3f} m"
    return (f"{verified} of {len(table)} plans verified (exact robustness > 0); "
            f"robustness {span}.")
