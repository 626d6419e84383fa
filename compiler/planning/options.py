"""Planner options: how a plan is computed (not what it must achieve), with the measured
defaults (docs/planner.md explains each).

Set, in increasing precedence, from a mission's plan block (``option nlp_substeps = 3``),
a sweep config (``[plan] options``) or the CLI (``stlmission plan --option nlp_substeps=3``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

Value = bool | int | float | str
SMOOTH_FLOORS = ("choices", "decomposed", "smooth")
MILP_BIG_M = ("loose", "tight")


@dataclass(frozen=True)
class PlannerOptions:
    """Solver settings of the planner; every field has its measured default."""

    nlp_substeps: int = 2  # RK4 steps per sample in the NLP's dynamics
    verify_substeps: int = 4  # RK4 steps per sample when the plan is re-simulated
    # the re-simulation's robustness must agree with one at twice the substeps to this;
    # else the substeps double (up to verify_max_substeps) and the finer one is checked
    verify_tolerance: float = 1e-3  # (0: not checked)
    verify_max_substeps: int = 64
    max_iter: int = 1000  # IPOPT iterations of the exact method (and a kinematic vehicle's)
    smooth_max_iter: int = 250  # IPOPT iterations of the smooth method
    rounds: int = 3  # NLP solves of the exact method at most
    input_regularisation: float = 1e-4  # weight of mean(u^2), u in N/s
    # weight of mean(omega_z^2), the body's yaw rate in rad/s: for a mission that leaves
    # the heading free, whose plans otherwise turn at random (docs/planner.md)
    yaw_rate_regularisation: float = 0.0
    tie_break_weight: float = 0.01  # energy weight used when w = 0 (multirotor)
    kinematic_tie_break_weight: float = 1e-3  # energy weight used when w = 0 (kinematic)
    tilt_limit: float = 1.2  # [rad] bound on |roll| and |pitch|
    # [rad/s^2] bound on an arm's commanded joint accelerations (a servo's acceleration
    # profile; the URDF's efforts bound the torques besides): unbounded, IPOPT wanders
    # on the arm mission (docs/vehicles.md)
    joint_acceleration_limit: float = 200.0
    compile: bool = True  # the dynamics as generated C (cached); False: CasADi's VM
    threads: int = 2  # threads evaluating the per-sample dynamics (1: serial)
    milp_time_limit: float = 4.0  # [s] the point-mass MILP warm start
    milp_big_m: str = "loose"  # the point-mass MILP's big-M constants: loose or tight
    # branch-and-bound nodes per HiGHS solve (0: none): unlike the time limits, a limit
    # that stops a MILP at the same point however loaded the machine is
    milp_node_limit: int = 0
    exact_milp_time_limit: float = 30.0  # [s] the MILP on a linear vehicle's exact model
    smooth_floor: str = "choices"  # how the smooth method keeps robustness >= kappa
    smooth_components: float = 1.0  # log-sum-exp of a predicate's own components (0: exact)
    smooth_heading_epsilon: float = 1e-2  # [m/s] heading regularisation of the smooth NLP
    # exact method: solve on the process's built parametric NLP (re-plans always do); off for
    # plans from scratch: the literal handover mission verified 0.40 rebuilt, failed reused
    reuse_nlp: bool = False
    max_wall_time: float = 0.0  # [s] IPOPT's wall-clock limit per NLP solve (0: none)
    tol: float = 1e-8  # IPOPT's convergence tolerance of the exact method's NLP
    # `tol` of a re-plan's NLP: its verification decides, not the optimum's last digits
    replan_tol: float = 1e-5
    # [s] a re-plan after a frame's yaw + translation first solves only this window after
    # the prefix, the carried plan held after it (0: always the whole horizon)
    replan_window: float = 3.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = _coerce(f.name, getattr(self, f.name))
            _check(f.name, value)
            object.__setattr__(self, f.name, value)  # an int where a float is asked
        if self.verify_max_substeps < 2 * self.verify_substeps:
            # no doubling would run: the re-simulation's integration would go unchecked
            raise ValueError(
                f"planner option 'verify_max_substeps' must be at least twice "
                f"verify_substeps ({self.verify_substeps}), so that the verification can "
                f"check its integration at twice the substeps; got {self.verify_max_substeps}")

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    @classmethod
    def kind(cls, name: str) -> type:
        """The type of option ``name``: int, float, bool or str."""
        _known(name)
        return _KINDS[name]

    def with_settings(self, settings: Mapping[str, Any] | Iterable[tuple[str, Any]]
                      ) -> PlannerOptions:
        """These options with ``settings`` (name -> value, or (name, value) pairs) applied;
        ValueError (one sentence) for an unknown name or a bad value."""
        items = settings.items() if isinstance(settings, Mapping) else settings
        changed = dict(items)
        for name in changed:
            _known(name)
        return replace(self, **changed)

    def with_text(self, name: str, text: str) -> PlannerOptions:
        """These options with ``name`` set from its text (the CLI's ``NAME=VALUE``)."""
        kind = self.kind(name)
        text = text.strip()
        try:
            if kind is bool:
                if text.lower() not in ("true", "false"):
                    raise ValueError
                value: Value = text.lower() == "true"
            else:
                value = kind(text)
        except ValueError:
            raise ValueError(f"planner option '{name}' takes {_ALLOWED[name]}, "
                             f"got '{text}'") from None
        return self.with_settings({name: value})

    def changed(self) -> dict[str, Value]:
        """The options that differ from the defaults, name -> value."""
        defaults = asdict(PlannerOptions())
        return {k: v for k, v in asdict(self).items() if v != defaults[k]}


def planner_options(plan_block: Iterable[tuple[str, Value]] = (),
                    options: PlannerOptions | Mapping[str, Any] | None = None
                    ) -> PlannerOptions:
    """The options of one plan: the defaults, then the mission's plan block, then
    ``options`` (a caller's mapping, applied over the plan block, or complete options)."""
    if isinstance(options, PlannerOptions):
        return options
    return PlannerOptions().with_settings(tuple(plan_block)).with_settings(options or {})


_KINDS: dict[str, type] = {f.name: {"int": int, "float": float, "bool": bool, "str": str}[
    str(f.type)] for f in fields(PlannerOptions)}
_POSITIVE_INT = ("nlp_substeps", "verify_substeps", "verify_max_substeps", "max_iter",
                 "smooth_max_iter", "rounds", "threads")
_NONNEGATIVE_INT = ("milp_node_limit",)
_POSITIVE = ("milp_time_limit", "exact_milp_time_limit", "smooth_heading_epsilon",
             "tol", "replan_tol", "joint_acceleration_limit")
_CHOICES = {"smooth_floor": SMOOTH_FLOORS, "milp_big_m": MILP_BIG_M}


def _allowed(name: str) -> str:
    if name in _CHOICES:
        return "one of " + ", ".join(_CHOICES[name])
    if name in _POSITIVE_INT:
        return "an integer >= 1"
    if name in _NONNEGATIVE_INT:
        return "an integer >= 0"
    if name in _POSITIVE:
        return "a number > 0"
    if name == "tilt_limit":
        return "an angle in (0, pi/2) rad"
    if _KINDS[name] is bool:
        return "true or false"
    return "a number >= 0"


_ALLOWED = {name: _allowed(name) for name in _KINDS}


def _known(name: str) -> None:
    if name not in _KINDS:
        raise ValueError(f"unknown planner option '{name}': use one of "
                         + ", ".join(_KINDS))


def _coerce(name: str, value: Any) -> Value:
    """``value`` as option ``name``'s type (an int is a float where a float is asked)."""
    kind = _KINDS[name]
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def _check(name: str, value: Any) -> None:
    kind = _KINDS[name]
    ok = isinstance(value, kind) and not (kind is not bool and isinstance(value, bool))
    if ok and kind is float:
        ok = math.isfinite(value) and (value > 0 if name in _POSITIVE else value >= 0)
        if name == "tilt_limit":
            ok = 0 < value < math.pi / 2
    elif ok and kind is int:
        ok = value >= (0 if name in _NONNEGATIVE_INT else 1)
    elif ok and kind is str:
        ok = value in _CHOICES[name]
    if not ok:
        raise ValueError(f"planner option '{name}' takes {_ALLOWED[name]}, got {value!r}")
