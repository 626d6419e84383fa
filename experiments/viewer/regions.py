"""The mission's regions as solids in their frame (so they move with it): boxes as
Rerun boxes, general polytopes as meshes; each in its figure colour, named by the
predicate reading it (`figures.region_styles`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from matplotlib.colors import to_rgba

from stlmission.compiler import ir
from stlmission.compiler.semantics.geometry import shape_faces
from stlmission.experiments.figures.region_styles import region_styles
from stlmission.experiments.viewer import entities
from stlmission.experiments.viewer.recording import ViewerError, require_rerun

if TYPE_CHECKING:
    import rerun as rr

    from stlmission.mission import Mission

# [m] a polytope open on a side is drawn cut at the mission's boxes (all of them, in their
# own coordinates) grown by this margin; at this distance from the origin without boxes
CUT_MARGIN = 1.0
DRAWN_EXTENT = 50.0
# opacity of a region the vehicle must stay out of (filled, see-through); one it must stay
# in is a wire frame, so the path inside stays visible
AVOID_ALPHA = 0.35


def log_regions(recording: rr.RecordingStream, mission: Mission) -> None:
    """Every region, static in its frame's coordinates (the frame's entity moves it)."""
    rr = require_rerun()
    styles = region_styles(mission)
    cut = drawn_bounds(mission)
    for region in mission.ir.regions:
        style = styles[region.name]
        colour = rgba(style.colour, 1.0 if style.inside else AVOID_ALPHA)
        entity = entities.region(region.name, region.frame)
        if isinstance(region.shape, ir.Box):
            lo, hi = padded(region.shape.lo), padded(region.shape.hi)
            archetype = rr.Boxes3D(centers=[(lo + hi) / 2], half_sizes=[(hi - lo) / 2],
                                   colors=[colour], labels=[style.label],
                                   fill_mode=(rr.components.FillMode.MajorWireframe
                                              if style.inside else
                                              rr.components.FillMode.TransparentFillMajorWireframe),
                                   radii=0.01)
        else:
            vertices, triangles = polytope_mesh(*shape_faces(region.shape), cut)
            archetype = rr.Mesh3D(vertex_positions=vertices, triangle_indices=triangles,
                                  albedo_factor=colour)
        recording.log(entity, archetype, static=True)


def padded(corner: tuple[float, ...]) -> np.ndarray:
    """A box corner in 3-D [m]: a planar mission's boxes lie in z = 0."""
    return np.array([*corner, 0.0][:3], dtype=float)


def rgba(colour: str, alpha: float) -> tuple[int, int, int, int]:
    """A matplotlib colour as Rerun's 8-bit RGBA."""
    r, g, b, _ = to_rgba(colour)
    return (round(255 * r), round(255 * g), round(255 * b), round(255 * alpha))


def drawn_bounds(mission: Mission) -> tuple[np.ndarray, np.ndarray]:
    """The box [lo, hi] [m] an open polytope is cut at (see `CUT_MARGIN`)."""
    boxes = [r.shape for r in mission.ir.regions if isinstance(r.shape, ir.Box)]
    if not boxes:
        return np.full(3, -DRAWN_EXTENT), np.full(3, DRAWN_EXTENT)
    lo = np.min([padded(b.lo) for b in boxes], axis=0) - CUT_MARGIN
    hi = np.max([padded(b.hi) for b in boxes], axis=0) + CUT_MARGIN
    return lo, hi


def polytope_mesh(normals: np.ndarray, offsets: np.ndarray,
                  cut: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) [m] and triangles (F, 3) of {p : normals p <= offsets} within the
    box ``cut`` = (lo, hi): the half-spaces' intersection about their Chebyshev centre,
    then its convex hull. `ViewerError` for a polytope empty inside ``cut``."""
    from scipy.optimize import linprog
    from scipy.spatial import ConvexHull, HalfspaceIntersection

    eye = np.eye(3)
    normals = np.vstack([normals, eye, -eye])
    offsets = np.concatenate([offsets, cut[1], -cut[0]])
    lengths = np.linalg.norm(normals, axis=1)
    # the centre of the largest ball inside: max r s.t. n_i p + r |n_i| <= b_i
    ball = linprog([0.0, 0.0, 0.0, -1.0], A_ub=np.column_stack([normals, lengths]),
                   b_ub=offsets, bounds=[(None, None)] * 3 + [(0.0, None)])
    if ball.status != 0 or ball.x[3] <= 1e-9:
        raise ViewerError("a polytope region has no inside to draw within the mission's "
                          "boxes")
    centre = ball.x[:3]
    corners = HalfspaceIntersection(np.column_stack([normals, -offsets]), centre).intersections
    return corners, ConvexHull(corners).simplices
