"""`Mission`: a checked mission with its normalised formula, ready to evaluate and plan."""

from __future__ import annotations

import hashlib
import tomllib
from collections.abc import Mapping
from functools import cached_property
from pathlib import Path

import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.language.frontend import load_mission_ir
from stlmission.compiler.language.unparse import unparse
from stlmission.compiler.normalize import normalize
from stlmission.compiler.semantics.geometry import FramePose, frame_pose
from stlmission.compiler.semantics.robustness import EXACT, Semantics, evaluate
from stlmission.compiler.semantics.signals import trajectory_signals
from stlmission.compiler.walk import signal_names


class Mission:
    """A mission loaded from a `.stl` file (see `load_mission`)."""

    def __init__(self, mission_ir: ir.Mission):
        self.ir = mission_ir

    # -- what it is ---------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.ir.name

    @property
    def path(self) -> Path:
        return Path(self.ir.source)

    @cached_property
    def formula(self) -> ir.Formula:
        """The spec in negation normal form with intervals in steps."""
        return normalize(self.ir.spec, self.ir.step)

    @cached_property
    def critical(self) -> ir.Formula | None:
        return normalize(self.ir.critical, self.ir.step) if self.ir.critical else None

    @cached_property
    def text(self) -> str:
        """The mission as canonical text (params substituted, `when` blocks chosen)."""
        return unparse(self.ir)

    @cached_property
    def content_hash(self) -> str:
        """sha256 of the canonical text: equal for equal missions, whatever the layout."""
        return hashlib.sha256(self.text.encode()).hexdigest()[:16]

    @property
    def params(self) -> dict[str, float | str]:
        return {p.name: p.value for p in self.ir.params}

    @cached_property
    def vehicle_path(self) -> Path | None:
        if self.ir.vehicle is None:
            return None
        return (self.path.parent / self.ir.vehicle).resolve()

    @cached_property
    def force_coefficient(self) -> float | None:
        """c_f of the vehicle [N/Hz^2], for rotor speeds from rotor forces."""
        if self.vehicle_path is None:
            return None
        with self.vehicle_path.open("rb") as handle:
            document = tomllib.load(handle)
        return float(document["c_f"]) if "c_f" in document else None

    def frame_poses(self, overrides: Mapping[str, FramePose] | None = None
                    ) -> dict[str, FramePose]:
        poses = {frame.name: frame_pose(frame) for frame in self.ir.frames}
        poses.update(overrides or {})
        return poses

    # -- robustness ---------------------------------------------------------------------
    def signals(self, trajectory) -> tuple[dict[str, np.ndarray], bool]:
        """Vehicle signals (width, K, N+1) from a trajectory table or dict of arrays;
        also whether the input was a batch."""
        columns = _columns(trajectory)
        batched = any(np.ndim(v) >= 2 for v in columns.values())
        names = signal_names(self.ir.spec)
        if self.ir.critical is not None:
            names |= signal_names(self.ir.critical)
        values = trajectory_signals(columns, names, self.ir.rotor_count,
                                    self.force_coefficient, self.ir.dimension)
        return values, batched

    def robustness(self, trajectory, *, formula: ir.Formula | None = None, trace: bool = False,
                   frames: Mapping[str, FramePose] | None = None,
                   semantics: Semantics = EXACT) -> float | np.ndarray:
        """Exact robustness of the spec (or ``formula``) on a trajectory.

        ``trajectory``: a pandas DataFrame, a pyarrow Table, or a dict of arrays with the
        trajectory columns (README, "Trajectory tables"); a dict of (K, N+1) arrays is a
        batch and gives an array of K values. ``frames`` overrides frame poses (e.g. a
        batch of operator poses for risk analysis).
        """
        values, batched = self.signals(trajectory)
        batched = batched or any(np.ndim(pose.position) == 2 for pose in (frames or {}).values())
        out = evaluate(
            formula if formula is not None else self.formula,
            values,
            regions=self.ir.regions,
            frames=self.frame_poses(frames),
            trace=trace,
            semantics=semantics,
        )
        if not batched:
            out = out[0]
            return float(out) if not trace else out
        return out

    def plan(self, method: str | None = None, energy_weight: float | None = None,
             kappa: float | None = None, smoothing: float | None = None,
             warm_start=None):
        """Plan a dynamically feasible trajectory (see `compiler.planner`); None takes
        the mission's plan block. Returns a `Plan` (verified robustness, margins,
        energy, the trajectory as a DataFrame, a one-row `summary`). ``warm_start``: a
        `compiler.choices.Guess` computed beforehand (default: computed here)."""
        from stlmission.compiler.planning.planner import plan_mission

        return plan_mission(self, method, energy_weight, kappa, smoothing,
                            warm_start=warm_start)

    def margins(self, trajectory) -> dict[str, float]:
        """Margin of every named predicate where the spec needs it (see `witness`)."""
        from stlmission.compiler.semantics.margins import definition_margins

        values, _ = self.signals(trajectory)
        return definition_margins(
            self.ir, {k: v[:, :1] for k, v in values.items()}, self.frame_poses()
        )


def load_mission(path: str | Path, params: Mapping[str, str | float] | None = None) -> Mission:
    """Load and check a mission file; ``params`` override its params by name."""
    return Mission(load_mission_ir(path, params))


def _columns(trajectory) -> dict[str, np.ndarray]:
    if isinstance(trajectory, Mapping):
        return {str(k): np.asarray(v, dtype=float) for k, v in trajectory.items()}
    if hasattr(trajectory, "to_pandas"):  # pyarrow Table
        trajectory = trajectory.to_pandas()
    if hasattr(trajectory, "columns"):
        from pandas.api.types import is_numeric_dtype

        return {str(c): trajectory[c].to_numpy(dtype=float) for c in trajectory.columns
                if is_numeric_dtype(trajectory[c].dtype)}
    raise TypeError("a trajectory is a DataFrame, a pyarrow Table or a dict of arrays")

