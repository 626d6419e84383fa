"""The whole mission re-planned in flight from the flown prefix, for where the worker was
and is: the flight's side of `compiler.planning.replan`.

The frames of a re-plan are timed poses (one pose per mission sample): the pose the
runtime believed in for the samples before the move was observed, the observed one after,
so the flown prefix is judged against where the worker stood while it was flown (as the
flight's `mission_robustness` is)."""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pandas as pd

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.language.errors import PlanningError
from stlmission.compiler.planning.carried import final_poses
from stlmission.compiler.planning.prefix import Prefix
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.compiler.semantics.signals import TrajectoryError
from stlmission.runtime.config import WorkerConfig

__all__ = ["MissionReplan", "MissionReplanner", "final_poses"]


@dataclass(frozen=True)
class MissionReplan:
    """One mission re-plan: the whole mission's ``trajectory`` table (samples 0..j the
    prefix; None when it failed), its exact ``robustness`` verified against the poses it
    was planned for (NaN when nothing was solved: the flown prefix rules kappa out, the
    message gives its bound), ``success`` (verified >= the mission's kappa), the planner's
    ``message``, the wall-clock ``solve_time`` [s] of the request, its ``cpu_time``
    [s] (this process, every thread) and the planner's IPOPT ``iterations`` (every round
    and window; 0 when nothing was solved)."""

    trajectory: pd.DataFrame | None
    robustness: float
    success: bool
    message: str
    solve_time: float
    cpu_time: float = math.nan
    iterations: int = 0


class MissionReplanner:
    """The mission's re-plan problem (`compiler.planning.replan.mission_problem`): the
    options are checked once before the flight; each solve is a `MissionProblem` of the
    mission in its timed poses (the exact NLP is cached by structure, not by pose, so a
    new pose builds no NLP).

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
              warm: pd.DataFrame, warm_poses: Mapping[str, FramePose] | None = None
              ) -> MissionReplan:
        """The mission re-planned for ``frames`` (constant poses, or timed ones of N+1
        samples) from ``prefix`` (j+1, nx) (the flown states at the mission's samples
        0..j-1 and the state predicted at sample j), warm-started from the active plan's
        table ``warm`` made for ``warm_poses`` (default the nominal ones), which
        `MissionProblem.solve` carries with the frame that moved."""
        started, cpu = time.perf_counter(), time.process_time()
        try:
            plan = self.problem.solve(frames=frames,
                                      prefix=Prefix(np.asarray(prefix, dtype=float).T),
                                      warm=warm, warm_frames=warm_poses or self.mission.poses)
        except (PlanningError, TrajectoryError) as error:
            # a TrajectoryError: the warm table lacks a column (an arm plan without qdd_)
            message = str(error) if isinstance(error, PlanningError) else \
                f"the plan in force cannot warm-start a re-plan: {error}"
            return MissionReplan(None, math.nan, False, message,
                                 time.perf_counter() - started, time.process_time() - cpu)
        from stlmission.compiler.planning.replan import UNSOLVED_STATUS

        # unsolved, the planner verifies the carried old plan only to name what fails:
        # re-simulated open loop from a flown state it can diverge, to a number no re-plan
        # reached
        robustness = math.nan if plan.status == UNSOLVED_STATUS else float(plan.robustness)
        return MissionReplan(plan.trajectory if plan.success else None,
                             robustness, bool(plan.success), str(plan.message),
                             time.perf_counter() - started, time.process_time() - cpu,
                             int(plan.iterations))
