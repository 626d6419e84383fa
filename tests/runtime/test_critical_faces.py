"""The flight loop's `FacedCriticalSet` gives the monitor's rho_hat_crit, row by row, also
for critical terms on a frame of the vehicle (the tool's tip), at each row's attitude."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from stlmission.mission import load_mission
from stlmission.runtime.critical_faces import FacedCriticalSet
from stlmission.runtime.monitor import CriticalSet
from tests.support.paths import SPECS

TOOL = load_mission(SPECS / "handover_tool.stl").compiled
CRITICAL = CriticalSet.from_mission(TOOL)
FACED = FacedCriticalSet(CRITICAL)
FRAMES = TOOL.frame_poses()

positions = arrays(float, (5, 3), elements=st.floats(-3.0, 3.0))
attitudes = arrays(float, (5, 3), elements=st.floats(-np.pi, np.pi))


@settings(max_examples=40, deadline=None)
@given(positions, attitudes)
def test_rows_at_their_own_attitude_equal_the_monitor_point_by_point(p, euler):
    expected = [CRITICAL.margin(p[k], FRAMES, euler[k]) for k in range(len(p))]
    np.testing.assert_allclose(FACED.margins_along(p, FRAMES, euler), expected, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(positions)
def test_rows_without_an_attitude_take_the_bound_over_every_attitude(p):
    expected = [CRITICAL.margin(row, FRAMES) for row in p]
    np.testing.assert_allclose(FACED.margins_along(p, FRAMES), expected, atol=1e-12)


def test_the_tool_term_moves_the_margin_with_the_yaw():
    # the tip is 0.78 m ahead of the CoM: turning the vehicle changes the tool's margins,
    # so a margin read without the attitude would be wrong here
    p = np.array([[-1.5, 0.0, 1.0], [-1.5, 0.0, 1.0]])
    euler = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, np.pi]])
    facing, away = FACED.margins_along(p, FRAMES, euler)
    assert facing != away
