"""A `CriticalSet` that computes its faces once per set of frame poses and evaluates many
points at once: a flight asks for rho_hat_crit at up to ~60 points per check (the measured
state, the predicted path, a recovery's samples) and at every recorded sample, against the
same poses, and building the faces is most of the cost.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from stlmission.compiler.semantics.geometry import FramePose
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

    def margins_along(self, positions: np.ndarray, frames: Mapping[str, FramePose]
                      ) -> np.ndarray:
        """rho_hat_crit [m] at each row of ``positions`` (K, 3)."""
        positions = np.asarray(positions, dtype=float).reshape(-1, 3)
        out = np.full(len(positions), np.inf)
        for term, (normals, offsets) in zip(self.terms, self.faces(frames), strict=True):
            slack = offsets[None, :] - positions @ normals.T
            margin = (slack.min(axis=1) if term.inside else (-slack).max(axis=1)) / term.scale
            out = np.minimum(out, margin)
        return out
