"""Timed frame poses: regions that follow their frame sample by sample."""

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from stlmission.compiler import ir
from stlmission.compiler.language.frontend import compile_file
from stlmission.compiler.semantics.geometry import FramePose, region_faces, rotation_matrix
from stlmission.compiler.semantics.margins import witness_masks
from stlmission.compiler.semantics.robustness import MonitorError, evaluate, robustness
from stlmission.compiler.semantics.trajectory import mission_margins, mission_robustness

BOX = ir.Region("box", ir.Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0)), frame="f")
WEDGE = ir.Region("wedge", ir.Polytope(((1.0, 1.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
                                       (1.0, 0.5, 1.0)), frame="f")
REGIONS = {"box": BOX, "wedge": WEDGE}
POSITION = ir.SignalRef("position")
IN_BOX = ir.InRegion(POSITION, "box")
STILL = FramePose(np.zeros(3), np.eye(3))
SHIFTED = FramePose(np.array([2.0, 0.0, 0.0]), np.eye(3))
TURNED = FramePose(np.array([2.0, 0.0, 0.0]), rotation_matrix(0.0, 0.0, np.pi / 2))
CENTRE = np.tile([0.5, 0.5, 0.5], (6, 1))  # (N+1, 3): the point stays at the box centre


def rho(formula, frames, points=CENTRE, trace=False):
    """Robustness of one trajectory of points (N+1, 3) [m]: a float, or (N+1,)."""
    out = robustness(formula, {"position": points[None]}, regions=REGIONS, frames=frames,
                     trace=trace)
    return out[0] if np.ndim(out) and out.shape[0] == 1 else out


# -- hand-computed ------------------------------------------------------------------------
def test_a_box_that_moves_at_sample_3_leaves_the_point_outside():
    # the box spans x in [0, 1] until k = 3, then x in [2, 3]: the centre (0.5, 0.5, 0.5)
    # is 0.5 inside before and 1.5 outside after (|0.5 - 2.5| - 0.5)
    moved = FramePose.moved_at(3, STILL, SHIFTED, 6)
    np.testing.assert_allclose(rho(IN_BOX, {"f": moved}, trace=True),
                               [0.5, 0.5, 0.5, -1.5, -1.5, -1.5])
    assert rho(ir.Always(ir.StepInterval(0, 5), IN_BOX), {"f": moved}) == pytest.approx(-1.5)
    assert rho(ir.Eventually(ir.StepInterval(0, 5), IN_BOX), {"f": moved}) \
        == pytest.approx(0.5)


def test_a_turned_pose_after_the_move():
    # frame at (2, 0, 0) turned 90 deg about z: q = R^T (p - o) = (0.5, 1.5, 0.5), so the
    # y face binds: 0.5 - |1.5 - 0.5| = -0.5
    moved = FramePose.moved_at(3, STILL, TURNED, 6)
    np.testing.assert_allclose(rho(IN_BOX, {"f": moved}, trace=True),
                               [0.5, 0.5, 0.5, -0.5, -0.5, -0.5])


def test_a_padded_horizon_holds_the_last_pose():
    # samples 6..8 do not exist: the point and the pose of sample 5 are held
    moved = FramePose.moved_at(3, STILL, SHIFTED, 6)
    late = ir.Eventually(ir.StepInterval(6, 8), IN_BOX)
    assert rho(late, {"f": moved}) == pytest.approx(-1.5)
    back = FramePose.moved_at(3, SHIFTED, STILL, 6)
    assert rho(late, {"f": back}) == pytest.approx(0.5)


def test_a_batch_of_timed_tracks():
    tracks = FramePose.moved_at(3, FramePose(np.zeros((2, 3)), np.stack([np.eye(3)] * 2)),
                                FramePose(np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]]),
                                          np.stack([np.eye(3)] * 2)), 6)
    assert tracks.batch == 2 and tracks.length == 6
    values = rho(ir.Always(ir.StepInterval(0, 5), IN_BOX), {"f": tracks})
    np.testing.assert_allclose(values, [0.5, -1.5])


