"""The planner's view of a multirotor: point-mass MILP warm start, full-dynamics NLP."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace

import casadi
import numpy as np
import pandas as pd

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.planning import exact_nlp, multirotor_trajectory, transcribe
from stlmission.compiler.planning.choices import Guess
from stlmission.compiler.planning.multirotor_trajectory import (
    hold_inputs,
    joint_torques,
    reads_torques,
)
from stlmission.compiler.planning.options import PlannerOptions
from stlmission.compiler.planning.request import SolveRequest, SolveResult
from stlmission.compiler.semantics.casadi_margins import signal_matrix, state_signals
from stlmission.compiler.vehicles.dynamics import initial_state


class MultirotorModel:
    """A `model.PlanningModel` of a multirotor mission."""

    def __init__(self, mission: CompiledMission, options: PlannerOptions):
        self.mission = mission
        self.options = options
        self.vehicle = mission.vehicle
        self.x0 = initial_state(mission, self.vehicle)

    def guess(self, prefix: np.ndarray | None = None) -> Guess:
        """The point-mass MILP's warm start, from the flown states ``prefix`` (nx, j+1)
        (their positions and velocities fixed) when given."""
        # highspy loads only when a MILP runs: `stlmission plan` imports the rest while a
        # forked process runs it (`experiments.cli.warm_start`)
        from stlmission.compiler.planning.milp import coarse_milp_guess

        flown = None if prefix is None else (prefix[0:3], prefix[6:9])
        guess = coarse_milp_guess(self.mission, self.vehicle, self.x0,
                                  self.options.milp_time_limit, self.options.milp_big_m,
                                  prefix=flown, node_limit=self.options.milp_node_limit)
        if self.vehicle.joints and guess.inputs is None:
            # the point mass plans the base; the arm is held at rest by its torques
            guess = replace(guess, inputs=self.zero_inputs())
        return guess

    def zero_inputs(self) -> np.ndarray:
        """Zero rotor-force rates, and an arm's torques holding it at rest."""
        return hold_inputs(self.vehicle, self.mission.steps)

    def choice_signals(self, states: np.ndarray, inputs: np.ndarray
                       ) -> Mapping[str, casadi.DM]:
        # a multirotor's signals are functions of its states (the inputs are rates), but
        # for an arm's joint torques
        layout = self.vehicle.layout
        matrix = signal_matrix(casadi.DM(states), casadi.DM(
            joint_torques(self.vehicle, states, inputs))) if layout.n_joints \
            else casadi.DM(states)
        return state_signals(matrix, self.mission.rotor_count,
                             self.mission.force_coefficient, layout)

    def solve(self, request: SolveRequest) -> SolveResult:
        # the reused NLP's margins read the states only: joint torques need the full one
        if request.method == "exact" and self.options.reuse_nlp and not reads_torques(
                self.mission):
            return exact_nlp.solve(request)
        return transcribe.solve(request)

    @property
    def verify_substeps(self) -> int:
        return self.options.verify_substeps

    def simulate(self, inputs: np.ndarray, prefix: np.ndarray | None = None,
                 substeps: int | None = None) -> np.ndarray:
        return multirotor_trajectory.simulate(
            self.mission, inputs, substeps or self.options.verify_substeps, prefix)

    def table(self, states: np.ndarray, inputs: np.ndarray) -> pd.DataFrame:
        return multirotor_trajectory.trajectory_table(self.mission, states, inputs)

    def limit_excess(self, states: np.ndarray, inputs: np.ndarray,
                     planned_from: int) -> list[str]:
        from stlmission.compiler.planning.vehicle_limits import limit_excess

        return limit_excess(self.vehicle, states, inputs, self.mission.step,
                            self.options.tilt_limit, planned_from)

    def summary(self, states: np.ndarray, inputs: np.ndarray) -> dict[str, float]:
        # the energy of a multirotor lies in its states (rotor forces and velocities) and
        # an arm's torques
        return multirotor_trajectory.stage_summary(self.mission, states, inputs)
