"""The handover at the tool's tip (`specs/handover_tool.stl`, issue #18): the plan verifies
at robustness >= kappa with the tool in the handover box, and a CoM plan of the same
regions does not keep the tool's margins."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stlmission.compiler.vehicles.kinematics import frame_position
from stlmission.mission import load_mission


@pytest.mark.slow
def test_the_tool_handover_plans_to_a_verified_trajectory(specs: Path) -> None:
    mission = load_mission(specs / "handover_tool.stl")
    plan = mission.plan()

    assert plan.success
    assert plan.robustness >= plan.kappa - 1e-6
    assert plan.robustness == pytest.approx(mission.robustness(plan.trajectory))
    # the tip, not the centre of mass, ends in the handover box (0.4..1.6 m)^3
    states = plan.trajectory
    tip = frame_position(states[["p_x", "p_y", "p_z"]].to_numpy()[-1],
                         states[["roll", "pitch", "yaw"]].to_numpy()[-1],
                         mission.compiled.vehicle.frames["tool"])
    assert np.all((tip > 0.4 + plan.kappa) & (tip < 1.6 - plan.kappa))


@pytest.mark.slow
def test_the_centre_of_mass_plan_misses_kappa_at_the_tools_tip(specs: Path) -> None:
    plan = load_mission(specs / "handover.stl").plan()
    tool = load_mission(specs / "handover_tool.stl")

    assert plan.robustness >= plan.kappa - 1e-6
    assert tool.robustness(plan.trajectory) < plan.kappa