def test_region_faces_follow_a_timed_pose():
    normals, offsets = region_faces(BOX, {"f": FramePose.moved_at(3, STILL, SHIFTED, 6)})
    assert normals.shape == (6, 6, 3) and offsets.shape == (6, 6)
    np.testing.assert_allclose(offsets[:, 0], [1, 1, 1, 3, 3, 3])  # x <= 1, then x <= 3


def test_a_pose_table_on_the_grid_equals_the_move():
    times = np.arange(6) * 0.5
    table = pd.DataFrame({"t": [0.0, 1.5], "x": [0.0, 2.0], "y": [0.0, 0.0],
                          "z": [0.0, 0.0], "roll": [0.0, 0.0], "pitch": [0.0, 0.0],
                          "yaw": [0.0, np.pi / 2]})
    pose = FramePose.over_time(table, times)
    expected = FramePose.moved_at(3, STILL, TURNED, 6)
    np.testing.assert_allclose(pose.position, expected.position, atol=1e-12)
    np.testing.assert_allclose(pose.rotation, expected.rotation, atol=1e-12)


def test_a_pose_table_starting_after_the_mission_is_an_error():
    table = {"t": [1.0], "x": [0.0], "y": [0.0], "z": [0.0], "roll": [0.0], "pitch": [0.0],
             "yaw": [0.0]}
    with pytest.raises(MonitorError, match="starts at t = 1 s, after the mission's first"):
        FramePose.over_time(table, np.arange(4) * 0.5)


def test_a_timed_pose_of_another_length_is_an_error():
    short = FramePose.moved_at(3, STILL, SHIFTED, 5)
    message = "frame 'f' has a timed pose of 5 samples; the trajectory has 6"
    with pytest.raises(MonitorError, match=message):
        rho(IN_BOX, {"f": short})
    signals = {"position": CENTRE.T[:, None, :]}
    with pytest.raises(MonitorError, match=message):
        witness_masks(IN_BOX, signals, REGIONS, {"f": short})


def test_witness_masks_follow_the_moved_box():
    # eventually picks the best time: inside before the move (k = 0), not after it
    moved = FramePose.moved_at(3, STILL, SHIFTED, 6)
    later = FramePose.moved_at(3, SHIFTED, STILL, 6)
    f = ir.Eventually(ir.StepInterval(0, 5), IN_BOX)
    signals = {"position": CENTRE.T[:, None, :]}
    assert np.flatnonzero(witness_masks(f, signals, REGIONS, {"f": moved})[IN_BOX])[0] < 3
    assert np.flatnonzero(witness_masks(f, signals, REGIONS, {"f": later})[IN_BOX])[0] >= 3


# -- properties: a timed pose equal to a constant one changes nothing ----------------------
FORMULA = ir.And((
    ir.Eventually(ir.StepInterval(0, 3), IN_BOX),
    ir.Or((ir.InRegion(POSITION, "wedge"),
           ir.Always(ir.StepInterval(1, 4), ir.Not(IN_BOX)))),
))
angles = arrays(float, 3, elements=st.floats(-3.0, 3.0))
origins = arrays(float, 3, elements=st.floats(-1.0, 1.0))


def constant_track(pose: FramePose, length: int) -> FramePose:
    """``pose`` repeated at each of ``length`` samples (one pose or a batch)."""
    axis = np.ndim(pose.position) - 1
    return FramePose(np.repeat(np.expand_dims(pose.position, axis), length, axis=axis),
                     np.repeat(np.expand_dims(pose.rotation, axis), length, axis=axis), timed=True)


