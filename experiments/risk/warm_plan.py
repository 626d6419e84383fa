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

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.planning.carried import turns_about_z
from stlmission.compiler.planning.multirotor_trajectory import table_states
from stlmission.compiler.planning.options import planner_options
from stlmission.compiler.planning.planner import Plan
from stlmission.compiler.planning.replan import Prefix, mission_problem
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.mission import load_mission

# The floor of the second solve when kappa is out of reach: no floor at all.
RELAXED_KAPPA = -math.inf


@dataclass(frozen=True)
class ReplanRequest:
    """What every worker needs: the mission (file and --set params, loaded once per
    worker), the nominal plan (its trajectory and one-row summary), the sampled frame,
    the observation time [s] (samples t_k < observe_at are fixed to the nominal plan's),
    the floor kappa (None: the plan's) and ``mean``: the sampled poses' mean pose, for
    which each process re-plans once to warm-start from when it tilts the frame against
    the plan's pose (None: warm from the nominal plan; `PoseReplanner.warm`)."""

    mission_path: Path
    params: Mapping[str, str]
    trajectory: pd.DataFrame
    summary: pd.Series
    frame: str
    observe_at: float
    kappa: float | None = None
    mean: FramePose | None = None


def observation_steps(observe_at: float, step: float) -> int:
    """j: the samples 0..j-1 lie before ``observe_at`` [s] and stay as planned, sample j
    (the state at ``observe_at``) is where the re-plan starts; 0 for observe_at = 0."""
    return math.ceil(observe_at / step - 1e-9)


def folder_plan(summary: pd.Series, trajectory: pd.DataFrame) -> Plan:
    """The `Plan` of a plan folder (its one-row summary and trajectory): what a re-plan
    warm-starts from."""
    def value(name: str, default: object) -> object:
        return summary[name] if name in summary.index else default

    prefixed = {key: {str(k)[len(key) + 1:]: v for k, v in summary.items()
                      if str(k).startswith(key + "_")} for key in ("option", "param", "margin")}
    floats = ("build_time", "solve_time", "total_time", "robustness", "optimizer_robustness",
              "smooth_robustness", "kappa", "energy_weight", "smoothing", "energy",
              "energy_normalised", "peak_rotor_speed", "peak_speed", "path_length",
              "guess_time", "guess_robustness")
    return Plan(
        method=str(value("method", "exact")), status=str(value("status", "")),
        success=bool(value("success", True)), message=str(value("message", "")),
        iterations=int(value("iterations", 0)), solves=int(value("solves", 0)),
        guess=str(value("guess", "")), global_optimum=bool(value("global_optimum", False)),
        mission_hash=str(value("mission_hash", "")),
        options=prefixed["option"], params=prefixed["param"], margins=prefixed["margin"],
        trajectory=trajectory, prefix_steps=int(value("prefix_steps", 0)),
        verified_substeps=int(value("verified_substeps", 0)),
        guess_status=str(value("guess_status", "")),
        **{name: float(value(name, math.nan)) for name in floats})


# A pose's re-plan NLP stops at an iteration count, so that what a pose's re-plan finds
# does not depend on how loaded the machine is (a verified re-plan takes 20-100); the
# wall-clock limit only guards against an NLP whose linear solver stalls for minutes.
REPLAN_MAX_ITER = 200
REPLAN_WALL_TIME = 1200.0  # [s]
# [s] HiGHS's limit for the MILP that re-takes the choices: the same reason
REPLAN_MILP_TIME_LIMIT = 30.0


class PoseReplanner:
    """Re-plans the mission of ``request`` for one pose of its frame at a time
    (``mission``: the mission already loaded in this process; None loads it)."""

    def __init__(self, request: ReplanRequest, mission: CompiledMission | None = None) -> None:
        self.request = request
        self.mission = mission if mission is not None else load_mission(
            request.mission_path, dict(request.params)).compiled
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
        self.warm = folder_plan(summary, request.trajectory)
        # a badly conditioned solve would otherwise hold a worker for minutes; the plan's
        # own options come first
        self.problem = mission_problem(self.mission, {
            "max_iter": REPLAN_MAX_ITER, "max_wall_time": REPLAN_WALL_TIME,
            "milp_time_limit": REPLAN_MILP_TIME_LIMIT, **self.options})
        self.fixed = None
        if self.prefix_steps > 0:
            states, inputs = table_states(self.mission, request.trajectory)
            self.fixed = Prefix(states[:, :self.prefix_steps + 1],
                                inputs[:, :self.prefix_steps])
        self.warm = self.mean_warm(request.mean)

    def mean_warm(self, mean: FramePose | None) -> Plan:
        """The plan every pose's re-plan warm-starts from: the nominal plan, or, when the
        ``mean`` pose tilts the frame against the plan's, the re-plan for the mean when it
        verifies at kappa. Poses drawn with the attitude at its mean then differ from it
        by a translation only, which the windowed re-plan takes (docs/planner.md,
        "Re-planning"); from the nominal plan every one tilts and takes the full one."""
        frame = self.request.frame
        nominal = self.mission.poses[frame]
        if mean is None or turns_about_z(nominal, mean):
            return self.warm
        plan = self.problem.solve(frames={frame: mean}, prefix=self.fixed, kappa=self.kappa,
                                  energy_weight=self.energy_weight, warm=self.warm)
        return plan if plan.success else self.warm

    def solve(self, pose: FramePose, bound: float = math.inf) -> Plan:
        """The re-plan for ``pose``, warm from `warm` (never from the previous re-plan:
        the result does not depend on the order): at kappa, else the better of
        that and one with the floor relaxed (warm from the first); verified exactly
        against ``pose``. ``bound``: a sound upper bound of any continuation's
        robustness; below kappa, the solve at kappa is skipped (it cannot succeed)."""
        frames = {self.request.frame: pose}
        plan = None
        if bound >= self.kappa:
            plan = self.problem.solve(frames=frames, prefix=self.fixed, kappa=self.kappa,
                                      energy_weight=self.energy_weight, warm=self.warm)
            if plan.success:
                return plan
        # warm from the attempt at kappa when there was one: planned for this pose, and its
        # built NLP (its choices) is reused
        relaxed = self.problem.solve(frames=frames, prefix=self.fixed, kappa=RELAXED_KAPPA,
                                     energy_weight=self.energy_weight,
                                     warm=self.warm if plan is None else plan)
        best = relaxed if plan is None or relaxed.robustness > plan.robustness else plan
        why = (f"no continuation of the fixed samples reaches kappa (bound {bound:.4f})"
               if plan is None else plan.message)
        rescue = ""
        if best.robustness <= 0.0 < bound < math.inf:
            # the relaxed solve is one round from the warm plan's choices; a positive
            # floor under the bound makes the planner re-take them from the point-mass
            # MILP when they miss it (a worker next to the start: fell_short otherwise)
            floor = 0.5 * min(bound, self.kappa)
            second = self.problem.solve(frames=frames, prefix=self.fixed, kappa=floor,
                                        energy_weight=self.energy_weight, warm=self.warm)
            rescue = f"; at the floor {floor:.4f}: {second.robustness:.4f} ({second.message})"
            best = second if second.robustness > best.robustness else best
        return dataclasses.replace(
            best, success=False,
            message=f"kappa {self.kappa:g} not reached ({why}); best re-plan "
                    f"{best.robustness:.4f}; with the floor relaxed {relaxed.robustness:.4f} "
                    f"({relaxed.message}){rescue}")
