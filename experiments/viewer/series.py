"""Time series on the mission's time line: rotor speeds [Hz], each named predicate's
robustness over time (its margin at every sample), and a flight's monitor signals."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from stlmission.compiler.normalize import normalize
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.compiler.semantics.trajectory import mission_robustness
from stlmission.experiments.viewer.recording import require_rerun, time_column

if TYPE_CHECKING:
    import rerun as rr

    from stlmission.mission import Mission


def log_series(recording: rr.RecordingStream, entity: str, times: np.ndarray,
               values: np.ndarray, name: str) -> None:
    """One scalar per time in ``times`` [s], drawn as a line named ``name``."""
    rr = require_rerun()
    recording.log(entity, rr.SeriesLines(names=[name], widths=[1.5]), static=True)
    recording.send_columns(entity, indexes=[time_column(times)],
                           columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float)))


def predicate_traces(mission: Mission, trajectory: pd.DataFrame,
                     frames: Mapping[str, FramePose] | None = None) -> dict[str, np.ndarray]:
    """Each named definition's exact robustness at every sample k = 0..N of a trajectory
    on the mission's grid, the frames at ``frames`` (default nominal; a timed pose each
    for a flight): positive where the predicate holds, in its unit or scale (m for a
    region, the declared ``scale`` otherwise)."""
    compiled = mission.compiled
    return {definition.name: np.asarray(mission_robustness(
                compiled, trajectory, formula=normalize(definition.formula, compiled.step),
                trace=True, frames=frames), dtype=float)
            for definition in mission.ir.definitions}
