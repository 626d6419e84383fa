"""The reach of an arm frame (`vehicles.arm_reach`): the box and the polytope that the
point-mass MILP bounds an arm frame's offset with contain the frame's forward kinematics
for every joint angle within the URDF's limits and every yaw of a level root, and the
box's faces are the hand-computed extremes of the shipped two-joint arm."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlmission.compiler.vehicles.arm_reach import (
    REACH_MARGIN,
    arm_offsets,
    chain_limits,
    reach_box,
    reach_polytope,
)
from stlmission.compiler.vehicles.articulated import ArticulatedVehicle
from stlmission.compiler.vehicles.files import load_vehicle_file
from tests.support.paths import VEHICLES

ARM = load_vehicle_file(VEHICLES / "tilted_hexarotor_arm.toml")
assert isinstance(ARM, ArticulatedVehicle)
LIMITS = chain_limits(ARM)
POINTS = {point.name: point for point in ARM.arm_frames}
BOXES = {name: reach_box(point, LIMITS) for name, point in POINTS.items()}
POLYTOPES = {name: reach_polytope(point, LIMITS) for name, point in POINTS.items()}

shoulder = st.floats(LIMITS["shoulder"][0], LIMITS["shoulder"][1], allow_nan=False)
elbow = st.floats(LIMITS["elbow"][0], LIMITS["elbow"][1], allow_nan=False)
yaw = st.floats(-math.pi, math.pi, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(sorted(POINTS)), shoulder, elbow, yaw)
def test_the_reach_box_and_polytope_contain_the_forward_kinematics(name: str, q1: float,
                                                                    q2: float, psi: float):
    offset = arm_offsets(POINTS[name], {"shoulder": np.array([q1]), "elbow": np.array([q2])},
                         np.array([0.0, 0.0, psi]))[:, 0]
    lower, upper = BOXES[name]
    assert np.all(offset >= lower) and np.all(offset <= upper)
    normals, bounds = POLYTOPES[name]
    assert np.all(normals @ offset <= bounds)


def test_the_tool_box_is_the_arms_hand_computed_reach():
    # shoulder at (0.15, 0, -0.12) m, upper arm 0.35 m, forearm 0.3 m, pitching down with
    # the angle: o = (0.15 + 0.35 cos q1 + 0.3 cos(q1 + q2), 0, -0.12 - 0.35 sin q1
    # - 0.3 sin(q1 + q2)), q1 in [-0.2, 1.4], q2 in [-1.5, 1.5]
    lower, upper = BOXES["tool"]
    radius = 0.15 + 0.35 + 0.3  # stretched out at q = 0
    bottom = -0.12 - 0.35 * math.sin(1.4) - 0.3  # shoulder down, forearm vertical
    top = -0.12 + 0.35 * math.sin(0.2) + 0.3  # shoulder up, forearm vertical
    np.testing.assert_allclose(upper, [radius, radius, top] + np.full(3, REACH_MARGIN),
                               atol=1e-7)
    np.testing.assert_allclose(lower, [-radius, -radius, bottom] - np.full(3, REACH_MARGIN),
                               atol=1e-7)


def test_the_polytope_cuts_the_corners_the_arm_cannot_reach():
    # the box's corner (stretched out and down at once) is outside the arm's reach
    lower, upper = BOXES["tool"]
    normals, bounds = POLYTOPES["tool"]
    corner = np.array([upper[0], 0.0, lower[2]])
    assert np.any(normals @ corner > bounds)
    # every face is a support plane: some FK sample lies within a few mm of it
    grid = np.linspace(0.0, 1.0, 41)
    q1, q2 = np.meshgrid(*(lo + grid * (hi - lo) for lo, hi in
                           (LIMITS["shoulder"], LIMITS["elbow"])), indexing="ij")
    offsets = arm_offsets(POINTS["tool"], {"shoulder": q1.ravel(), "elbow": q2.ravel()})
    radial = np.vstack([np.hypot(offsets[0], offsets[1]), np.zeros(offsets.shape[1]),
                        offsets[2]])
    for normal, bound in zip(normals, bounds, strict=True):
        # turned by the best yaw: the support is over |horizontal| and z only
        along = np.array([np.hypot(normal[0], normal[1]), 0.0, normal[2]])
        assert bound - np.max(along @ radial) == pytest.approx(REACH_MARGIN, abs=5e-3)
