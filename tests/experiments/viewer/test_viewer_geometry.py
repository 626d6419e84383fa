"""What the viewer draws besides the recorded samples: a region's style (its colour and
the predicate naming it, shared with the figures) and a polytope region's solid."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlmission.compiler.language.frontend import compile_text
from stlmission.experiments.figures.region_styles import region_styles
from stlmission.experiments.viewer.recording import ViewerError
from stlmission.experiments.viewer.regions import polytope_mesh
from stlmission.mission import Mission
from tests.support.paths import SPECS

MISSION = """mission styles
vehicle "vehicles/tilted_hexarotor.toml"
horizon 2 s
step 0.1 s
region room = box x [-3, 3] y [-3, 3] z [0, 3] m
region desk = box x [0, 1] y [0, 1] z [0, 1] m
region door = box x [2, 3] y [-1, 1] z [0, 2] m
region wall = polytope (1, 0, 0) <= 2.0 m, (-1, 0, 0) <= -1.8 m
near := position in door -> speed <= 0.2 m/s
free := not (position in desk)
home := position in room
spec := always[0 s, 2 s] (home and free and near)
"""


def _mission() -> Mission:
    return Mission(compile_text(MISSION, str(SPECS / "styles.stl")))


def test_a_region_is_named_by_the_predicate_reading_it_and_its_polarity():
    styles = region_styles(_mission())
    assert [s.label for s in styles.values()] == [
        "home: stay in room", "free: stay out of desk",
        # the left side of an implication is negated: `near` asks to be out of the door
        # (or slow)
        "near (a term): stay out of door", "region wall"]
    assert len({s.colour for s in styles.values()}) == 4


def test_the_handover_regions_keep_the_paper_colours():
    from tests.experiments.viewer.flights import handover

    colours = {name: style.colour for name, style in region_styles(handover()).items()}
    assert colours["behind"] == "red" and colours["obstacle"] == "black"
    assert colours["handover"] == "green" and colours["stop"] == "orange"


def test_a_closed_polytope_is_drawn_as_its_hull():
    # the unit cube's six faces
    eye = np.eye(3)
    normals, offsets = np.vstack([eye, -eye]), np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    vertices, triangles = polytope_mesh(normals, offsets, (np.full(3, -5.0), np.full(3, 5.0)))
    assert sorted(map(tuple, np.round(vertices, 9))) == sorted(
        (x, y, z) for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1.0))
    assert triangles.shape == (12, 3)  # two per face


def test_an_open_polytope_is_cut_at_the_given_bounds():
    # a slab 1.8 <= x <= 2 open in y and z: cut at the box [-3, 3]^3
    normals = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    vertices, _ = polytope_mesh(normals, np.array([2.0, -1.8]),
                                (np.full(3, -3.0), np.full(3, 3.0)))
    np.testing.assert_allclose(vertices.min(axis=0), [1.8, -3.0, -3.0], atol=1e-9)
    np.testing.assert_allclose(vertices.max(axis=0), [2.0, 3.0, 3.0], atol=1e-9)


def test_an_empty_polytope_is_an_error():
    normals = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    with pytest.raises(ViewerError, match="no inside to draw"):
        polytope_mesh(normals, np.array([1.0, -2.0]), (np.full(3, -3.0), np.full(3, 3.0)))


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3),
       st.lists(st.floats(0.1, 2.0), min_size=3, max_size=3),
       st.floats(-np.pi, np.pi))
def test_a_turned_box_as_a_polytope_has_its_eight_corners(lo, size, yaw):
    """A box turned by ``yaw`` about z, written as six faces, is drawn with its corners."""
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    lo, hi = np.array(lo), np.array(lo) + np.array(size)
    normals = np.vstack([R[:, i] for i in range(3)] + [-R[:, i] for i in range(3)])
    offsets = np.concatenate([hi, -lo])
    vertices, _ = polytope_mesh(normals, offsets, (np.full(3, -20.0), np.full(3, 20.0)))
    corners = np.array([R @ [x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])
    assert len(vertices) == 8
    for corner in corners:
        assert np.min(np.linalg.norm(vertices - corner, axis=1)) < 1e-6
