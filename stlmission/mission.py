"""`Mission`: the public face of a compiled mission, ready to evaluate and plan."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.language.frontend import compile_file
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.compiler.semantics.robustness import EXACT, Semantics
from stlmission.compiler.semantics.trajectory import (
    check_mission_samples,
    mission_margins,
    mission_robustness,
    mission_signals,
)


class Mission:
    """A mission loaded from a `.stl` file (see `load_mission`); ``compiled`` is what the
    backends take."""

    def __init__(self, compiled: CompiledMission):
        self.compiled = compiled

    # -- what it is ---------------------------------------------------------------------
    @property
    def ir(self) -> ir.Mission:
        """The mission as written (params substituted, `when` blocks chosen)."""
        return self.compiled.source

    @property
    def name(self) -> str:
        return self.compiled.name

    @property
    def path(self) -> Path:
        return self.compiled.path

    @property
    def formula(self) -> ir.Formula:
        """The spec in negation normal form with intervals in steps."""
        return self.compiled.formula

    @property
    def critical(self) -> ir.Formula | None:
        return self.compiled.critical

    @property
    def text(self) -> str:
        """The mission as canonical text (params substituted, `when` blocks chosen)."""
        return self.compiled.text

    @property
    def content_hash(self) -> str:
        """sha256 of the canonical text: equal for equal missions, whatever the layout."""
        return self.compiled.content_hash

    @property
    def params(self) -> dict[str, float | str]:
        return self.compiled.params

    @property
    def vehicle_path(self) -> Path | None:
        return self.compiled.vehicle_path

    def frame_poses(self, overrides: Mapping[str, FramePose] | None = None
                    ) -> dict[str, FramePose]:
        return self.compiled.frame_poses(overrides)

    # -- robustness ---------------------------------------------------------------------
    def signals(self, trajectory) -> tuple[dict[str, np.ndarray], bool]:
        """Vehicle signals (width, K, N+1) from a trajectory table or dict of arrays;
        also whether the input was a batch."""
        return mission_signals(self.compiled, trajectory)

    def robustness(self, trajectory, *, formula: ir.Formula | None = None, trace: bool = False,
                   frames: Mapping[str, FramePose] | None = None,
                   semantics: Semantics = EXACT) -> float | np.ndarray:
        """Exact robustness of the spec (or ``formula``) on a trajectory.

        ``trajectory``: a pandas DataFrame, a pyarrow Table, or a dict of arrays with the
        trajectory columns (README, "Trajectory tables"); a dict of (K, N+1) arrays is a
        batch and gives an array of K values. ``frames`` overrides frame poses (e.g. a
        batch of operator poses for risk analysis). MonitorError for a trajectory that is
        not the samples the formula reads (`check_mission_samples`), KeyError for a frame the
        mission does not have.
        """
        check_mission_samples(self.compiled, trajectory, formula)
        return mission_robustness(self.compiled, trajectory, formula=formula, trace=trace,
                                  frames=frames, semantics=semantics)

    def plan(self, method: str | None = None, energy_weight: float | None = None,
             kappa: float | None = None, smoothing: float | None = None,
             warm_start=None, options=None):
        """Plan a dynamically feasible trajectory (see `compiler.planning.planner`); None
        takes the mission's plan block. Returns a `Plan` (verified robustness, margins,
        energy, the trajectory as a DataFrame, a one-row `summary`). ``warm_start``: a
        `compiler.planning.choices.Guess` computed beforehand (default: computed here).
        ``options``: planner options, a mapping name -> value applied over the plan
        block's (`compiler.planning.options.PlannerOptions`), or complete options."""
        from stlmission.compiler.planning.planner import plan_mission

        return plan_mission(self.compiled, method, energy_weight, kappa, smoothing,
                            warm_start=warm_start, options=options)

    def replan(self, plan, *, frames: Mapping[str, FramePose] | None = None, prefix=None,
               kappa: float | None = None, energy_weight: float | None = None):
        """Re-plan the whole mission warm from ``plan`` (a `Plan` of this mission) for
        ``frames`` (name -> `FramePose` replacing the nominal poses), from ``prefix`` (a
        `Prefix`: samples 0..j already flown; None: from the start), with ``kappa`` and
        ``energy_weight`` (None: the plan block's). Returns a new `Plan` verified against
        ``frames``; ``success`` False (and ``plan`` untouched) when no plan reaches kappa.
        The NLP is built once per mission and options (`compiler.planning.replan`)."""
        from stlmission.compiler.planning.replan import replan

        return replan(plan, self.compiled, frames=frames, prefix=prefix, kappa=kappa,
                      energy_weight=energy_weight)

    def margins(self, trajectory) -> dict[str, float]:
        """Margin of every named predicate where the spec needs it (see `witness`); the
        trajectory is checked as `robustness` checks it."""
        check_mission_samples(self.compiled, trajectory)
        return mission_margins(self.compiled, trajectory)


def load_mission(path: str | Path, params: Mapping[str, str | float] | None = None) -> Mission:
    """Load and check a mission file; ``params`` override its params by name."""
    return Mission(compile_file(path, params))
