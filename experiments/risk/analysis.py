"""Uncertainty-aware risk analysis of a fixed plan (paper: "Uncertainty-aware risk
analysis"): K seeded draws of the uncertain frames' poses per level, the exact (and
optionally smooth) robustness of the whole spec for all of them at once, and the risk
table of `table` and `rows`. Conventions and the support derivation: docs/risk.md."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from stlmission.compiler.semantics.robustness import SmoothSemantics
from stlmission.experiments.risk.batch import (
    batch_robustness,
    fixed_signals,
    pose_robustness,
    robustness_support,
    witness_times,
)
from stlmission.experiments.risk.defaults import BETAS, DELTA, SAMPLES
from stlmission.experiments.risk.memory import risk_cost
from stlmission.experiments.risk.rows import (
    cvar_lower_bound,
    level_uncertainty_columns,
    provenance,
    risk_rows,
)
from stlmission.experiments.risk.sampling import (
    PAPER_POSITION_VARIANCES,
    RiskLevel,
    frame_uncertainty,
    paper_levels,
    pose_chunks,
    sample_frame_poses,
    sample_rpy,
    with_position_variance,
)
from stlmission.experiments.risk.trajectories import (
    piecewise_linear_trajectory,
    trajectory_plan_id,
)
from stlmission.mission import Mission

__all__ = [
    "PAPER_POSITION_VARIANCES",
    "RiskLevel",
    "RiskResult",
    "analyse_risk",
    "batch_robustness",
    "cvar_lower_bound",
    "frame_uncertainty",
    "paper_levels",
    "piecewise_linear_trajectory",
    "robustness_support",
    "sample_frame_poses",
    "trajectory_plan_id",
    "with_position_variance",
]


@dataclass
class RiskResult:
    """Outcome of `analyse_risk`.

    Attributes:
        table: one row per level, semantics and beta (the ``risk.parquet`` table).
        samples: one row per level and realisation (the ``samples.parquet`` table):
            level, sample, robustness, optionally smooth_robustness and margin_<name>,
            and the sampled pose of each uncertain frame (<frame>_x/_y/_z [m],
            <frame>_roll/_pitch/_yaw [rad]); None when the rows went to a ``sink``.
        levels: the levels analysed.
        histograms: per level, the histogram of the robustness shown in the figure
            (`HISTOGRAM_BINS` counts and their edges; the smooth robustness when asked).
    """

    table: pd.DataFrame
    samples: pd.DataFrame | None
    levels: tuple[RiskLevel, ...] = field(default_factory=tuple)
    histograms: Mapping[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)


HISTOGRAM_BINS = 80


def analyse_risk(
    mission: Mission,
    trajectory,
    samples: int = SAMPLES,
    seed: int = 0,
    betas: Sequence[float] = BETAS,
    delta: float = DELTA,
    levels: Sequence[RiskLevel] | None = None,
    smooth: bool = False,
    margins: bool = False,
    target: float = 0.8,
    plan_id: str | None = None,
    chunk: int | None = None,
    sink: Callable[[pd.DataFrame], None] | None = None,
) -> RiskResult:
    """Risk of ``mission`` failing on the fixed ``trajectory`` under pose uncertainty.

    Args:
        mission: a loaded mission.
        trajectory: one trajectory (DataFrame, pyarrow Table or dict of 1-D arrays).
        samples: K realisations per level (positive integer).
        seed: seed of ``numpy.random.default_rng``; level i uses the i-th child of
            ``SeedSequence(seed)`` so levels are independent and reproducible.
        betas: risk levels in (0, 1).
        delta: failure probability of the confidence statements, in (0, 1).
        levels: uncertainty levels; default: one level "declared" with the mission's
            ``uncertainty`` declarations.
        smooth: also evaluate the smooth robustness (parameter: the plan's ``smoothing``)
            and add its rows (``semantics = "smooth"``) to the table.
        margins: add each named predicate's per-realisation margin to ``samples``.
        target: success probability to certify at confidence 1 - delta (one-sided
            Clopper-Pearson lower bound of P(robustness > 0) >= target).
        plan_id: identifier of the plan; default: a hash of the trajectory's content.
        chunk: poses drawn and evaluated at a time; default: what fits
            `memory.MEMORY_BUDGET`. The results do not depend on it.
        sink: receives the samples table chunk by chunk instead of `RiskResult.samples`
            (so memory stays bounded for any K).

    Raises:
        ValueError: bad arguments, no uncertainty to sample, or an unknown frame.
    """
    if isinstance(samples, bool) or not isinstance(samples, int | np.integer) or samples < 1:
        raise ValueError(f"samples must be a positive integer, got {samples!r}")
    if not 0.0 <= float(target) <= 1.0:
        raise ValueError(f"target must be a probability in [0, 1], got {target!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    if levels is None:
        if not mission.uncertainties:
            raise ValueError("the mission declares no uncertainty; give levels or --cov")
        levels = (RiskLevel("declared", tuple(mission.uncertainties)),)
    levels = tuple(levels)
    if not levels:
        raise ValueError("levels is empty")
    frame_names = set(mission.frames)
    for level in levels:
        for u in level.uncertainties:
            if u.frame not in frame_names:
                raise ValueError(f"level '{level.name}': the mission has no frame '{u.frame}'")
    frame_df = trajectory if isinstance(trajectory, pd.DataFrame) else pd.DataFrame(
        {k: np.asarray(v) for k, v in dict(trajectory).items()}
        if isinstance(trajectory, Mapping) else trajectory.to_pandas())
    plan_id = plan_id or trajectory_plan_id(frame_df)
    values = fixed_signals(mission, trajectory)
    smooth_sem = SmoothSemantics(mission.plan.smoothing) if smooth else None
    if chunk is None:
        chunk = risk_cost(int(samples), len(levels),
                          max(len(level.uncertainties) for level in levels), 1 + smooth,
                          len(mission.definitions) if margins else 0,
                          next(iter(values.values())).shape[-1]).chunk

    run = provenance(mission, plan_id, {
        "K": int(samples), "seed": int(seed), "delta": float(delta), "target": float(target),
        "betas": [float(b) for b in betas], "smooth": bool(smooth), "margins": bool(margins),
        "levels": [[level.name, level_uncertainty_columns(level)["uncertainty"]]
                   for level in levels]})
    times = witness_times(mission, values) if margins else None  # the nominal plan's
    children = np.random.SeedSequence(seed).spawn(len(levels))
    rows: list[dict] = []
    sample_tables: list[pd.DataFrame] = []
    histograms: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for level, child in zip(levels, children, strict=True):
        rng = np.random.default_rng(child)
        exact_parts: list[np.ndarray] = []
        smooth_parts: list[np.ndarray] = []
        for start, poses in pose_chunks(level.uncertainties, int(samples), rng, int(chunk)):
            rho, rho_s, chunk_margins = pose_robustness(mission, poses, values,
                                                        smooth=smooth_sem, margins=times)
            exact_parts.append(rho)
            table = {"run_id": run["run_id"], "mission_hash": run["mission_hash"],
                     "plan_id": plan_id, "level": level.name,
                     "sample": np.arange(start, start + rho.size, dtype=np.int64),
                     "robustness": rho}
            if rho_s is not None:
                smooth_parts.append(rho_s)
                table["smooth_robustness"] = rho_s
            for name, margin in chunk_margins.items():
                table[f"margin_{name}"] = margin
            for frame, pose in poses.items():
                rpy = sample_rpy(pose)
                for i, axis in enumerate("xyz"):
                    table[f"{frame}_{axis}"] = pose.position[:, i]
                for i, angle in enumerate(("roll", "pitch", "yaw")):
                    table[f"{frame}_{angle}"] = rpy[:, i]
            if sink is not None:
                sink(pd.DataFrame(table))
            else:
                sample_tables.append(pd.DataFrame(table))
        support = robustness_support(mission, trajectory,
                                     [u.frame for u in level.uncertainties])
        rho = np.concatenate(exact_parts)
        kinds: list[tuple[str, np.ndarray, tuple[float, float]]] = [("exact", rho, support)]
        if smooth_sem is not None:
            kinds.append(("smooth", np.concatenate(smooth_parts), (-math.inf, support[1])))
        shown = kinds[-1][1]
        histograms[level.name] = np.histogram(shown[np.isfinite(shown)], bins=HISTOGRAM_BINS)
        common = {**run, "level": level.name, "K": int(samples), "delta": float(delta),
                  "seed": int(seed), "loop": "open", "observe_at": math.nan,
                  **level_uncertainty_columns(level)}
        for kind, values_k, (rho_min, rho_max) in kinds:
            rows += risk_rows(kind, values_k, rho_min, rho_max, betas, delta, target, common)
    table = pd.DataFrame(rows)
    if sink is not None:
        return RiskResult(table, None, levels, histograms)
    return RiskResult(table, pd.concat(sample_tables, ignore_index=True), levels, histograms)
