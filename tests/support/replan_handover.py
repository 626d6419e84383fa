"""The handover and its plan from scratch, shared by the re-planning tests, and the flown
prefix of that plan. A test module takes the fixtures by assigning them
(``mission = replan_handover.mission``): nothing reaches tests that do not ask. Another
mission's pair comes from `mission_and_plan`."""

from __future__ import annotations

import pytest

from stlmission import Prefix
from stlmission.compiler.planning.multirotor_trajectory import table_states
from stlmission.compiler.planning.planner import Plan
from stlmission.mission import Mission, load_mission

HANDOVER = "specs/handover.stl"


def mission_and_plan(path: str):
    """Module-scoped fixtures (mission, plan): the mission at ``path`` and its plan from
    scratch, made once per test module that assigns them."""

    @pytest.fixture(scope="module")
    def mission() -> Mission:
        return load_mission(path)

    @pytest.fixture(scope="module")
    def plan(mission: Mission) -> Plan:
        return mission.plan()

    return mission, plan


mission, plan = mission_and_plan(HANDOVER)


def flown_prefix(mission: Mission, plan: Plan, steps: int) -> Prefix:
    """Samples 0..steps of ``plan`` (and its inputs 0..steps-1), as if flown."""
    states, inputs = table_states(mission.compiled, plan.trajectory)
    return Prefix(states[:, : steps + 1], inputs[:, :steps])
