"""The interface the planner drives a vehicle model through (`planning_model` picks one)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol

import casadi
import numpy as np
import pandas as pd

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.planning.choices import Guess
from stlmission.compiler.planning.options import PlannerOptions
from stlmission.compiler.planning.request import SolveRequest, SolveResult
from stlmission.compiler.semantics.signals import PLANNED_KINDS


class PlanningModel(Protocol):
    """A vehicle's model as the planner uses it: warm start, NLP, re-simulation, table."""

    def guess(self) -> Guess:
        """The warm start of the first solve."""
        ...

    def zero_inputs(self) -> np.ndarray:
        """Inputs (nu, N) of a warm start that has none."""
        ...

    def choice_signals(self, states: np.ndarray, inputs: np.ndarray
                       ) -> Mapping[str, casadi.DM]:
        """The NLP-side signals of a trajectory, on which the discrete choices are read."""
        ...

    def solve(self, request: SolveRequest) -> SolveResult:
        """Build and solve one NLP."""
        ...

    # RK4 substeps per sample of `simulate` by default; 0: the vehicle's discrete model is
    # exact (a re-simulation has no integration error to check)
    verify_substeps: int

    def simulate(self, inputs: np.ndarray, prefix: np.ndarray | None = None,
                 substeps: int | None = None) -> np.ndarray:
        """States (nx, N+1) of ``inputs`` re-simulated from x_0 (or from the last of the
        flown states ``prefix`` (nx, j+1), which are kept): what is verified; at
        ``substeps`` RK4 steps per sample (None: `verify_substeps`)."""
        ...

    def table(self, states: np.ndarray, inputs: np.ndarray) -> pd.DataFrame:
        """The trajectory table (README "Trajectory tables") of states and inputs."""
        ...

    def limit_excess(self, states: np.ndarray, inputs: np.ndarray,
                     planned_from: int) -> list[str]:
        """The vehicle's limits a verified trajectory exceeds from sample ``planned_from``
        on, one phrase each (`vehicle_limits.limit_excess`; none for a vehicle that is its
        own discrete model, whose verified states are the NLP's)."""
        ...

    def summary(self, states: np.ndarray, inputs: np.ndarray) -> dict[str, float]:
        """energy, energy_normalised, peak_rotor_speed [Hz], peak_speed [m/s],
        path_length [m] of a trajectory (NaN where the vehicle has no such quantity)."""
        ...


def planning_model(mission: CompiledMission, options: PlannerOptions,
                   smoothing: float) -> PlanningModel:
    """The vehicle model the planner works with: a multirotor's full dynamics or a
    kinematic vehicle's (``smoothing``: a kinematic smooth warm start's)."""
    if mission.vehicle_kind in PLANNED_KINDS:
        from stlmission.compiler.planning.kinematic_planner import KinematicModel

        return KinematicModel(mission, options, smoothing)
    from stlmission.compiler.planning.multirotor_model import MultirotorModel

    return MultirotorModel(mission, options)
