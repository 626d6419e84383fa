"""Stand-in stages for the report tests (``[sweep] stages = ".../report_standins.py:
MethodStages"``): the stand-ins of ``tests/support/sweep_standins.py`` (PLANNER and
SIMULATOR STAND-IN; risk, records and the executors real), with

* ``method = "smooth"`` making a plan of its own (the path shifted 0.25 m in x, scored by
  the real exact robustness), as the real smooth method does, so that plans differing in
  the method alone differ in their figures and their risk;
* per-predicate margins in the plan's summary (``margin_<name>``, as the real planner
  reports them) for the missions that name predicates, none for the others.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from stlmission.mission import Mission
from tests.support.sweep_standins import StandInStages

__all__ = ["MethodStages"]


class MethodStages(StandInStages):
    """The stand-in planner and simulator; ``method = "smooth"`` shifts the plan."""

    def solve(self, mission: Mission, options: Mapping[str, Any]) -> Any:
        options = dict(options)
        smooth = options.pop("method", "exact") == "smooth"
        plan = super().solve(mission, options)
        if smooth:
            plan.trajectory["p_x"] = plan.trajectory["p_x"] - 0.25
            plan.robustness = float(mission.robustness(plan.trajectory))
        if mission.name == "handover":  # named predicates: their margins
            plan.summary["margin_ho"] = plan.robustness
            plan.summary["margin_vr"] = plan.robustness + 0.1
        return plan
