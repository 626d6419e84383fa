"""The whole mission re-planned in flight from the flown prefix, for where the worker is:
the flight's side of `compiler.planning.replan` (built once per mission before the
flight, so the first re-plan does not pay the build)."""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pandas as pd

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.language.errors import PlanningError
from stlmission.compiler.planning.prefix import Prefix
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.runtime.config import WorkerConfig

__all__ = ["MissionReplan", "MissionReplanner"]


@dataclass(frozen=True)
class MissionReplan:
    """One mission re-plan: the whole mission's ``trajectory`` table (samples 0..j the
    prefix; None when it failed), its exact ``robustness`` verified against the poses it
    was planned for, ``success`` (verified >= the mission's kappa), the planner's
    ``message`` and the wall-clock ``solve_time`` [s] of the request."""

    trajectory: pd.DataFrame | None
    robustness: float
    success: bool
    message: str
    solve_time: float


class MissionReplanner:
    """The mission's re-plan problem (`compiler.planning.replan.mission_problem`).

    Args:
        mission: The mission flown.
        config: ``[worker]`` of the runtime config (the re-plan's iteration, round and
            wall-clock limits).
    """

    def __init__(self, mission: CompiledMission, config: WorkerConfig):
        from stlmission.compiler.planning.replan import mission_problem

        self.mission = mission
        self.problem = mission_problem(mission, {"max_iter": config.planner_max_iter,
                                                 "rounds": config.planner_rounds,
                                                 "max_wall_time": config.planner_max_wall_time})

    def solve(self, frames: Mapping[str, FramePose], prefix: np.ndarray,
              warm: pd.DataFrame) -> MissionReplan:
        """The mission re-planned for ``frames`` (constant poses) from ``prefix`` (j+1, nx)
        (the flown states at the mission's samples 0..j-1 and the state predicted at
        sample j), warm-started from the active plan's table ``warm``."""
        started = time.perf_counter()
        try:
            plan = self.problem.solve(frames=dict(frames),
                                      prefix=Prefix(np.asarray(prefix).T),
                                      warm=warm)
        except PlanningError as error:
            return MissionReplan(None, math.nan, False, str(error),
                                 time.perf_counter() - started)
        elapsed = time.perf_counter() - started
        return MissionReplan(plan.trajectory if plan.success else None,
                             float(plan.robustness), bool(plan.success), str(plan.message),
                             elapsed)
