"""The already-flown start of a re-plan: samples 0..j of the mission's grid, fixed."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stlmission.compiler.language.errors import PlanningError


@dataclass(frozen=True)
class Prefix:
    """Samples 0..j of the mission's grid that are fixed (already flown): ``states``
    (nx, j+1), column j being the state the re-plan starts from (e.g. predicted at
    t + t_c); ``inputs`` (nu, j) or None (then the NLP holds them at zero). j = 0 with
    states = the start state is a plain re-plan from the start."""

    states: np.ndarray
    inputs: np.ndarray | None = None

    def __post_init__(self) -> None:
        states = np.array(self.states, dtype=float)
        if states.ndim == 1:
            states = states[:, None]
        if states.ndim != 2 or states.shape[1] < 1:
            raise PlanningError(f"a prefix's states must be an (nx, j+1) array, got shape "
                                f"{np.shape(self.states)}")
        if not np.isfinite(states).all():
            raise PlanningError("a prefix's states must be finite numbers")
        object.__setattr__(self, "states", states)
        if self.inputs is not None:
            inputs = np.array(self.inputs, dtype=float)
            if inputs.ndim != 2 or inputs.shape[1] != states.shape[1] - 1:
                raise PlanningError(f"a prefix's inputs must be an (nu, {states.shape[1] - 1}) "
                                    f"array for its {states.shape[1]} states, got shape "
                                    f"{np.shape(self.inputs)}")
            if not np.isfinite(inputs).all():
                raise PlanningError("a prefix's inputs must be finite numbers")
            object.__setattr__(self, "inputs", inputs)

    @property
    def steps(self) -> int:
        """j: the number of fixed steps (the re-plan starts at sample j)."""
        return self.states.shape[1] - 1

    def check(self, nx: int, nu: int, steps: int) -> None:
        """PlanningError (one sentence) unless this prefix fits a mission of ``steps``
        samples after the first, states of ``nx`` and inputs of ``nu`` rows."""
        if self.states.shape[0] != nx:
            raise PlanningError(f"a prefix's states must have {nx} rows (the vehicle's "
                                f"state), got {self.states.shape[0]}")
        if self.inputs is not None and self.inputs.shape[0] != nu:
            raise PlanningError(f"a prefix's inputs must have {nu} rows (the vehicle's "
                                f"inputs), got {self.inputs.shape[0]}")
        if self.steps >= steps:
            raise PlanningError(f"a prefix of {self.steps} steps leaves nothing to plan of "
                                f"the mission's {steps} steps")

    def input_matrix(self, nu: int) -> np.ndarray:
        """The prefix's inputs (nu, j), zero where none were given."""
        return np.zeros((nu, self.steps)) if self.inputs is None else self.inputs
