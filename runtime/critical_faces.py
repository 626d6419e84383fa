"""A `CriticalSet` that computes its faces once per set of frame poses and evaluates many
points at once: a flight asks for rho_hat_crit at up to ~60 points per check (the measured
state, the predicted path, a recovery's samples) and at every recorded sample, against the
same poses, and building the faces is most of the cost.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from stlmission.compiler.semantics.geometry import FramePose
from stlmission.compiler.vehicles.kinematics import rotation_matrices
from stlmission.runtime.monitor import CriticalSet

__all__ = ["FacedCriticalSet"]


class FacedCriticalSet(CriticalSet):
    """`CriticalSet` with `faces` remembered for the last frame poses asked about (the faces
    of equal poses are equal) and `margins_along` as matrix products (the numbers of
    `margin` row by row, to rounding)."""

    def __init__(self, critical: CriticalSet):
        super().__init__(critical.terms)
        self._key: tuple | None = None
        self._faces: list[tuple[np.ndarray, np.ndarray]] = []

    def faces(self, frames: Mapping[str, FramePose]) -> list[tuple[np.ndarray, np.ndarray]]:
        key = tuple((name, np.asarray(pose.position, dtype=float).tobytes(),
                     np.asarray(pose.rotation, dtype=float).tobytes())
                    for name, pose in frames.items())
        if key != self._key:
            self._key, self._faces = key, super().faces(frames)
        return self._faces

    def margins_along(self, positions: np.ndarray, frames: Mapping[str, FramePose],
                      euler: np.ndarray | None = None) -> np.ndarray:
        """rho_hat_crit at each row of ``positions`` (K, 3) [m], at the attitudes ``euler``
        [rad] (one (3,) for every row, or (K, 3) row by row); None: any attitude, as
        `CriticalSet.term_margins`."""
        positions = np.asarray(positions, dtype=float).reshape(-1, 3)
        rotations = None
        if euler is not None and self.has_frame_terms():
            attitudes = np.broadcast_to(np.asarray(euler, dtype=float), positions.shape)
            rotations = rotation_matrices(attitudes)
        out = np.full(len(positions), np.inf)
        for term, (normals, offsets) in zip(self.terms, self.faces(frames), strict=True):
            points = positions
            if term.offset is not None and rotations is not None:
                points = positions + rotations @ np.asarray(term.offset)
            slack = offsets[None, :] - points @ normals.T
            margin = slack.min(axis=1) if term.inside else (-slack).max(axis=1)
            loss = term.unknown_attitude_slack(None if rotations is None else rotations[0])
            out = np.minimum(out, (margin - loss) / term.scale)
        return out
