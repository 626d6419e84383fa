"""Which predicates fail in the realisations that violate the mission, from the samples'
``margin_<name>`` columns [m]: per plan and level, in how many of the violating
realisations (robustness <= 0) each predicate has margin <= 0."""

from __future__ import annotations

import pandas as pd

from stlmission.experiments.sweep.plan_labels import plan_labels

__all__ = ["failing_predicates", "failing_sentence"]


def failing_predicates(samples: pd.DataFrame) -> pd.DataFrame | None:
    """Per plan and level, for every predicate: how many of the violating realisations it
    fails in and that share; the most frequent first. None if the samples carry no
    margins."""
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


def failing_sentence(table: pd.DataFrame) -> str:
    """The three predicates failing most often over all plans and levels, with their share
    of the violating realisations."""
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
