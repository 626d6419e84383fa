"""Risk with the loop closed (issue 14 part 4): for each of K sampled poses the mission
re-planned warm from the nominal plan with the samples before the observation time
fixed, scored exactly against that pose; the open-loop (the nominal plan under the same
poses) and closed-loop rows side by side with the same measures, and each closed-loop
violation classified by cause."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.planning.planner import meets_kappa
from stlmission.compiler.semantics.geometry import FramePose, rotation_matrix
from stlmission.experiments.risk.analysis import RiskResult
from stlmission.experiments.risk.batch import batch_robustness, fixed_signals, robustness_support
from stlmission.experiments.risk.causes import CAUSES, continuation_bound
from stlmission.experiments.risk.defaults import BETAS, DELTA
from stlmission.experiments.risk.replans import (
    PoseReplan,
    kept_plan,
    replan_poses,
    replans_table,
)
from stlmission.experiments.risk.rows import level_uncertainty_columns, provenance, risk_rows
from stlmission.experiments.risk.sampling import RiskLevel, sample_frame_poses, sample_rpy
from stlmission.experiments.risk.warm_plan import ReplanRequest, observation_steps
from stlmission.mission import Mission


def analyse_adaptive_risk(
    mission: Mission,
    trajectory: pd.DataFrame,
    summary: pd.Series,
    levels: Sequence[RiskLevel],
    samples: int,
    seed: int = 0,
    betas: Sequence[float] = BETAS,
    delta: float = DELTA,
    target: float = 0.8,
    observe_at: float = 0.0,
    plan_id: str = "",
    params: Mapping[str, str] | None = None,
    workers: int = 2,
    progress: bool = False,
    keep_verified: bool = False,
    on_replan: Callable[[str, PoseReplan], None] | None = None,
) -> tuple[RiskResult, pd.DataFrame]:
    """Open- and closed-loop risk of the plan (``trajectory`` and its one-row ``summary``)
    of ``mission`` (loaded with ``params``) at each level, K = ``samples`` poses each.

    The poses are those `analyse_risk` draws for the same seed (level i: the i-th child
    of ``SeedSequence(seed)``), so the open-loop rows equal its rows. Each level samples
    one frame. ``workers`` > 1 processes load the mission from its file with ``params``
    (the --set values); 1 re-plans in this process with ``mission`` itself (a sweep's
    cell, already on a worker). ``keep_verified``: a pose in which the plan already
    reaches kappa, or in which no continuation of the fixed samples can satisfy the
    mission, keeps the plan (it is the closed loop's trajectory, scored by its exact
    robustness there) instead of being re-planned. ``on_replan(level name, re-plan)``
    is called as each pose's result comes. Returns the result (table with
    ``loop`` = open|closed, ``observe_at`` [s] and ``keep_verified``; samples with open-
    and closed-loop robustness, success, cause, message, guess) and the re-planned (or kept)
    trajectories (one row per level, sample and time).
    """
    compiled = mission.compiled
    if not 0.0 <= observe_at < compiled.horizon:
        raise ValueError(f"observe_at must be in [0, {compiled.horizon:g}) s, got {observe_at}")
    values = fixed_signals(compiled, trajectory)
    run = provenance(compiled, plan_id, {
        "K": int(samples), "seed": int(seed), "delta": float(delta), "target": float(target),
        "betas": [float(b) for b in betas], "observe_at": float(observe_at),
        "keep_verified": bool(keep_verified), "params": dict(params or {}),
        "levels": [[level.name, level_uncertainty_columns(level)["uncertainty"]]
                   for level in levels]})
    children = np.random.SeedSequence(seed).spawn(len(levels))
    rows: list[dict] = []
    sample_tables: list[pd.DataFrame] = []
    replanned: list[pd.DataFrame] = []
    for level, child in zip(levels, children, strict=True):
        if len(level.uncertainties) != 1:
            raise ValueError(f"level '{level.name}': the closed loop samples one frame, "
                             f"this level samples {len(level.uncertainties)}")
        frame = level.uncertainties[0].frame
        rng = np.random.default_rng(child)
        pose = sample_frame_poses(level.uncertainties[0], int(samples), rng)
        open_rho = batch_robustness(compiled, trajectory, {frame: pose}, signals=values)
        u = level.uncertainties[0]
        mean = FramePose(np.asarray(u.position_mean, float), rotation_matrix(*u.rpy_mean))
        request = ReplanRequest(Path(compiled.path), dict(params or {}), trajectory, summary,
                                frame, float(observe_at), mean=mean)
        kept = kept_plans(compiled, trajectory, frame, pose, open_rho,
                          float(summary["kappa"]), float(observe_at)) if keep_verified else {}
        replans = replan_poses(request, pose, workers=workers, progress=progress,
                               mission=compiled, kept=kept, on_replan=None
                               if on_replan is None else partial(on_replan, level.name))
        closed_rho = np.array([r.robustness for r in replans])
        causes = [r.diagnosis.cause for r in replans]
        rpy = sample_rpy(pose)
        table = {"run_id": run["run_id"], "mission_hash": run["mission_hash"],
                 "plan_id": plan_id, "level": level.name,
                 "sample": np.arange(samples, dtype=np.int64),
                 "robustness": open_rho, "closed_robustness": closed_rho,
                 "success": [r.success for r in replans], "cause": causes,
                 "message": [r.message for r in replans],
                 "prefix_bound": [r.diagnosis.prefix_bound for r in replans],
                 "milp_margin": [r.diagnosis.milp_margin for r in replans],
                 "milp_optimal": [r.diagnosis.milp_optimal for r in replans],
                 "replan_time": [r.solve_time for r in replans],
                 "replan_cpu_time": [r.cpu_time for r in replans],
                 "guess": [r.guess for r in replans]}
        for i, axis in enumerate("xyz"):
            table[f"{frame}_{axis}"] = pose.position[:, i]
        for i, angle in enumerate(("roll", "pitch", "yaw")):
            table[f"{frame}_{angle}"] = rpy[:, i]
        sample_tables.append(pd.DataFrame(table))
        replanned.append(replans_table(replans, level.name))
        common = {**run, "level": level.name, "K": int(samples), "delta": float(delta),
                  "seed": int(seed), "observe_at": float(observe_at),
                  "keep_verified": bool(keep_verified), **level_uncertainty_columns(level)}
        support = robustness_support(compiled, trajectory, [frame])
        split = cause_split(causes)
        rows += risk_rows("exact", open_rho, *support, betas, delta, target,
                          {**common, "loop": "open", **dict.fromkeys(split, math.nan)})
        # each re-plan is another trajectory: no a-priori support of its robustness
        rows += risk_rows("exact", closed_rho, -math.inf, math.inf, betas, delta, target,
                          {**common, "loop": "closed", **split})
    result = RiskResult(pd.DataFrame(rows), pd.concat(sample_tables, ignore_index=True),
                        tuple(levels), {})
    return result, pd.concat(replanned, ignore_index=True)


def kept_plans(mission: CompiledMission, trajectory: pd.DataFrame, frame: str,
               poses: FramePose, robustness: np.ndarray, kappa: float, observe_at: float
               ) -> dict[int, PoseReplan]:
    """The samples whose pose the plan (``trajectory``, of exact robustness
    ``robustness`` (K,) in the K ``poses`` of ``frame``) already satisfies at ``kappa``,
    or in which no continuation of its samples before ``observe_at`` [s] can satisfy the
    mission (a re-plan could not help): sample -> the plan kept (`replans.kept_plan`)."""
    prefix = trajectory.iloc[:observation_steps(observe_at, mission.step) + 1]
    kept = {}
    for k in range(robustness.shape[0]):
        bound = continuation_bound(
            mission, {frame: FramePose(poses.position[k], poses.rotation[k])}, prefix)
        if meets_kappa(robustness[k], kappa) or bound <= 0.0:
            kept[k] = kept_plan(k, robustness[k], bound, kappa, trajectory)
    return kept


def cause_split(causes: Sequence[str]) -> dict[str, float]:
    """The fraction of all samples violated for each cause (cause_<name> columns)."""
    K = len(causes)
    return {f"cause_{name}": sum(c == name for c in causes) / K for name in CAUSES}
