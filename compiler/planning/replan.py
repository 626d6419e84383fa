"""The whole mission re-planned for new frame poses, a new start or an already-flown
prefix: the exact method's NLP built once per mission structure, vehicle and options and
solved again and again, warm (docs/planner.md, "Re-planning")."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import Any

import numpy as np
import pandas as pd

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.language.errors import PlanningError
from stlmission.compiler.planning.carried import (
    BLEND_S,
    carried_states,
    final_poses,
    moved_frame,
    turns_about_z,
)
from stlmission.compiler.planning.choices import Guess, atom_choices
from stlmission.compiler.planning.exact_nlp import exact_nlp, pose_values, structure_key
from stlmission.compiler.planning.multirotor_model import MultirotorModel
from stlmission.compiler.planning.multirotor_trajectory import table_states
from stlmission.compiler.planning.options import PlannerOptions
from stlmission.compiler.planning.planner import (
    Plan,
    checked_options,
    predicates_below,
    solve_plan,
    with_prefix,
)
from stlmission.compiler.planning.prefix import Prefix
from stlmission.compiler.planning.request import SolveRequest, SolveResult
from stlmission.compiler.planning.window_nlp import window_nlp
from stlmission.compiler.semantics.geometry import FramePose, rotation_matrix
from stlmission.compiler.semantics.signals import PLANNED_KINDS
from stlmission.compiler.semantics.trajectory import prefix_robustness_bound

__all__ = ["MissionProblem", "Prefix", "mission_problem", "replan"]

# window solves of one re-plan at most: a window, then (a verification short of kappa)
# one as much longer; then the full re-plan
WINDOW_ATTEMPTS = 2



class MissionProblem:
    """The exact method's NLP of one mission structure, vehicle and options, built once;
    `solve` takes what changes between solves (frame poses, prefix, kappa, energy weight)."""

    def __init__(self, mission: CompiledMission,
                 options: PlannerOptions | Mapping[str, Any] | None = None):
        # a re-plan always solves on the built NLP (`exact_nlp`): that is its point; to
        # replan_tol (IPOPT still holds the constraints to constr_viol_tol 1e-4), which cut
        # the iterations on seeded moves from 21-39 to 9-39 (its verification decides;
        # 1e-4 re-planned a moved pose at 0.564 where a plan from scratch reaches 0.599)
        settings = checked_options(mission, options)
        self.options = replace(settings, reuse_nlp=True, tol=settings.replan_tol)
        if mission.vehicle_kind in PLANNED_KINDS:
            raise PlanningError(f"re-planning needs a multirotor mission; '{mission.name}' "
                                f"has a {mission.vehicle_kind} vehicle")
        self.mission = mission
        # built now, so that the first re-plan (in flight) does not wait for them
        exact_nlp(mission, self.options)
        steps = round(self.options.replan_window / mission.step)
        if 0 < steps < mission.steps:
            window_nlp(mission, self.options, steps, structure_key(mission, self.options))
        self.nx = mission.vehicle.layout.state_size
        self.nu = mission.vehicle.layout.input_size
        self.last: Plan | None = None  # the last verified solution: the next warm start

    def solve(self, *, frames: Mapping[str, FramePose] | None = None,
              prefix: Prefix | None = None, kappa: float | None = None,
              energy_weight: float | None = None, warm: Plan | pd.DataFrame | None = None,
              warm_frames: Mapping[str, FramePose] | None = None) -> Plan:
        """The whole mission planned for ``frames`` (poses replacing the nominal ones:
        constant, or timed, one per sample 0..N, as the evaluator takes them: a worker
        who moved during the flight), from ``prefix`` (None: from the mission's start),
        with ``kappa`` and ``energy_weight`` (None: the plan block's), warm from ``warm``
        (a plan, or a trajectory table such as the one being flown; default: the last
        verified solution; none: the point-mass MILP) made for ``warm_frames`` (default:
        a plan's own frames; for a table, the last solution's when it is that solution's
        table, else the nominal poses), carried from the final pose it was made for to
        the final pose of ``frames``. The plan's samples 0..j equal the prefix; it is
        verified by exact robustness against ``frames``; ``success`` is False (with a
        message) when it does not reach kappa, and True when the verification does
        although IPOPT stopped at a cap (the message says so). PlanningError for bad input
        only."""
        started = time.perf_counter()
        spec = self.mission.plan
        kappa = spec.kappa if kappa is None else float(kappa)
        w = spec.energy_weight if energy_weight is None else float(energy_weight)
        mission = self.mission.with_poses(checked_frames(self.mission, frames))
        if warm_frames is not None:
            warm_frames = checked_frames(self.mission, warm_frames)
        if prefix is not None:
            if not isinstance(prefix, Prefix):
                raise PlanningError("a prefix must be a `Prefix` of states (and inputs)")
            prefix.check(self.nx, self.nu, mission.steps)
        model = MultirotorModel(mission, self.options)
        flown = None if prefix is None else prefix.states
        warm = warm if warm is not None else self.last
        choices = window = None
        bound = reachable_bound(mission, model, prefix)
        if warm is None:
            guess, fresh = model.guess(flown), None
        else:
            table = warm if isinstance(warm, pd.DataFrame) else warm.trajectory
            choices = None if isinstance(warm, pd.DataFrame) else warm.choices or None
            states, inputs = table_states(mission, table)
            source = "previous plan"
            moved = moved_frame(final_poses(warm_frames or self.warm_poses(warm)),
                                final_poses(mission.poses))
            if moved is not None:
                j = 0 if prefix is None else prefix.steps
                junction = model.x0 if prefix is None else prefix.states[:, j]
                if bound >= kappa:
                    window = self.windowed(mission, model, moved, states, inputs, junction,
                                           prefix, kappa, w, started)
                    if window is not None and window.success:
                        self.last = window
                        return window
                # the regions in the moved frame see the old plan as before; the choices
                # are read again on it (the old plan's miss the samples the new poses make
                # critical: kept, the first solve verified short on 4 of 4 seeded moves)
                states = carried_states(states, *moved, j, round(BLEND_S / mission.step),
                                        junction)
                source, choices = "previous plan, carried with the moved frame", None
            guess = Guess(states, source, inputs=inputs)
            fresh = lambda: model.guess(flown)  # noqa: E731
        plan = self.full(mission, model, guess, prefix, kappa, w, bound, started, fresh,
                         choices)
        if window is not None:
            plan = replace(plan, iterations=plan.iterations + window.iterations,
                           solves=plan.solves + window.solves,
                           solve_time=plan.solve_time + window.solve_time,
                           message=f"{plan.message}; the windowed re-plan before it: "
                                   f"{window.message}")
        if plan.success:
            self.last = plan
        return plan

    def full(self, mission: CompiledMission, model: MultirotorModel, guess: Guess,
             prefix: Prefix | None, kappa: float, w: float, bound: float, started: float,
             fresh: Callable[[], Guess] | None, choices: tuple | None) -> Plan:
        """The whole horizon after the prefix solved from ``guess`` (``fresh``: the MILP's
        warm start, tried when the rounds from ``guess`` fall short; ``bound``:
        `reachable_bound`)."""
        rounds = None
        solver = model
        if bound < kappa:  # nothing can reach kappa: the warm start, verified, says where
            rounds, fresh, solver = 1, None, Unsolved(model)
        plan = solve_plan(mission, solver, "exact", w, kappa, mission.plan.smoothing,
                          with_prefix(guess, prefix), self.options, started,
                          prefix=prefix, guesses=fresh, choices=choices, rounds=rounds,
                          accept_verified=True)
        if bound < kappa:  # the proof first: what follows is of a plan no one solved
            plan = replace(plan, message=(
                f"not solved: the start and the flown prefix bound the robustness by "
                f"{bound:.4f} < kappa {kappa:g} in these poses; the plan in force, carried "
                f"and re-simulated from there, verifies at {plan.robustness:.4f} "
                f"({predicates_below(plan.margins, kappa)})"))
        return plan

    def windowed(self, mission: CompiledMission, model: MultirotorModel,
                 moved: tuple[FramePose, FramePose], states: np.ndarray,
                 inputs: np.ndarray, junction: np.ndarray, prefix: Prefix | None,
                 kappa: float, w: float, started: float) -> Plan | None:
        """The re-plan that solves only a window after the prefix, the old plan carried
        with the moved frame held after it (docs/planner.md, "Re-planning"): the window is
        `replan_window` seconds, or the shortest multiple of it after which the samples
        the choices select on the carried plan reach kappa, and once more as much longer
        when that one's verification falls short. None when none applies (no window, a
        move that tilts the frame, no such multiple before the horizon)."""
        steps = round(self.options.replan_window / mission.step)
        j = 0 if prefix is None else prefix.steps
        if steps <= 0 or j + steps + 1 > mission.steps or not turns_about_z(*moved):
            return None

        def carried(window: int) -> tuple[Guess, tuple]:
            # blended over the whole window (a longer window from the old plan's path
            # took 142 IPOPT iterations in flight where this took 21); after it the old
            # plan moved rigidly, dynamically feasible with the old inputs
            guess = with_prefix(Guess(carried_states(states, *moved, j, window, junction),
                                      "", inputs=inputs), prefix)
            table = model.table(guess.states, guess.inputs)
            return guess, tuple(atom_choices(mission, guess.states, table,
                                             model.choice_signals(guess.states, guess.inputs)))

        guess, choices = carried(steps)
        nlp, _ = exact_nlp(mission, self.options)
        held = window_end(*nlp.selected_margins(guess.states, pose_values(mission),
                                                choices), kappa, j, steps, mission.steps)
        plan = None
        for attempt_index in range(WINDOW_ATTEMPTS):
            if held is None or held > mission.steps:
                break
            if held - j - 1 > steps:
                guess, choices = carried(held - j - 1)
            # a window whose optimum falls short of kappa gets one solve when a longer one
            # follows: its kappa-floor round may be infeasible in that window, and IPOPT is
            # slow to say so
            longer = attempt_index < WINDOW_ATTEMPTS - 1 and held + steps <= mission.steps
            attempt = solve_plan(
                mission, model, "exact", w, kappa, mission.plan.smoothing,
                replace(guess, source=f"previous plan, carried with the moved frame, held "
                                      f"after {held * mission.step:g} s"),
                self.options, started, prefix=prefix, choices=choices,
                rounds=1 if longer else None, accept_verified=True, held_from=held)
            if plan is not None:
                attempt = replace(attempt, iterations=attempt.iterations + plan.iterations,
                                  solves=attempt.solves + plan.solves,
                                  solve_time=attempt.solve_time + plan.solve_time)
            plan = attempt
            if plan.success:
                break
            held += steps
        return plan

    def warm_poses(self, warm: Plan | pd.DataFrame) -> dict[str, FramePose]:
        """The frame poses a warm start was planned for: a plan's own; for a table, the
        last solution's when it is that solution's trajectory, else the nominal poses."""
        if isinstance(warm, pd.DataFrame):
            if self.last is None or warm is not self.last.trajectory:
                return dict(self.mission.poses)
            warm = self.last
        if not warm.frames:
            return dict(self.mission.poses)
        return {name: FramePose(np.array(pose[:3], float), rotation_matrix(*pose[3:]))
                for name, pose in warm.frames.items()}


# the solver status of a re-plan that `Unsolved` did not solve
UNSOLVED_STATUS = "Not_Solved_Unreachable"


class Unsolved:
    """A planning model whose NLP is not solved: its result is the warm start (for a
    problem that provably cannot reach kappa, verified only to name what fails)."""

    def __init__(self, model: MultirotorModel):
        self.model = model

    def __getattr__(self, name: str):
        return getattr(self.model, name)

    def solve(self, request: SolveRequest) -> SolveResult:
        inputs = np.zeros((self.model.vehicle.layout.input_size, request.mission.steps)) \
            if request.inputs is None else request.inputs
        return SolveResult(request.states, inputs, UNSOLVED_STATUS, False, 0,
                           0.0, 0.0, float("nan"))


def reachable_bound(mission: CompiledMission, model: MultirotorModel,
                    prefix: Prefix | None) -> float:
    """An upper bound on the robustness of every continuation of the start (or of the flown
    prefix) in the mission's poses (`trajectory.prefix_robustness_bound`)."""
    states = model.x0[:, None] if prefix is None else prefix.states
    nu = model.vehicle.layout.input_size
    inputs = np.zeros((nu, states.shape[1] - 1)) if prefix is None \
        else prefix.input_matrix(nu)
    return float(prefix_robustness_bound(mission, model.table(states, inputs)))


def window_end(times: np.ndarray, margins: np.ndarray, kappa: float, start: int,
               steps: int, horizon: int) -> int | None:
    """The first held sample of the shortest window of a multiple of ``steps`` samples
    after sample ``start`` outside which every selected margin (at ``times``) reaches
    ``kappa``; None when the flown samples fall short or no window ends before
    ``horizon``."""
    short = times[margins < kappa]
    if (short <= start).any():
        return None
    last = int(short.max()) if short.size else start
    held = start + steps * max(1, -(-(last - start) // steps)) + 1
    return held if held <= horizon else None


def checked_frames(mission: CompiledMission, frames: Mapping[str, FramePose] | None
                   ) -> dict[str, FramePose]:
    """``frames`` as float poses, constant or timed (one per sample 0..N); PlanningError
    (one sentence) for a frame the mission does not have or a pose that is neither one
    finite position and rotation nor one per sample."""
    out = {}
    length = mission.steps + 1
    for name, pose in (frames or {}).items():
        if name not in mission.frames:
            known = ", ".join(mission.frames) or "none"
            raise PlanningError(f"unknown frame '{name}': the mission's frames are {known}")
        position = np.asarray(getattr(pose, "position", None), dtype=float)
        rotation = np.asarray(getattr(pose, "rotation", None), dtype=float)
        timed = bool(getattr(pose, "timed", False))
        shapes = ((length, 3), (length, 3, 3)) if timed else ((3,), (3, 3))
        if (position.shape, rotation.shape) != shapes:
            raise PlanningError(f"frame '{name}' needs a FramePose of position (3,) and "
                                f"rotation (3, 3), or one per sample: ({length}, 3) and "
                                f"({length}, 3, 3)")
        if not (np.isfinite(position).all() and np.isfinite(rotation).all()):
            raise PlanningError(f"frame '{name}' has a pose with non-finite values")
        out[name] = FramePose(position, rotation, timed=timed)
    return out


_PROBLEMS: dict[tuple, MissionProblem] = {}
PROBLEM_CACHE_SIZE = 8  # problems kept per process (their NLPs: `exact_nlp`'s cache)


def mission_problem(mission: CompiledMission,
                    options: PlannerOptions | Mapping[str, Any] | None = None
                    ) -> MissionProblem:
    """The process-wide cached problem for this mission, vehicle and options (sweeps,
    risk workers): equal missions (content hash), vehicles and options share one."""
    settings = checked_options(mission, options)
    key = (mission.content_hash, mission.vehicle, settings)
    problem = _PROBLEMS.get(key)
    if problem is None:
        if len(_PROBLEMS) >= PROBLEM_CACHE_SIZE:
            del _PROBLEMS[next(iter(_PROBLEMS))]
        problem = _PROBLEMS[key] = MissionProblem(mission, settings)
    return problem


def replan(plan: Plan, mission: CompiledMission, *,
           frames: Mapping[str, FramePose] | None = None, prefix: Prefix | None = None,
           kappa: float | None = None, energy_weight: float | None = None) -> Plan:
    """Re-plan the whole mission warm from ``plan`` (`MissionProblem.solve`)."""
    return mission_problem(mission, plan.options).solve(
        frames=frames, prefix=prefix, kappa=kappa, energy_weight=energy_weight, warm=plan)
