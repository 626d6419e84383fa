"""What a sweep found, computed from its records only (no HTML): per plan its verified
robustness, margins and energy figures (`plan_findings`); the risk in the paper's layout
(`risk_findings`); the predicates failing most often (`failing_predicates`); the flights'
outcome (`flight_findings`); the wall time by stage (`stage_times`); and the comparisons
along whatever the sweep varies (`comparisons`, in words by `comparison_words`).

Units: robustness, margins, VaR/CVaR and path length [m]; energy as a fraction of the
hovering energy over the same horizon; rotor speeds [Hz]; speeds [m/s]; times [s]
(solve times of recoveries [ms]).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import pandas as pd

from stlmission.experiments.sweep.comparisons import Comparison, compare_plans
from stlmission.experiments.sweep.failing_predicates import failing_predicates, failing_sentence
from stlmission.experiments.sweep.flight_findings import (
    MISSION_FLIGHT_COLUMNS,
    flight_sentence,
    flight_table,
)
from stlmission.experiments.sweep.plan_findings import plan_sentence, plan_table
from stlmission.experiments.sweep.plan_labels import (
    OPTION_PREFIX,
    axis_name,
    param_columns,
    plan_labels,
)
from stlmission.experiments.sweep.risk_findings import risk_growth, risk_table
from stlmission.experiments.sweep.stage_times import (
    duration,
    session_count,
    stage_sentence,
    stage_table,
)

__all__ = ["Comparison", "Findings", "compute_findings", "duration", "plan_labels"]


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
    sweep_wall_time: float  # [s], the union of the cells' [start, end]; NaN if unknown
    failing_predicates: pd.DataFrame | None
    comparisons: tuple[Comparison, ...]
    missing: tuple[str, ...] = field(default=())


def compute_findings(records: Mapping[str, pd.DataFrame | None],
                     sessions: Sequence[str] = ()) -> Findings:
    """The findings of the records ``records[kind]`` (kinds of
    `stlmission.experiments.sweep.records.KINDS`, None where absent); ``sessions``: the
    start times of the sweep's runs into its folder (`manifests.SweepManifest`), when
    known."""
    runs, plans = records.get("runs"), records.get("plans")
    risk, flights = records.get("risk"), records.get("flights")
    replans, trajectories = records.get("replans"), records.get("trajectories")
    sentences: list[str] = []
    missing: list[str] = []
    comparisons: list[Comparison] = []
    plans_found = risk_found = flights_found = stages = None
    wall = float("nan")
    if plans is not None and len(plans):
        plans_found = plan_table(plans, trajectories)
        sentences.append(plan_sentence(plans_found))
        axes = ["energy_weight", "plan_method", *param_columns(plans_found),
                *(c for c in plans_found if c.startswith(OPTION_PREFIX))]
        for axis, title in ((c, axis_name(c)) for c in axes if c in plans_found):
            comparison = compare_plans(plans_found, axis, title)
            if comparison is not None:
                comparisons.append(comparison)
        energy = next((c for c in comparisons if c.axis == "w"), None)
        if energy is not None and energy.overall:
            sentences.append(energy.overall)
    if risk is not None and len(risk):
        risk_found = risk_table(risk)
        sentence, comparison = risk_growth(risk_found)
        sentences.append(sentence)
        comparisons.append(comparison)
    samples = records.get("samples")
    failing = failing_predicates(samples) if samples is not None and len(samples) else None
    if failing is not None:
        sentences.append(failing_sentence(failing))
    else:
        missing.append("The samples records carry no margin_<predicate> columns (written "
                       "before the risk stage recorded them), so the predicates failing "
                       "most often in the violating realisations cannot be computed from "
                       "the records.")
    if flights is not None and len(flights):
        flights_found = flight_table(flights, replans)
        solved = replans[replans["status"] != "monitor only"] if (
            replans is not None and "status" in replans) else replans
        times = solved["solve_time"].dropna() if solved is not None and "solve_time" in \
            solved else pd.Series([], dtype=float)
        sentences.append(flight_sentence(flights_found, times))
        absent = [c for c in MISSION_FLIGHT_COLUMNS if c not in flights]
        if absent:
            missing.append(f"The flights records have no {', '.join(absent)}: the "
                           f"flights' mission outcome is not shown.")
    if runs is not None and len(runs):
        stages, wall = stage_table(runs, plans)
        sentences.append(stage_sentence(runs, stages, wall,
                                        session_count(runs, sessions)))
        if "risk_time" not in runs:
            missing.append("The runs records time whole cells (written before they timed "
                           "each stage): the risk stage's own time is inside the plan + "
                           "risk cells and is not recorded separately.")
    return Findings(tuple(sentences), plans_found, risk_found, flights_found, stages,
                    wall, failing, tuple(comparisons), tuple(missing))
