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
from stlmission.compiler.planning.choices import Guess
from stlmission.compiler.planning.options import planner_options
from stlmission.compiler.planning.planner import Plan, plan_mission
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.compiler.semantics.signals import rotor_columns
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


# The state of a multirotor trajectory table, in the planner's order (then xi_1..xi_n).
MULTIROTOR_STATE = ("p_x", "p_y", "p_z", "roll", "pitch", "yaw", "v_x", "v_y", "v_z",
                    "omega_x", "omega_y", "omega_z")


def nominal_guess(mission: CompiledMission, trajectory: pd.DataFrame) -> Guess:
    """The nominal plan's states (nx, N+1) and inputs (nu, N) as a planner warm start."""
    vehicle = mission.vehicle
    if hasattr(vehicle, "state_columns"):  # a kinematic vehicle
        state, inputs = list(vehicle.state_columns), list(vehicle.input_columns)
    else:
        state = [*MULTIROTOR_STATE, *rotor_columns("xi", vehicle.n_rotors)]
        inputs = list(rotor_columns("u", vehicle.n_rotors))
    states = trajectory[state].to_numpy(float).T
    controls = trajectory[inputs].to_numpy(float).T[:, :-1]
    return Guess(states, "the nominal plan", inputs=controls)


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
        self.guess = nominal_guess(self.mission, request.trajectory)
        if self.prefix_steps > 0:
            raise NotImplementedError("a later observation needs compiler.planning.replan")

    def solve(self, pose: FramePose) -> Plan:
        """The re-plan for ``pose``: at kappa, else the better of that and one with the
        floor relaxed; its robustness verified exactly against ``pose``."""
        mission = dataclasses.replace(
            self.mission, poses={**self.mission.poses, self.request.frame: pose})
        plan = plan_mission(mission, "exact", self.energy_weight, self.kappa,
                            warm_start=self.guess, options=self.options or None)
        if plan.success:
            return plan
        relaxed = plan_mission(mission, "exact", self.energy_weight, RELAXED_KAPPA,
                               warm_start=self.guess, options=self.options or None)
        best = relaxed if relaxed.robustness > plan.robustness else plan
        return dataclasses.replace(
            best, success=False,
            message=f"kappa {self.kappa:g} not reached ({plan.message}); best re-plan "
                    f"{best.robustness:.4f} with the floor relaxed ({relaxed.message})")
