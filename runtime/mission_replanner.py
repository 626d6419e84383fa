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
from stlmission.compiler.planning.carried import BLEND_S, carried_states, moved_frame
from stlmission.compiler.planning.multirotor_trajectory import table_states, trajectory_table
from stlmission.compiler.planning.prefix import Prefix
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.runtime.config import WorkerConfig

__all__ = ["MissionReplan", "MissionReplanner", "carried_warm", "final_poses"]


@dataclass(frozen=True)
class MissionReplan:
    """One mission re-plan: the whole mission's ``trajectory`` table (samples 0..j the
    prefix; None when it failed), its exact ``robustness`` verified against the poses it
    was planned for, ``success`` (verified >= the mission's kappa), the planner's
    ``message``, the wall-clock ``solve_time`` [s] of the request and its ``cpu_time``
    [s] (this process, every thread)."""

    trajectory: pd.DataFrame | None
    robustness: float
    success: bool
    message: str
    solve_time: float
    cpu_time: float = math.nan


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
        table ``warm`` made for ``warm_poses`` (the poses it ends in; default the
        nominal ones), carried with the frame that moved."""
        from stlmission.compiler.planning.replan import MissionProblem

        started, cpu = time.perf_counter(), time.process_time()
        try:
            mission = self.mission.with_poses(frames)
            start = Prefix(np.asarray(prefix, dtype=float).T)
            carried = carried_warm(mission, warm, warm_poses or self.mission.poses,
                                   final_poses(mission.poses), start)
            plan = MissionProblem(mission, self.problem.options).solve(prefix=start,
                                                                       warm=carried)
        except (PlanningError, KeyError) as error:
            return MissionReplan(None, math.nan, False, str(error),
                                 time.perf_counter() - started, time.process_time() - cpu)
        return MissionReplan(plan.trajectory if plan.success else None,
                             float(plan.robustness), bool(plan.success), str(plan.message),
                             time.perf_counter() - started, time.process_time() - cpu)


def final_poses(poses: Mapping[str, FramePose]) -> dict[str, FramePose]:
    """Each frame's last pose (a timed pose's at sample N; an untimed pose as it is)."""
    return {name: FramePose(np.asarray(pose.position)[-1], np.asarray(pose.rotation)[-1])
            if pose.timed else pose for name, pose in poses.items()}


def carried_warm(mission: CompiledMission, warm: pd.DataFrame,
                 before: Mapping[str, FramePose], after: Mapping[str, FramePose],
                 prefix: Prefix) -> pd.DataFrame:
    """The warm start of a re-plan from ``prefix``: the table ``warm`` carried rigidly from
    the prefix's last sample on with the one frame that moved from ``before`` to ``after``
    (`carried.carried_states`, blended in from the prefix's last state), as it is when no
    frame or more than one moved. `MissionProblem.solve` carries a constant-pose warm
    start itself; a timed pose is carried here, from its final pose."""
    moved = moved_frame(before, after)
    if moved is None:
        return warm
    states, inputs = table_states(mission, warm)
    j = prefix.steps
    states = carried_states(states, *moved, j, round(BLEND_S / mission.step),
                            prefix.states[:, j])
    return trajectory_table(mission, states, inputs)
