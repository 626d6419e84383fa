"""The recording a plan or a flight is written to: the optional Rerun SDK, the file, the
mission's time line and the viewer's layout (blueprint)."""

from __future__ import annotations

import importlib.util
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np

from stlmission.compiler.semantics.signals import TrajectoryError
from stlmission.experiments.output_paths import cannot_write_in, nearest_existing
from stlmission.experiments.viewer import entities

if TYPE_CHECKING:
    import rerun as rr

# the time line every entity is logged on: the mission's time t [s] from its start
TIMELINE = "time"
INSTALL = "pip install 'stlmission[viewer]'"


class ViewerError(TrajectoryError):
    """A recording cannot be written: the extra is missing, or the file or the mission
    cannot be shown (one sentence)."""


def require_rerun() -> ModuleType:
    """The Rerun SDK module; `ViewerError` saying how to install it when it is missing."""
    if importlib.util.find_spec("rerun") is None:
        raise ViewerError(f"the 3-D viewer export needs the Rerun SDK; install it with {INSTALL}")
    import rerun

    return rerun


def check_recording_path(path: Path) -> None:
    """``path`` is a ``.rrd`` file that can be written and the SDK is installed: checked
    before a plan or a flight that may take minutes (`ViewerError` otherwise)."""
    require_rerun()
    if path.suffix != ".rrd":
        raise ViewerError(f"{path}: a Rerun recording is a .rrd file")
    if path.is_dir():
        raise ViewerError(f"{path} is a folder; give a .rrd file")
    existing = nearest_existing(path.parent)
    if not existing.is_dir():
        raise ViewerError(f"{path}: {existing} is not a folder")
    reason = cannot_write_in(existing)
    if reason is not None:
        raise ViewerError(f"{path}: cannot write in {existing}: {reason}")


@dataclass(frozen=True, slots=True)
class SeriesPanel:
    """A time-series panel of the viewer: the entities under ``origin``, titled ``title``,
    the value axis showing ``value_range`` (None: fitted to the values)."""

    origin: str
    title: str
    value_range: tuple[float, float] | None = None


@dataclass(frozen=True, slots=True)
class Layout:
    """The viewer's layout: the 3-D scene seen from ``eye`` looking at ``target`` (world
    coordinates [m]), beside the time-series ``panels`` stacked."""

    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    panels: tuple[SeriesPanel, ...]


def write_recording(path: Path, name: str, layout: Layout,
                    log: Callable[[rr.RecordingStream], None]) -> None:
    """Write the recording ``log`` fills to ``path`` atomically (a temp file beside it,
    then a rename; its folder made): application ``stlmission``, world z up, laid out
    as ``layout`` says."""
    rr = require_rerun()
    import rerun.blueprint as rrb

    scene = rrb.Spatial3DView(origin=entities.WORLD, name=f"{name}: scene",
                              eye_controls=rrb.EyeControls3D(position=layout.eye,
                                                             look_target=layout.target))
    panels = [rrb.TimeSeriesView(origin=panel.origin, name=panel.title,
                                 axis_y=None if panel.value_range is None else
                                 rrb.ScalarAxis(range=panel.value_range))
              for panel in layout.panels]
    blueprint = rrb.Blueprint(rrb.Horizontal(scene, rrb.Vertical(*panels),
                                             column_shares=[3, 2]),
                              collapse_panels=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(handle)
    try:
        recording = rr.RecordingStream("stlmission", recording_id=f"{name}-{path.stem}")
        recording.save(temporary, default_blueprint=blueprint)
        # leaving the context writes the file's footer: it is complete before the rename
        with recording:
            recording.log(entities.WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
            log(recording)
        os.chmod(temporary, 0o666 & ~_umask())  # mkstemp's file is private; a recording is not
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)


def time_column(seconds: np.ndarray) -> rr.TimeColumn:
    """The mission's time line at ``seconds`` [s]."""
    rr = require_rerun()
    return rr.TimeColumn(TIMELINE, duration=np.asarray(seconds, dtype=float))


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
