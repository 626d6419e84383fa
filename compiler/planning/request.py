"""One NLP solve: what is asked (`SolveRequest`) and what came back (`SolveResult`)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.planning.choices import AtomChoice
from stlmission.compiler.planning.options import PlannerOptions
from stlmission.compiler.planning.prefix import Prefix


@dataclass(frozen=True, eq=False)
class SolveRequest:
    """One NLP of a plan: the method ("exact" or "smooth"), the energy weight w, the floor
    on the optimiser's robustness (``kappa``; -inf for none), the smooth method's
    smoothing parameter, the warm start (states (nx, N+1), inputs (nu, N) or None for
    zero), the discrete choices (`choices.atom_choices`), the planner options and the
    fixed prefix."""

    mission: CompiledMission
    method: str
    energy_weight: float
    kappa: float
    smoothing: float
    states: np.ndarray
    inputs: np.ndarray | None = None
    choices: tuple[AtomChoice, ...] = ()
    options: PlannerOptions = field(default_factory=PlannerOptions)
    prefix: Prefix | None = None  # samples 0..j fixed (None: only x_0, the mission's start)
    # samples held_from..N and inputs held_from..N-1 held at the warm start's (a windowed
    # re-plan's carried tail); None: all free after the prefix
    held_from: int | None = None

    def warm(self, states: np.ndarray, inputs: np.ndarray | None,
             choices: tuple[AtomChoice, ...], kappa: float) -> SolveRequest:
        """The same request from another warm start, choices and floor."""
        return replace(self, states=states, inputs=inputs, choices=tuple(choices),
                       kappa=kappa)


@dataclass
class SolveResult:
    """Raw NLP outcome: states (nx, N+1), inputs (nu, N), IPOPT status, timings [s]."""

    states: np.ndarray
    inputs: np.ndarray
    status: str
    success: bool
    iterations: int
    build_time: float
    solve_time: float
    objective_robustness: float
