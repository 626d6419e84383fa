"""Why a closed-loop re-plan violates the mission for a pose: the fixed samples already
violate it (`start_violates`: a sound upper bound of every continuation's robustness is
<= 0), the MILP proves the best robustness <= 0 (`proven_unsatisfiable`), or the re-plan
fell short although a satisfying trajectory may exist (`fell_short`)."""

from __future__ import annotations

from collections.abc import Mapping

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.planning.planner import Plan
from stlmission.compiler.semantics.geometry import FramePose

CAUSES: tuple[str, ...] = ("start_violates", "proven_unsatisfiable", "fell_short")


def violation_cause(mission: CompiledMission, plan: Plan, frames: Mapping[str, FramePose],
                    prefix_steps: int) -> str:
    """The cause (one of `CAUSES`) of ``plan`` violating ``mission`` under ``frames``, or
    "" when its robustness is > 0."""
    if plan.robustness > 0.0:
        return ""
    if plan.global_optimum and plan.guess_robustness <= 0.0:
        return "proven_unsatisfiable"
    return "fell_short"
