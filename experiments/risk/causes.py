"""Why a closed-loop re-plan violates the mission for a pose, in this order: the fixed
samples already violate it (`start_violates`: a sound upper bound of the robustness of
every continuation of the prefix is <= 0, `prefix_robustness_bound`), the point-mass
MILP with the prefix fixed proves its best robustness <= 0 (`proven_unsatisfiable`), or
the re-plan fell short although a satisfying trajectory may exist (`fell_short`)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pandas as pd

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.planning.options import PlannerOptions
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.compiler.semantics.trajectory import prefix_robustness_bound

CAUSES: tuple[str, ...] = ("start_violates", "proven_unsatisfiable", "fell_short")
# [s] HiGHS's limit for the diagnosis MILP: the planner's 4 s warm-start limit would let
# the machine's load decide between proven_unsatisfiable and fell_short
DIAGNOSIS_MILP_TIME_LIMIT = 120.0


@dataclass(frozen=True)
class Diagnosis:
    """The cause ("" when the re-plan satisfies the mission), the upper bound of every
    continuation's robustness, and the MILP's margin (NaN when it did not run: no
    violation, or the prefix decided) and whether it is proven optimal."""

    cause: str
    prefix_bound: float
    milp_margin: float = math.nan
    milp_optimal: bool = False


def continuation_bound(mission: CompiledMission, frames: Mapping[str, FramePose],
                       prefix: pd.DataFrame) -> float:
    """A sound upper bound of the robustness of every continuation of ``prefix`` (the
    fixed samples 0..j, a trajectory table) under ``frames``."""
    return float(prefix_robustness_bound(mission, prefix, frames=frames))


def diagnose(mission: CompiledMission, robustness: float, frames: Mapping[str, FramePose],
             prefix: pd.DataFrame, options: PlannerOptions, bound: float | None = None
             ) -> Diagnosis:
    """The diagnosis of a re-plan of exact robustness ``robustness`` against ``frames``
    whose samples 0..j are the rows of ``prefix`` (a trajectory table); ``bound``: its
    `continuation_bound` if already known."""
    if bound is None:
        bound = continuation_bound(mission, frames, prefix)
    if robustness > 0.0:
        return Diagnosis("", bound)
    if bound <= 0.0:
        return Diagnosis("start_violates", bound)
    margin, optimal = milp_margin(mission, frames, prefix, options)
    if optimal and margin <= 0.0:
        return Diagnosis("proven_unsatisfiable", bound, margin, optimal)
    return Diagnosis("fell_short", bound, margin, optimal)


def milp_margin(mission: CompiledMission, frames: Mapping[str, FramePose],
                prefix: pd.DataFrame, options: PlannerOptions) -> tuple[float, bool]:
    """The point-mass MILP's best common margin r with the prefix's positions [m] and
    velocities [m/s] fixed, in the poses ``frames``, and whether r is proven optimal."""
    from stlmission.compiler.planning.milp import coarse_milp_guess
    from stlmission.compiler.vehicles.dynamics import initial_state

    posed = dataclasses.replace(mission, poses={**mission.poses, **frames})
    positions = np.vstack([prefix[f"p_{a}"].to_numpy(float) for a in "xyz"])
    velocities = np.vstack([prefix[f"v_{a}"].to_numpy(float) for a in "xyz"])
    guess = coarse_milp_guess(posed, mission.vehicle, initial_state(mission, mission.vehicle),
                              max(options.milp_time_limit, DIAGNOSIS_MILP_TIME_LIMIT),
                              options.milp_big_m,
                              prefix=(positions, velocities))
    return float(guess.milp_margin), bool(guess.global_optimum)