@settings(max_examples=40, deadline=None)
@given(origin=origins, rpy=angles, length=st.integers(1, 8), seed=st.integers(0, 2**16))
def test_a_constant_timed_pose_equals_the_pose(origin, rpy, length, seed):
    pose = FramePose(origin, rotation_matrix(*rpy))
    points = np.random.default_rng(seed).uniform(-1.5, 1.5, (length, 3))
    for formula in (FORMULA, IN_BOX):
        expected = rho(formula, {"f": pose}, points, trace=True)
        np.testing.assert_allclose(
            rho(formula, {"f": constant_track(pose, length)}, points, trace=True),
            expected, atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(k=st.integers(1, 4), length=st.integers(1, 7), seed=st.integers(0, 2**16),
       batched_trajectories=st.booleans())
def test_constant_timed_tracks_equal_the_batch_of_poses(k, length, seed,
                                                        batched_trajectories):
    rng = np.random.default_rng(seed)
    poses = FramePose(rng.uniform(-1, 1, (k, 3)),
                      np.stack([rotation_matrix(*rng.uniform(-3, 3, 3)) for _ in range(k)]))
    shape = (3, k if batched_trajectories else 1, length)
    signals = {"position": rng.uniform(-1.5, 1.5, shape)}
    expected = evaluate(FORMULA, signals, regions=REGIONS, frames={"f": poses}, trace=True)
    timed = evaluate(FORMULA, signals, regions=REGIONS,
                     frames={"f": constant_track(poses, length)}, trace=True, chunk=2)
    assert timed.shape == (k, length)
    np.testing.assert_allclose(timed, expected, atol=1e-12)


# -- the handover mission ------------------------------------------------------------------
@pytest.fixture(scope="module")
def handover():
    mission = compile_file("specs/handover.stl")
    table = pd.read_csv("specs/examples/handover_trajectory.csv")
    return mission, table


def test_mission_robustness_and_margins_take_a_timed_pose(handover):
    mission, table = handover
    nominal = mission.poses["operator"]
    length = len(table)
    same = {"operator": constant_track(nominal, length)}
    assert mission_robustness(mission, table, frames=same) \
        == pytest.approx(mission_robustness(mission, table), abs=1e-12)
    assert mission_margins(mission, table, frames=same) \
        == pytest.approx(mission_margins(mission, table), abs=1e-12)


def test_a_worker_moved_from_the_first_sample_is_the_moved_pose(handover):
    mission, table = handover
    nominal = mission.poses["operator"]
    aside = FramePose(nominal.position + np.array([0.0, 0.3, 0.0]), nominal.rotation)
    at_start = {"operator": FramePose.moved_at(0, nominal, aside, len(table))}
    assert mission_robustness(mission, table, frames=at_start) \
        == pytest.approx(mission_robustness(mission, table, frames={"operator": aside}))
    assert mission_margins(mission, table, frames=at_start) \
        == pytest.approx(mission_margins(mission, table, frames={"operator": aside}))


def test_mission_margins_reject_a_timed_pose_of_another_length(handover):
    mission, table = handover
    short = FramePose.moved_at(2, mission.poses["operator"], mission.poses["operator"], 3)
    with pytest.raises(MonitorError, match=f"a timed pose of 3 samples; the trajectory has "
                                           f"{len(table)}"):
        mission_margins(mission, table, frames={"operator": short})


def test_a_batch_of_timed_tracks_on_the_handover_is_track_by_track(handover):
    mission, table = handover
    nominal = mission.poses["operator"]
    aside = FramePose(nominal.position + np.array([0.0, 0.6, 0.0]),
                      rotation_matrix(0.0, 0.0, np.radians(20.0)) @ nominal.rotation)
    length = len(table)
    stays = FramePose.moved_at(length, nominal, aside, length)
    steps_aside = FramePose.moved_at(20, nominal, aside, length)
    tracks = FramePose(np.stack([stays.position, steps_aside.position]),
                       np.stack([stays.rotation, steps_aside.rotation]), timed=True)
    expected = [mission_robustness(mission, table, frames={"operator": track})
                for track in (stays, steps_aside)]
    batch = mission_robustness(mission, table, frames={"operator": tracks})
    np.testing.assert_allclose(batch, expected, atol=1e-12)
    assert expected[0] == pytest.approx(mission_robustness(mission, table))
