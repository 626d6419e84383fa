"""The re-planner of a closed-loop risk analysis in one process: the mission loaded and
its problem built once, the nominal plan it warm-starts from, the samples before the
observation time it keeps, and one re-plan per pose (with the floor relaxed when kappa
cannot be reached, keeping the better of the two)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from stlmission.compiler.planning.options import planner_options
from stlmission.compiler.planning.planner import Plan, plan_mission
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.mission import load_mission

# The floor of the second solve when kappa is out of reach: no floor at all.
RELAXED_KAPPA = -math.inf


@dataclass(frozen=True)
class ReplanRequest:
    """What every worker needs: the mission (file and --set params, loaded once per
    worker), the nominal plan (its trajectory and one-row summary), the sampled frame,
    the observation time [s] (samples t_k < observe_at are fixed to the nominal plan's)
    and the floor kappa (None: the plan's)."""

    mission_path: Path
    params: Mapping[str, str]
    trajectory: pd.DataFrame
    summary: pd.Series
    frame: str
    observe_at: float
    kappa: float | None = None


def observation_steps(observe_at: float, step: float) -> int:
    """j: the samples 0..j-1 lie before ``observe_at`` [s] and stay as planned, sample j
    (the state at ``observe_at``) is where the re-plan starts; 0 for observe_at = 0."""
    return math.ceil(observe_at / step - 1e-9)


class PoseReplanner:
    """Re-plans the mission of ``request`` for one pose of its frame at a time."""

    def __init__(self, request: ReplanRequest) -> None:
        self.request = request
        self.mission = load_mission(request.mission_path, dict(request.params)).compiled
        self.prefix_steps = observation_steps(request.observe_at, self.mission.step)
        summary = request.summary
        self.kappa = float(summary["kappa"]) if request.kappa is None else request.kappa
        self.energy_weight = float(summary["energy_weight"])
        self.options = {str(k)[len("option_"):]: v for k, v in summary.items()
                        if str(k).startswith("option_")}
        self.planner_options = planner_options(getattr(self.mission.plan, "options", ()),
                                               self.options or None)
        # the samples that stay as planned: 0..j (row j is where the re-plan starts)
        self.prefix = request.trajectory.iloc[:self.prefix_steps + 1].reset_index(drop=True)
        if self.prefix_steps > 0:
            raise NotImplementedError("a later observation needs compiler.planning.replan")

    def solve(self, pose: FramePose) -> Plan:
        """The re-plan for ``pose``: at kappa, else the better of that and one with the
        floor relaxed; its robustness verified exactly against ``pose``."""
        mission = dataclasses.replace(
            self.mission, poses={**self.mission.poses, self.request.frame: pose})
        plan = plan_mission(mission, "exact", self.energy_weight, self.kappa,
                            options=self.options or None)
        if plan.success:
            return plan
        relaxed = plan_mission(mission, "exact", self.energy_weight, RELAXED_KAPPA,
                               options=self.options or None)
        best = relaxed if relaxed.robustness > plan.robustness else plan
        return dataclasses.replace(
            best, success=False,
            message=f"kappa {self.kappa:g} not reached ({plan.message}); best re-plan "
                    f"{best.robustness:.4f} with the floor relaxed ({relaxed.message})")
