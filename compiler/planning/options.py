"""Planner options: how a plan is computed (not what it must achieve), with the defaults
measured on the shipped missions (benchmarks/results/, README "Benchmarks").

Set from a mission's plan block (``option nlp_substeps = 3``), the CLI
(``stlmission plan --option nlp_substeps=3``) or a sweep config (``[plan] options``).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any


@dataclass(frozen=True)
class PlannerOptions:
    """Solver settings of the planner; every field has its measured default."""

    nlp_substeps: int = 2  # RK4 steps per sample in the NLP's dynamics
    verify_substeps: int = 4  # RK4 steps per sample when the plan is re-simulated
    max_iter: int = 1000  # IPOPT iterations of the exact method
    smooth_max_iter: int = 250  # IPOPT iterations of the smooth method
    rounds: int = 3  # NLP solves of the exact method at most
    input_regularisation: float = 1e-4  # weight of mean(u^2), u in N/s
    tie_break_weight: float = 0.01  # energy weight used when w = 0
    tilt_limit: float = 1.2  # [rad] bound on |roll| and |pitch|
    compile: bool = True  # the dynamics as generated C (cached); False: CasADi's VM
    threads: int = 2  # threads evaluating the per-sample dynamics
    milp_time_limit: float = 4.0  # [s] the point-mass MILP warm start
    smooth_floor: str = "choices"  # how the smooth method keeps robustness >= kappa
    smooth_components: float = 1.0  # log-sum-exp of a predicate's own components (0: exact)
    smooth_heading_epsilon: float = 1e-2  # [m/s] heading regularisation of the smooth NLP

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    @classmethod
    def kind(cls, name: str) -> type:
        """The type of option ``name``: int, float, bool or str."""
        return {f.name: {"int": int, "float": float, "bool": bool, "str": str}[f.type]
                for f in fields(cls)}[name]

    def with_settings(self, settings: dict[str, Any]) -> PlannerOptions:
        """These options with ``settings`` (name -> value) applied."""
        return replace(self, **settings)
