"""The re-plan's warm start carried along with the frame that moved
(compiler.planning.carried): hand-computed motions and the property that the regions of
the moved frame see the carried plan as they saw the old one."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlmission.compiler.planning.carried import blend_weights, carried_states, moved_frame
from stlmission.compiler.semantics.geometry import FramePose, rotation_matrix

NX = 18  # 12 + six rotor forces


def _pose(x: float, y: float, yaw_deg: float) -> FramePose:
    return FramePose(np.array([x, y, 0.0]), rotation_matrix(0.0, 0.0, np.radians(yaw_deg)))


def _states(columns: int) -> np.ndarray:
    states = np.zeros((NX, columns))
    states[0] = 1.0 + np.arange(columns)  # moving along +x at z = 1
    states[2] = 1.0
    states[6] = 1.0
    states[12:] = 4.0
    return states


def test_a_quarter_turn_about_the_frame_origin_turns_positions_velocities_and_heading():
    states = _states(3)
    carried = carried_states(states, _pose(0, 0, 0), _pose(0, 0, 90), 0, 0)
    np.testing.assert_allclose(carried[0:3, 0], [0.0, 1.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(carried[0:3, 2], [0.0, 3.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(carried[6:9, 1], [0.0, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(carried[5], np.pi / 2)
    np.testing.assert_array_equal(carried[12:], states[12:])  # rotor forces as they were


def test_a_step_aside_translates_only_after_the_fixed_samples():
    states = _states(5)
    carried = carried_states(states, _pose(0, 0, 0), _pose(0, 0.6, 0), 2, 0)
    np.testing.assert_array_equal(carried[:, :2], states[:, :2])
    np.testing.assert_allclose(carried[1, 2:], 0.6)
    np.testing.assert_allclose(carried[0, 2:], states[0, 2:])


def test_the_blend_starts_at_the_junction_and_ends_on_the_carried_plan():
    states = _states(12)
    junction = states[:, 2] + 0.1
    carried = carried_states(states, _pose(0, 0, 0), _pose(0, 0.6, 0), 2, 4, junction)
    np.testing.assert_allclose(carried[:, 2], junction)
    np.testing.assert_allclose(carried[1, 6:], 0.6)  # 4 samples after the start
    assert 0.1 < carried[1, 4] < 0.6


def test_blend_weights_rise_from_zero_to_one_and_stay():
    weights = blend_weights(8, 4)
    assert weights[0] == 0.0
    np.testing.assert_array_equal(weights[4:], 1.0)
    assert np.all(np.diff(weights) >= 0)
    np.testing.assert_array_equal(blend_weights(3, 0), 1.0)


@settings(max_examples=40, deadline=None)
@given(x0=st.floats(-1, 1), y0=st.floats(-1, 1), yaw0=st.floats(-30, 30),
       x1=st.floats(-1, 1), y1=st.floats(-1, 1), yaw1=st.floats(-30, 30))
def test_carried_positions_are_where_the_old_ones_were_in_the_moved_frame(
        x0, y0, yaw0, x1, y1, yaw1):
    before, after = _pose(x0, y0, yaw0), _pose(x1, y1, yaw1)
    states = _states(6)
    carried = carried_states(states, before, after, 0, 0)
    in_old = before.rotation.T @ (states[0:3] - before.position[:, None])
    in_new = after.rotation.T @ (carried[0:3] - after.position[:, None])
    np.testing.assert_allclose(in_new, in_old, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(carried[6:9], axis=0),
                               np.linalg.norm(states[6:9], axis=0))


def test_moved_frame_names_the_one_frame_that_moved():
    still = _pose(0, 0, 0)
    assert moved_frame({"a": still}, {"a": still}) is None
    old, new = moved_frame({"a": still, "b": still}, {"a": still, "b": _pose(0.3, 0, 5)})
    assert old is still and new.position[0] == pytest.approx(0.3)
    # two frames moving apart: no single rigid motion carries the plan
    assert moved_frame({"a": still, "b": still},
                       {"a": _pose(0.1, 0, 0), "b": _pose(0, 0.1, 0)}) is None
