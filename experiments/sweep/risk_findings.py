"""The risk a sweep found, from its risk records: the paper's layout (levels x beta, VaR
and CVaR [m] with their DKW bounds, P(violation) with its Clopper-Pearson interval) and
whether the risk grows with the covariance, level against level."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from stlmission.experiments.sweep.comparisons import Comparison
from stlmission.experiments.sweep.plan_labels import plan_labels

__all__ = ["risk_growth", "risk_table"]


def _level_order(risk: pd.DataFrame) -> list[str]:
    """Levels from the lowest to the highest position variance (record order if the
    records carry no variance)."""
    variance = [c for c in risk.columns if c.endswith("_position_variance_x")]
    levels = list(dict.fromkeys(risk["level"]))
    if variance:
        by = risk.groupby("level")[variance[0]].first()
        levels.sort(key=lambda level: float(by.get(level, math.nan)))
    return levels


def risk_table(risk: pd.DataFrame) -> pd.DataFrame:
    """The paper's layout as a long table: label, run_id, level, beta, VaR and CVaR [m]
    with their DKW bounds, P(violation) with its Clopper-Pearson interval (exact
    semantics only)."""
    if "semantics" in risk:
        risk = risk[risk["semantics"] == "exact"]
    risk = risk.assign(label=plan_labels(risk))
    order = {level: i for i, level in enumerate(_level_order(risk))}
    columns = ["label", "run_id", "level", "K", "beta", "var", "var_lower", "var_upper",
               "cvar", "cvar_lower", "cvar_upper", "violation_probability",
               "violation_lower", "violation_upper"]
    table = risk[[c for c in columns if c in risk.columns]].copy()
    table["level_rank"] = table["level"].map(order)
    keys = ["label", "run_id"] if "run_id" in table else ["label"]
    return table.sort_values([*keys, "level_rank", "beta"], kind="stable"
                             ).reset_index(drop=True)


def _plan_key(risk: pd.DataFrame) -> str:
    """The column that tells the plans of a `risk_table` apart: each cell's own risk
    (``run_id``; labels can repeat), else the label."""
    return "run_id" if "run_id" in risk else "label"


def risk_growth(risk: pd.DataFrame) -> tuple[str, Comparison]:
    """Whether VaR and CVaR grow with the level in every plan and beta (``risk``: a
    `risk_table`); the sentence and the level-vs-level comparison (CVaR at the largest
    beta, P(violation))."""
    beta = float(risk["beta"].max())
    top = risk[risk["beta"] == beta]
    plan = _plan_key(risk)
    growing, shrinking = [], []
    for _, part in risk.groupby(plan, sort=False):
        ok = all(np.all(np.diff(rows.sort_values("level_rank")[m].to_numpy()) >= 0)
                 for _, rows in part.groupby("beta") for m in ("var", "cvar"))
        (growing if ok else shrinking).append(str(part["label"].iloc[0]))
    index = list(dict.fromkeys(["label", plan]))
    table = top.pivot_table(index=index, columns="level", values="cvar", sort=False)
    levels = list(dict.fromkeys(top.sort_values("level_rank")["level"]))
    table = table[levels].add_prefix(f"CVaR b={beta:g} [m] ").reset_index()
    table.columns.name = None
    lo, hi = levels[0], levels[-1]
    first, last = top[top["level"] == lo], top[top["level"] == hi]
    rise = (last.set_index(plan)["cvar"] - first.set_index(plan)["cvar"]).dropna()
    p_lo = first["violation_probability"].mean() * 100
    p_hi = last["violation_probability"].mean() * 100
    if len(levels) < 2:
        sentence = f"Risk is computed at one level only ({lo}): no growth to compare."
        return sentence, Comparison("level", table, (sentence,))
    span = (f"CVaR at beta = {beta:g} {_change(rise)} "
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


def _change(rise: pd.Series) -> str:
    """The plans' change of a value in words: "rises by 0.301 m", "falls by 0.1 m", or
    "changes by -0.1 to 0.3 m" when the plans differ in sign."""
    lo, hi = float(rise.min()), float(rise.max())
    if lo >= 0.0 or hi <= 0.0:
        verb = "rises" if lo >= 0.0 else "falls"
        low, high = sorted((abs(lo), abs(hi)))
        amount = f"{low:.3f} m" if low == high else f"{low:.3f} to {high:.3f} m"
        return f"{verb} by {amount}"
    return f"changes by {lo:.3f} to {hi:.3f} m"
