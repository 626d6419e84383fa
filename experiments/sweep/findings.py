"""What a sweep found, computed from its records only (no HTML): per plan its verified
robustness, margins and energy figures; the risk in the paper's layout (levels x beta);
the flights' outcome; the wall time by stage; and the comparisons along whatever the
sweep varies (energy weight w, each param, the uncertainty level), each with sentences
that say what changed and by how much.

Units: robustness, margins, VaR/CVaR and path length [m]; energy as a fraction of the
hovering energy over the same horizon; rotor speeds [Hz]; speeds [m/s]; times [s]
(solve times of recoveries [ms]).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

__all__ = ["Comparison", "Findings", "compute_findings", "duration", "plan_labels"]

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
# flight columns engineer `runtime` adds; used when present
MISSION_FLIGHT_COLUMNS = ("mission_robustness", "mission_satisfied", "mission_replans")


@dataclass(frozen=True)
class Comparison:
    """One axis the sweep varies (``w``, a param, or ``level``): a side-by-side table and
    the sentences saying what changed from one value to the other."""

    axis: str
    table: pd.DataFrame
    sentences: tuple[str, ...]
    overall: str = ""  # one sentence over every setting of the other axes (the summary's)


@dataclass(frozen=True)
class Findings:
    """The summary of a sweep. Every table has a ``label`` (the plan, `plan_labels`) and,
    where it comes from one cell, its ``run_id``. ``missing`` says what the records do not
    carry (so the report says it instead of leaving it out silently)."""

    sentences: tuple[str, ...]
    plans: pd.DataFrame | None
    risk: pd.DataFrame | None
    flights: pd.DataFrame | None
    stages: pd.DataFrame | None
    sweep_wall_time: float  # [s], first cell start to last cell end; NaN if unknown
    failing_predicates: pd.DataFrame | None
    comparisons: tuple[Comparison, ...]
    missing: tuple[str, ...] = field(default=())


def _param_columns(frame: pd.DataFrame) -> list[str]:
    return [c for c in frame.columns if c.startswith("param_")]


def plan_labels(frame: pd.DataFrame) -> pd.Series:
    """A short label per row: the swept params and w (and the seed when the rows have
    several), e.g. ``approach=left w=0.5``."""
    params = _param_columns(frame)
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

    return frame.apply(label, axis=1) if len(frame) else pd.Series([], dtype=str)


# ------------------------------------------------------------------------------ plans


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


def _plans(plans: pd.DataFrame, trajectories: pd.DataFrame | None) -> pd.DataFrame:
    """One row per plan (the first cell that made it): label, run_id, status, verified,
    robustness [m], margins [m], energy fraction of hovering, peaks, path, smoothness."""
    unique = plans.drop_duplicates("plan_key").copy()
    unique["label"] = plan_labels(unique).to_numpy()
    unique = unique.merge(_smoothness(trajectories), on="plan_key", how="left")
    margins = sorted(c for c in unique.columns if c.startswith("margin_"))
    unique["verified"] = (unique["success"].fillna(False).astype(bool)
                          & (unique["robustness"] > 0)) if "success" in unique else (
        unique["robustness"] > 0)
    unique["least_margin"] = unique[margins].min(axis=1) if margins else math.nan
    unique["least_margin_predicate"] = (
        unique[margins].idxmin(axis=1).str[len("margin_"):]
        if margins and unique[margins].notna().any(axis=None) else "")
    metrics = [m[0] for m in PLAN_METRICS if m[0] in unique.columns]
    if "energy_normalised" not in metrics and "energy" in unique:
        metrics.insert(1, "energy")  # [J]: no hovering reference recorded
    columns = ["label", "run_id", "plan_key", *_param_columns(unique), "energy_weight",
               "status", "verified", *metrics, "least_margin", "least_margin_predicate",
               *margins]
    return unique[[c for c in dict.fromkeys(columns) if c in unique.columns]
                  ].sort_values("label").reset_index(drop=True)


# ------------------------------------------------------------------------------- risk


def _level_order(risk: pd.DataFrame) -> list[str]:
    """Levels from the lowest to the highest position variance (record order if the
    records carry no variance)."""
    variance = [c for c in risk.columns if c.endswith("_position_variance_x")]
    levels = list(dict.fromkeys(risk["level"]))
    if variance:
        by = risk.groupby("level")[variance[0]].first()
        levels.sort(key=lambda level: float(by.get(level, math.nan)))
    return levels


def _risk(risk: pd.DataFrame) -> pd.DataFrame:
    """The paper's layout as a long table: label, run_id, level, beta, VaR and CVaR [m]
    with their DKW bounds, P(violation) with its Clopper-Pearson interval."""
    if "semantics" in risk:
        risk = risk[risk["semantics"] == "exact"]
    risk = risk.assign(label=plan_labels(risk))
    order = {level: i for i, level in enumerate(_level_order(risk))}
    columns = ["label", "run_id", "level", "K", "beta", "var", "var_lower", "var_upper",
               "cvar", "cvar_lower", "cvar_upper", "violation_probability",
               "violation_lower", "violation_upper"]
    table = risk[[c for c in columns if c in risk.columns]].copy()
    table["level_rank"] = table["level"].map(order)
    return table.sort_values(["label", "level_rank", "beta"]).reset_index(drop=True)


def _risk_growth(risk: pd.DataFrame) -> tuple[str, Comparison]:
    """Whether VaR and CVaR grow with the level in every plan and beta; the sentence and
    the level-vs-level comparison (CVaR at the largest beta, P(violation))."""
    beta = float(risk["beta"].max())
    top = risk[risk["beta"] == beta]
    growing, shrinking = [], []
    for label, part in risk.groupby("label"):
        ok = all(np.all(np.diff(rows.sort_values("level_rank")[m].to_numpy()) >= 0)
                 for _, rows in part.groupby("beta") for m in ("var", "cvar"))
        (growing if ok else shrinking).append(label)
    table = top.pivot_table(index="label", columns="level", values="cvar", sort=False)
    levels = list(dict.fromkeys(top.sort_values("level_rank")["level"]))
    table = table[levels].add_prefix(f"CVaR b={beta:g} [m] ").reset_index()
    lo, hi = levels[0], levels[-1]
    first, last = top[top["level"] == lo], top[top["level"] == hi]
    rise = (last.set_index("label")["cvar"] - first.set_index("label")["cvar"]).dropna()
    p_lo = first["violation_probability"].mean() * 100
    p_hi = last["violation_probability"].mean() * 100
    if len(levels) < 2:
        sentence = f"Risk is computed at one level only ({lo}): no growth to compare."
        return sentence, Comparison("level", table, (sentence,))
    amount = (f"{rise.min():.3f} m" if len(rise) == 1 or rise.min() == rise.max()
              else f"{rise.min():.3f} to {rise.max():.3f} m")
    span = (f"CVaR at beta = {beta:g} rises by {amount} "
            f"from {lo} to {hi}, and P(violation) from {p_lo:.1f} % to {p_hi:.1f} % "
            f"(mean over plans)")
    if not shrinking:
        sentence = (f"Risk grows with the covariance in every plan ({len(growing)}): VaR "
                    f"and CVaR never fall from one level to the next at any beta; {span}.")
    else:
        sentence = (f"Risk does not grow with the covariance in {len(shrinking)} of "
                    f"{len(growing) + len(shrinking)} plans ({', '.join(shrinking)}): VaR or "
                    f"CVaR falls from one level to a higher one; {span}.")
    return sentence, Comparison("level", table, (sentence,))


# ------------------------------------------------------------------ failing predicates


def _failing_predicates(samples: pd.DataFrame) -> pd.DataFrame | None:
    """Per plan and level, for every predicate (samples' ``margin_<name>`` columns): how
    many of the violating realisations (robustness <= 0) it fails in (margin <= 0) and
    that share; the most frequent first. None if the samples carry no margins."""
    margins = [c for c in samples.columns if c.startswith("margin_")]
    if not margins:
        return None
    samples = samples.assign(label=plan_labels(samples))
    violating = samples[samples["robustness"] <= 0.0]
    rows = []
    for (label, run, level), part in violating.groupby(["label", "run_id", "level"],
                                                       sort=False):
        for column in margins:
            failing = int((part[column] <= 0.0).sum())
            rows.append({"label": label, "run_id": run, "level": level,
                         "violating": len(part), "predicate": column[len("margin_"):],
                         "failing": failing, "share": failing / len(part)})
    table = pd.DataFrame(rows, columns=["label", "run_id", "level", "violating",
                                        "predicate", "failing", "share"])
    return table.sort_values(["label", "level", "failing"], ascending=[True, True, False],
                             kind="stable").reset_index(drop=True)


def _failing_sentence(table: pd.DataFrame) -> str:
    if table.empty:
        return "No realisation violates the mission: no predicate fails."
    by = table.groupby("predicate")[["failing"]].sum()
    total = int(table.drop_duplicates(["run_id", "level"])["violating"].sum())
    by = by[by["failing"] > 0].sort_values("failing", ascending=False).head(3)
    named = ", ".join(f"{name} ({100 * row.failing / total:.0f} %)"
                      for name, row in by.iterrows())
    return (f"In the {total} violating realisations (all plans and levels) the predicates "
            f"failing most often are {named} (share of the violating realisations in which "
            f"each has margin <= 0).")


# ---------------------------------------------------------------------------- flights


def _flights(flights: pd.DataFrame, replans: pd.DataFrame | None) -> pd.DataFrame:
    """Per plan: flights, flights that triggered, triggers, recoveries, fallbacks,
    collisions (entries into rho_hat < 0), least rho_hat [m], recovery solve time median
    and max [ms], and the mission columns when the records carry them."""
    flights = flights.assign(label=plan_labels(flights.drop(columns=["seed"],
                                                            errors="ignore")))
    keys = ["run_id", "flight"]
    rows = []
    for key, part in flights.groupby(keys, sort=False):
        part = part.sort_values("t") if "t" in part else part
        rho = part["rho_hat"].to_numpy(dtype=float) if "rho_hat" in part else np.array([])
        below = rho < 0.0
        row = {"label": part["label"].iloc[0], "run_id": key[0], "flight": key[1],
               "least_rho_hat": float(np.nanmin(rho)) if rho.size else math.nan,
               "collisions": int(below[0]) + int(np.sum(below[1:] & ~below[:-1]))
               if rho.size else math.nan}  # no rho_hat: unknown, not "none"
        for column in MISSION_FLIGHT_COLUMNS:
            if column in part:
                row[column] = part[column].iloc[-1]
        rows.append(row)
    per_flight = pd.DataFrame(rows)
    events = replans if replans is not None and len(replans) else pd.DataFrame(
        columns=[*keys, "status", "fallback", "solve_time"])
    solved = events[events["status"] != "monitor only"] if "status" in events else events
    fallback = solved["fallback"].fillna(False).astype(bool) if "fallback" in solved else (
        pd.Series(False, index=solved.index))
    counts = pd.DataFrame({
        "triggers": events.groupby(keys).size(),
        "recoveries": solved[~fallback].groupby(keys).size(),
        "fallbacks": solved[fallback].groupby(keys).size(),
    })
    per_flight = per_flight.merge(counts.reset_index(), on=keys, how="left")
    for column in ("triggers", "recoveries", "fallbacks"):
        per_flight[column] = per_flight[column].fillna(0).astype(int)
    solved = solved.merge(per_flight[[*keys, "label"]], on=keys)
    table = per_flight.groupby("label", sort=False).agg(
        flights=("flight", "size"), triggered=("triggers", lambda s: int((s > 0).sum())),
        triggers=("triggers", "sum"), recoveries=("recoveries", "sum"),
        fallbacks=("fallbacks", "sum"),
        collisions=("collisions", lambda s: s.sum(min_count=len(s))),
        least_rho_hat=("least_rho_hat", "min"))
    times = solved.groupby("label")["solve_time"]
    table["solve_time_median_ms"] = times.median() * 1e3
    table["solve_time_max_ms"] = times.max() * 1e3
    if "mission_satisfied" in per_flight:
        table["mission_satisfied"] = per_flight.groupby("label")["mission_satisfied"].apply(
            lambda s: int(s.fillna(False).astype(bool).sum()))
    if "mission_robustness" in per_flight:
        table["least_mission_robustness"] = per_flight.groupby("label")[
            "mission_robustness"].min()
    if "mission_replans" in per_flight:
        table["mission_replans"] = per_flight.groupby("label")["mission_replans"].sum()
    return table.sort_index().reset_index()


def _flight_sentence(table: pd.DataFrame, all_times: pd.Series) -> str:
    flights, triggered = int(table["flights"].sum()), int(table["triggered"].sum())
    recoveries, fallbacks = int(table["recoveries"].sum()), int(table["fallbacks"].sum())
    collisions = table["collisions"].sum(min_count=len(table))
    if not math.isfinite(collisions):
        intruded = "whether any left the workspace or entered a forbidden region is not " \
                   "recorded (no rho_hat)"
    elif collisions:
        intruded = (f"{int(collisions)} entr{'y' if collisions == 1 else 'ies'} into a "
                    f"forbidden region or out of the workspace (rho_hat < 0)")
    else:
        intruded = "none left the workspace or entered a forbidden region (rho_hat >= 0)"
    least = table["least_rho_hat"].min()
    margin = (f"least critical margin rho_hat {least:.3f} m" if math.isfinite(least)
              else "no critical margin rho_hat recorded")
    outcome = (f"{triggered} triggered a recovery ({recoveries} recoveries, {fallbacks} "
               f"fallbacks)" if triggered else "none triggered a recovery")
    text = f"{flights} flights: {outcome}; {intruded}; {margin}"
    if len(all_times):
        text += (f"; recovery solve time median {all_times.median() * 1e3:.1f} ms, "
                 f"max {all_times.max() * 1e3:.1f} ms")
    if "mission_satisfied" in table:
        text += f"; {int(table['mission_satisfied'].sum())} of {flights} satisfied the mission"
    return text + "."


# ----------------------------------------------------------------------------- stages


def _stage_name(part: str) -> str:
    if part == "plan":
        return "plan + risk"
    if part.startswith("flight"):
        return "flights"
    return "all stages" if part == "all" else part


def _stages(runs: pd.DataFrame, plans: pd.DataFrame | None) -> tuple[pd.DataFrame, float]:
    """Cell wall time by stage (runs' ``part``): cells, total and max [s]; the planning
    solves (plans' total_time of the plans not taken from the cache) as their own row.
    Returns the table and the sweep's wall time [s] (first start to last end)."""
    parts = runs["part"] if "part" in runs else pd.Series("all", index=runs.index)
    table = runs.assign(stage=parts.fillna("all").map(_stage_name)).groupby(
        "stage", sort=False)["wall_time"].agg(cells="size", total_s="sum", max_s="max")
    if plans is not None and "cached" in plans:
        solved = plans[~plans["cached"].fillna(False).astype(bool)]
        time = "total_time" if "total_time" in solved else "solve_time"
        if time in solved and len(solved):
            planning = pd.DataFrame({"cells": [len(solved)], "total_s": [solved[time].sum()],
                                     "max_s": [solved[time].max()]},
                                    index=["of which planning (solver)"])
            at = list(table.index).index("plan + risk") + 1 if "plan + risk" in table.index \
                else len(table)
            table = pd.concat([table.iloc[:at], planning, table.iloc[at:]])
            table.index.name = "stage"
    wall = math.nan
    if "started_at" in runs and runs["started_at"].notna().all():
        try:
            start = pd.to_datetime(runs["started_at"], utc=True)
            end = start + pd.to_timedelta(runs["wall_time"], unit="s")
            wall = float((end.max() - start.min()).total_seconds())
        except (ValueError, TypeError):
            wall = math.nan
    return table.reset_index(), wall


# ------------------------------------------------------------------------ comparisons


def _change_words(name: str, unit: str, before: float, after: float, spec: str) -> str:
    delta = after - before
    if not (math.isfinite(before) and math.isfinite(after)):
        return f"{name} not recorded"
    if abs(delta) < 0.5 * 10 ** -int(spec[1:-1]):
        return f"leaves the {name} unchanged ({before:{spec}} {unit})"
    verb = "raises" if delta > 0 else "lowers"
    unit_text = f" {unit}" if unit.startswith("%") else f" {unit}"
    return (f"{verb} the {name} by {abs(delta):{spec}}{unit_text} "
            f"({before:{spec}} -> {after:{spec}})")


def _compare(plans: pd.DataFrame, axis: str, title: str) -> Comparison | None:
    """Plans side by side along ``axis`` (a column), the other swept columns fixed."""
    values = sorted(plans[axis].dropna().unique(), key=str)
    if len(values) < 2:
        return None
    others = [c for c in (*_param_columns(plans), "energy_weight") if c != axis
              and c in plans and plans[c].nunique() > 1]
    metrics = [m for m in PLAN_METRICS if m[0] in plans and plans[m[0]].notna().any()]
    if not any(m[0] == "energy_normalised" for m in metrics) and "energy" in plans:
        metrics.insert(1, ("energy", "energy", "J", 1.0, ".4g"))  # no hover reference
    rows, sentences = [], []
    changes: dict[tuple[object, int], list[tuple[float, float]]] = {}
    groups = plans.groupby(others) if others else [((), plans)]
    for key, part in groups:
        key = key if isinstance(key, tuple) else (key,)
        fixed = " ".join(f"{_short(c)}={v}" for c, v in zip(others, key, strict=True))
        by = part.set_index(axis)
        for column, name, unit, scale, _ in metrics:
            row = {"with": fixed or "all", "figure": f"{name} [{unit}]"}
            for value in values:
                row[f"{_short(axis)}={_value(value)}"] = (
                    float(by[column].get(value, math.nan)) * scale)
            rows.append(row)
        base = values[0]
        for value in values[1:]:
            if base not in by.index or value not in by.index:
                continue
            words = [_change_words(name, unit, float(by.at[base, column]) * scale,
                                   float(by.at[value, column]) * scale, spec)
                     for column, name, unit, scale, spec in metrics]
            for m, (column, _, _, scale, _) in enumerate(metrics):
                changes.setdefault((value, m), []).append(
                    (float(by.at[base, column]) * scale, float(by.at[value, column]) * scale))
            where = f" ({fixed})" if fixed else ""
            sentences.append(f"{_short(axis)} = {_value(value)} vs {_value(base)}{where}: "
                             + ", ".join(words) + ".")
    overall = " ".join(
        _overall(axis, value, values[0], metrics, changes, len(groups)) for value in values[1:]
        if any(key[0] == value for key in changes))
    return Comparison(title, pd.DataFrame(rows), tuple(sentences), overall)


def _overall(axis: str, value: object, base: object, metrics: list, changes: dict,
             settings: int) -> str:
    """One sentence for ``value`` vs ``base`` over every setting of the other axes: per
    figure the range of the change ("lowers the energy by 0.03 to 0.04 % of hovering")."""
    words = []
    for m, (_, name, unit, _, spec) in enumerate(metrics):
        pairs = [p for p in changes.get((value, m), []) if all(map(math.isfinite, p))]
        if not pairs:
            continue
        deltas = [after - before for before, after in pairs]
        low, high = min(deltas), max(deltas)
        tiny = 0.5 * 10 ** -int(spec[1:-1])
        if max(abs(low), abs(high)) < tiny:
            words.append(f"leaves the {name} unchanged")
            continue
        if low > -tiny and high > 0 or high < tiny and low < 0:
            verb = "raises" if high > 0 else "lowers"
            a, b = sorted((abs(low), abs(high)))
            amount = (f"{a:{spec}}" if f"{a:{spec}}" == f"{b:{spec}}"
                      else f"{a:{spec}} to {b:{spec}}")
            words.append(f"{verb} the {name} by {amount} {unit}")
        else:
            words.append(f"changes the {name} by {low:+{spec}} to {high:+{spec}} {unit}")
    where = f" (in all {settings} settings of the other axes)" if settings > 1 else ""
    return f"{_short(axis)} = {_value(value)} vs {_value(base)}{where}: " + ", ".join(words) + "."


def duration(seconds: float) -> str:
    """``seconds`` in words: "42 s", "3.5 min", "1.2 h"."""
    if seconds < 120:
        return f"{seconds:.0f} s"
    return f"{seconds / 60:.1f} min" if seconds < 7200 else f"{seconds / 3600:.1f} h"


def _short(column: str) -> str:
    return "w" if column == "energy_weight" else column.removeprefix("param_")


def _value(value: object) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


# ---------------------------------------------------------------------------- summary


def compute_findings(records: Mapping[str, pd.DataFrame | None]) -> Findings:
    """The findings of the records ``records[kind]`` (kinds of
    `stlmission.experiments.sweep.records.KINDS`, None where absent)."""
    runs, plans = records.get("runs"), records.get("plans")
    risk, flights = records.get("risk"), records.get("flights")
    replans, trajectories = records.get("replans"), records.get("trajectories")
    sentences: list[str] = []
    missing: list[str] = []
    comparisons: list[Comparison] = []
    plan_table = risk_table = flight_table = stage_table = None
    wall = math.nan
    if plans is not None and len(plans):
        plan_table = _plans(plans, trajectories)
        verified = int(plan_table["verified"].sum())
        low, high = plan_table["robustness"].min(), plan_table["robustness"].max()
        span = f"{low:.3f} m" if f"{low:.3f}" == f"{high:.3f}" else f"{low:.3f} to {high:.3f} m"
        sentences.append(f"{verified} of {len(plan_table)} plans verified (exact robustness "
                         f"> 0); robustness {span}.")
        for axis, title in (("energy_weight", "w"),
                            *((c, _short(c)) for c in _param_columns(plan_table))):
            comparison = _compare(plan_table, axis, title)
            if comparison is not None:
                comparisons.append(comparison)
        energy = next((c for c in comparisons if c.axis == "w"), None)
        if energy is not None and energy.overall:
            sentences.append(energy.overall)
    if risk is not None and len(risk):
        risk_table = _risk(risk)
        sentence, comparison = _risk_growth(risk_table)
        sentences.append(sentence)
        comparisons.append(comparison)
    samples = records.get("samples")
    failing = _failing_predicates(samples) if samples is not None and len(samples) else None
    if failing is not None:
        sentences.append(_failing_sentence(failing))
    else:
        missing.append("The samples records carry no margin_<predicate> columns (written "
                       "before the risk stage recorded them), so the predicates failing "
                       "most often in the violating realisations cannot be computed from "
                       "the records.")
    if flights is not None and len(flights):
        flight_table = _flights(flights, replans)
        solved = replans[replans["status"] != "monitor only"] if (
            replans is not None and "status" in replans) else replans
        times = solved["solve_time"].dropna() if solved is not None and "solve_time" in \
            solved else pd.Series([], dtype=float)
        sentences.append(_flight_sentence(flight_table, times))
        absent = [c for c in MISSION_FLIGHT_COLUMNS if c not in flights]
        if absent:
            missing.append(f"The flights records have no {', '.join(absent)}: the "
                           f"flights' mission outcome is not shown.")
    if runs is not None and len(runs):
        stage_table, wall = _stages(runs, plans)
        total = f"{duration(wall)} wall time" if math.isfinite(wall) else \
            "an unknown wall time (no start times)"
        failed = int((runs["status"] != "ok").sum()) if "status" in runs else 0
        sentences.append(
            f"The sweep ran {len(runs)} cells ({failed} failed) in {total}; the cells' "
            + ", ".join(f"{row.stage} {duration(row.total_s)}"
                        for row in stage_table.itertuples()) + " (summed over workers).")
        missing.append("The runs records time whole cells: the risk stage's own time is "
                       "inside the plan + risk cells and is not recorded separately.")
    return Findings(tuple(sentences), plan_table, risk_table, flight_table, stage_table,
                    wall, failing, tuple(comparisons), tuple(missing))

