"""Paths in the scene as line strips: the planned, nominal and flown ones for the whole
recording, a recovery or a mission re-plan from the time it was made."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from matplotlib.colors import to_rgba

from stlmission.experiments.figures.flight import KIND_COLOURS
from stlmission.experiments.viewer import entities
from stlmission.experiments.viewer.recording import TIMELINE, require_rerun

if TYPE_CHECKING:
    import rerun as rr

# the figures' colours (figures/flight.py): planned purple, nominal gray, flown black,
# recoveries magenta, mission re-plans navy, a moved frame's track purple, the path of a
# frame a region predicate reads (a tool) brown
PATH_COLOURS = {"planned": "tab:purple", "nominal": "gray", "flown": "black",
                "recovery": KIND_COLOURS["recovery"], "replan": KIND_COLOURS["mission"],
                "worker": "purple", "frame": "tab:brown"}


def log_path(recording: rr.RecordingStream, name: str, positions: np.ndarray,
             kind: str, at: float | None = None) -> None:
    """The path through ``positions`` (T, 3) [m] as entity ``paths/<name>`` in the
    colour of ``kind``: static, or shown from time ``at`` [s] on."""
    rr = require_rerun()
    r, g, b, _ = to_rgba(PATH_COLOURS[kind])
    strip = rr.LineStrips3D([np.asarray(positions, dtype=float)], radii=0.012,
                            colors=[(round(255 * r), round(255 * g), round(255 * b))],
                            labels=[name], show_labels=False)
    if at is None:
        recording.log(entities.path(name), strip, static=True)
        return
    recording.set_time(TIMELINE, duration=float(at))
    recording.log(entities.path(name), strip)
