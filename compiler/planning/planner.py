"""Planning a mission: warm start, discrete choices, NLP, independent verification
(docs/planner.md describes the method)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pandas as pd

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.language.errors import PlanningError
from stlmission.compiler.planning.choices import AtomChoice, Guess, atom_choices
from stlmission.compiler.planning.model import PlanningModel, planning_model
from stlmission.compiler.planning.options import PlannerOptions, planner_options
from stlmission.compiler.planning.prefix import Prefix
from stlmission.compiler.planning.request import SolveRequest, SolveResult
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.compiler.semantics.robustness import SmoothSemantics
from stlmission.compiler.semantics.trajectory import mission_margins, mission_robustness

# IPOPT meets constraints to ~1e-8; a verified robustness this close to kappa meets it
KAPPA_TOLERANCE = 1e-6


def meets_kappa(robustness: float, kappa: float) -> bool:
    """A plan verifies: its exact robustness reaches ``kappa`` (to `KAPPA_TOLERANCE`) and
    satisfies the mission (> 0: at kappa <= 0 the tolerance alone would verify a
    violation, e.g. -2e-8, that `stlmission robustness` calls VIOLATED)."""
    return robustness > 0.0 and robustness >= kappa - KAPPA_TOLERANCE


@dataclass(frozen=True)
class Plan:
    """A planned trajectory and what it achieves (times in s, robustness dimensionless)."""

    method: str
    status: str
    success: bool
    message: str
    iterations: int
    build_time: float
    solve_time: float
    total_time: float  # warm start (also when computed beforehand) + NLPs + verification
    robustness: float  # verified: exact robustness of the re-simulated trajectory
    optimizer_robustness: float
    smooth_robustness: float
    kappa: float
    energy_weight: float
    smoothing: float
    energy: float
    energy_normalised: float
    peak_rotor_speed: float  # [Hz]
    peak_speed: float  # [m/s]
    path_length: float  # [m]
    guess: str
    guess_time: float  # [s] the MILP warm start's, wherever it ran (0: no MILP)
    guess_robustness: float  # the warm start's own margin (the MILP's r)
    global_optimum: bool  # the MILP proved r the largest robustness of the vehicle's model
    solves: int
    mission_hash: str
    options: dict = field(repr=False)  # the planner options that differ from the defaults
    params: dict = field(repr=False)
    margins: dict = field(repr=False)
    trajectory: pd.DataFrame = field(repr=False)
    # name -> (x, y, z [m], roll, pitch, yaw [rad]) the plan was made (and verified) for
    frames: dict = field(default_factory=dict, repr=False)
    prefix_steps: int = 0  # samples 1..j were fixed (flown) before this plan; 0: from scratch
    # the exact method's discrete choices of the NLP that gave it (a re-plan's first)
    choices: tuple = field(default=(), repr=False)
    # RK4 substeps per sample of the re-simulation that `robustness` scores (the options'
    # verify_substeps unless a doubling changed it by more than verify_tolerance; 0: the
    # vehicle is its discrete model)
    verified_substeps: int = 0
    # the MILP warm start's status ("optimal", "feasible (time limit reached)", ...; "": no
    # MILP): short of optimal, a plan can differ on a machine more or less loaded
    guess_status: str = ""

    @property
    def summary(self) -> pd.DataFrame:
        """One row: every scalar of the plan, the margins as margin_<name>, the planner
        options that differ from the defaults as option_<name>, the params as param_<name>,
        prefix_steps and the frame poses as frame_<name>_<x|y|z|roll|pitch|yaw>."""
        row = {k: getattr(self, k) for k in (
            "method", "status", "success", "message", "iterations", "build_time",
            "solve_time", "total_time", "robustness", "optimizer_robustness",
            "smooth_robustness", "kappa", "energy_weight", "smoothing", "energy",
            "energy_normalised", "peak_rotor_speed", "peak_speed", "path_length", "guess",
            "guess_time", "guess_robustness", "global_optimum", "solves", "mission_hash",
            "verified_substeps", "guess_status")}
        row.update({f"margin_{k}": v for k, v in self.margins.items()})
        row.update({f"option_{k}": v for k, v in self.options.items()})
        row.update({f"param_{k}": str(v) for k, v in self.params.items()})
        row["prefix_steps"] = self.prefix_steps
        for name, pose in self.frames.items():
            for label, value in zip(("x", "y", "z", "roll", "pitch", "yaw"), pose,
                                    strict=True):
                row[f"frame_{name}_{label}"] = value
        return pd.DataFrame([row])


def plan_mission(mission: CompiledMission, method: str | None = None,
                 energy_weight: float | None = None,
                 kappa: float | None = None, smoothing: float | None = None,
                 warm_start: Guess | None = None,
                 options: PlannerOptions | Mapping[str, Any] | None = None) -> Plan:
    """Plan ``mission``; None takes the mission's plan block. ``warm_start``: the vehicle
    model's warm start computed elsewhere (e.g. in a forked process,
    `experiments.cli.warm_start`); None computes it here. ``options``: planner options
    (name -> value) over the plan block's, or complete `PlannerOptions`."""
    started = time.perf_counter()
    spec = mission.plan
    method = method or spec.method
    w = spec.energy_weight if energy_weight is None else energy_weight
    kappa = spec.kappa if kappa is None else kappa
    smoothing = spec.smoothing if smoothing is None else smoothing
    if method not in ("exact", "smooth"):
        raise PlanningError(f"unknown method '{method}': use exact or smooth")
    settings = checked_options(mission, options)
    model = planning_model(mission, settings, smoothing)
    guess = warm_start if warm_start is not None else model.guess()
    return solve_plan(mission, model, method, w, kappa, smoothing, guess, settings, started,
                      guess_elsewhere=warm_start is not None)


def checked_options(mission: CompiledMission,
                    options: PlannerOptions | Mapping[str, Any] | None) -> PlannerOptions:
    """The planner options of ``mission`` (its plan block, then ``options``);
    PlanningError for a bad option or a mission that cannot be planned."""
    try:
        settings = planner_options(getattr(mission.plan, "options", ()), options)
    except ValueError as error:
        raise PlanningError(str(error)) from None
    if mission.vehicle_path is None:
        raise PlanningError("the mission has no `vehicle` line; planning needs a vehicle")
    if mission.start is None:
        raise PlanningError("the mission has no `start position ...`; planning needs one")
    return settings


def solve_plan(mission: CompiledMission, model: PlanningModel, method: str, w: float,
               kappa: float, smoothing: float, guess: Guess, settings: PlannerOptions,
               started: float, guess_elsewhere: bool = False, prefix: Prefix | None = None,
               guesses: Callable[[], Guess] | None = None,
               choices: tuple[AtomChoice, ...] | None = None,
               rounds: int | None = None, accept_verified: bool = False,
               held_from: int | None = None) -> Plan:
    """The NLP rounds of one plan from ``guess``, verified against ``mission``'s poses.

    ``prefix``: samples 0..j fixed (already flown). ``guesses``: a fresh warm start (the
    MILP's choices) tried once when the rounds from ``guess`` do not reach kappa.
    ``rounds``: the exact method's NLP solves at most (default: the options').
    ``choices``: the first round's discrete choices (a re-plan's: the warm plan's, so its
    built NLP is reused), solved warm; None: read on ``guess``.
    ``accept_verified``: a trajectory whose verification reaches kappa is a success even
    when IPOPT stopped before converging (at its iteration or wall-clock cap): a re-plan's,
    whose promise is the verified robustness, not the optimum.
    ``held_from``: samples from this one on held at the warm start's (a windowed re-plan).
    """
    flown = None if prefix is None else prefix.states
    states, inputs = guess.states, guess.inputs
    # the table of the trajectory the next solve starts from (the choices are read on it)
    table = guess_table = model.table(
        states, model.zero_inputs() if inputs is None else inputs)
    guess_rho = None  # the warm start's exact robustness, evaluated when a round needs it
    request = SolveRequest(mission, method, w, kappa, smoothing, states, inputs,
                           options=settings, prefix=prefix, held_from=held_from)
    floor = -math.inf if method == "exact" else kappa
    floored_status = ""
    best = None
    iterations = solves = 0
    build = solve_time = 0.0
    rounds = 1 if method == "smooth" else rounds or settings.rounds
    round_index = 0
    while round_index < rounds:
        round_index += 1
        # the discrete choices: the exact method's decomposition, and the multirotor smooth
        # method's kappa floor (option smooth_floor)
        if choices is None:
            choices = tuple(atom_choices(mission, states, table, model.choice_signals(
                states, model.zero_inputs() if inputs is None else inputs)))
        solved = (states, floor)
        result = model.solve(request.warm(states, inputs, choices, floor))
        if floor == kappa:
            floored_status = result.status  # the solve that insisted on robustness >= kappa
        result_choices, choices = choices, None
        solves += 1
        iterations += result.iterations
        build += result.build_time
        solve_time += result.solve_time
        verified = _verify(model, mission, result, smoothing, flown)
        if best is None or verified[0] > best[1][0] + 1e-6:
            best = (result, verified)
            best_choices = result_choices
        if method == "smooth" or meets_kappa(best[1][0], kappa):
            break
        # below kappa (the energy term won): insist on t >= kappa, with the choices of the
        # more robust of the warm start and the best verified trajectory
        floor = kappa
        if guesses is None or round_index < rounds:
            if guess_rho is None:
                guess_rho = float(mission_robustness(mission, guess_table))
            if guess_rho > best[1][0]:
                following = guess.states, guess.inputs, guess_table
            else:  # the verification's table is that of (simulated states, solved inputs)
                following = best[1][2], best[0].inputs, best[1][3]
            # the next round would repeat this one's solve exactly (the same warm start,
            # choices read on the same table, the same floor): it cannot do better
            repeats = following[0] is solved[0] and floor == solved[1]
            if not repeats:
                states, inputs, table = following
                continue
            if guesses is None:
                break
        # the old choices do not fit (a moved worker): re-take them from the MILP, once
        guess = with_prefix(guesses(), prefix)
        guesses = None
        states, inputs = guess.states, guess.inputs
        table = guess_table = model.table(
            states, model.zero_inputs() if inputs is None else inputs)
        guess_rho = None
        rounds = round_index + 1
    result, checked = best
    (rho, smooth, simulated, table), substeps, moved = _converged(
        model, mission, result, smoothing, flown, checked, settings)
    margins = mission_margins(mission, table)
    verified = meets_kappa(rho, kappa)
    success = bool((result.success or accept_verified) and verified)
    message = "verified" if result.success and verified else (
        f"verified; solver status {result.status}: stopped before converging"
        if success else _message(result, rho, kappa, margins, guess, floored_status))
    if moved is not None:
        message += (f"; the re-simulation is not converged: at {substeps} RK4 substeps "
                    f"(verify_max_substeps) its robustness still moved by {moved:.2g} from "
                    f"{substeps // 2}, more than verify_tolerance")
    excess = model.limit_excess(simulated, result.inputs,
                                1 if prefix is None else prefix.steps + 1)
    if excess:
        message += "; the verified trajectory exceeds the vehicle's limits: " + "; ".join(
            excess)
    stats = model.summary(simulated, result.inputs)
    return Plan(
        method=method, status=result.status, success=success, message=message,
        iterations=iterations, build_time=build, solve_time=solve_time,
        total_time=time.perf_counter() - started + (
            _finite(guess.milp_time) if guess_elsewhere else 0.0), robustness=rho,
        optimizer_robustness=result.objective_robustness, smooth_robustness=smooth,
        kappa=kappa, energy_weight=w, smoothing=smoothing, guess=guess.source,
        guess_time=_finite(guess.milp_time),
        guess_robustness=guess.milp_margin, global_optimum=guess.global_optimum,
        solves=solves, mission_hash=mission.content_hash, options=settings.changed(),
        params=mission.params, margins=margins, trajectory=table, choices=best_choices,
        frames=pose_table(mission.poses), prefix_steps=0 if prefix is None else prefix.steps,
        verified_substeps=substeps, guess_status=guess.milp_status,
        **stats,
    )


def with_prefix(guess: Guess, prefix: Prefix | None) -> Guess:
    """``guess`` with its samples 0..j (and inputs 0..j-1) replaced by the prefix's."""
    if prefix is None:
        return guess
    j = prefix.steps
    states = guess.states.copy()
    states[:, : j + 1] = prefix.states
    inputs = guess.inputs
    if inputs is not None:
        inputs = inputs.copy()
        inputs[:, :j] = prefix.input_matrix(inputs.shape[0])
    return replace(guess, states=states, inputs=inputs)


def pose_table(poses: Mapping[str, FramePose]) -> dict[str, tuple[float, ...]]:
    """name -> (x, y, z [m], roll, pitch, yaw [rad]) of constant frame poses (ZYX); of a
    timed pose (a worker who moved during the plan), its last: the pose it ends in."""
    out = {}
    for name, pose in poses.items():
        R = np.asarray(pose.rotation[-1] if pose.timed else pose.rotation, dtype=float)
        position = np.asarray(pose.position[-1] if pose.timed else pose.position, dtype=float)
        if R.shape != (3, 3) or position.shape != (3,):
            raise PlanningError(f"frame '{name}' needs one constant pose: position (3,) "
                                f"and rotation (3, 3)")
        pitch = math.asin(max(-1.0, min(1.0, -R[2, 0])))
        roll = math.atan2(R[2, 1], R[2, 2])
        yaw = math.atan2(R[1, 0], R[0, 0])
        out[name] = (*(float(v) for v in position), roll, pitch, yaw)
    return out


def _finite(seconds: float) -> float:
    return seconds if math.isfinite(seconds) else 0.0


def predicates_below(margins: Mapping[str, float], kappa: float) -> str:
    """"predicates below kappa: ..." of a plan's named margins."""
    failing = [name for name, margin in margins.items() if margin < kappa]
    return "predicates below kappa: " + (", ".join(failing) if failing else "(none named)")


def _message(result: SolveResult, rho: float, kappa: float, margins: dict[str, float],
             guess: Guess, floored_status: str = "") -> str:
    """Why a plan is not a success: a verification that contradicts the optimiser (loud),
    a solve that did not converge, or no plan reaching kappa (with the MILP's proof, and
    ``floored_status``, the status of the solve that insisted on robustness >= kappa when
    it is not the best plan's: e.g. Infeasible_Problem_Detected)."""
    below = predicates_below(margins, kappa)
    if result.success and meets_kappa(result.objective_robustness, kappa):
        return (f"LOUD FAILURE: the solver reports success at robustness "
                f"{result.objective_robustness:.4f} but the verified exact robustness "
                f"{rho:.4f} is below kappa {kappa:g}; {below}")
    if meets_kappa(rho, kappa):
        return (f"solver status {result.status}: not converged, although what it found "
                f"verifies at robustness {rho:.4f} >= kappa")
    proof = ""
    if guess.global_optimum and guess.milp_margin < kappa:
        proof = (f"; the MILP proves that no trajectory of this vehicle has robustness above "
                 f"{guess.milp_margin:.4f}")
    floored = (f"; the NLP with robustness >= kappa ended {floored_status}"
               if floored_status and floored_status != result.status else "")
    return (f"solver status {result.status}: the best verified robustness {rho:.4f} is below "
            f"kappa {kappa:g}{floored}; {below}{proof}")


def _verify(model: PlanningModel, mission: CompiledMission, result: SolveResult,
            smoothing: float, flown: np.ndarray | None = None, substeps: int | None = None
            ) -> tuple[float, float, np.ndarray, pd.DataFrame]:
    """(exact, smooth robustness, states, table) of the inputs re-simulated from x_0, or
    from the last flown state (``flown`` (nx, j+1), kept as it is), at ``substeps`` RK4
    steps per sample (None: the model's)."""
    simulated = model.simulate(result.inputs, flown, substeps)
    table = model.table(simulated, result.inputs)
    exact = mission_robustness(mission, table)
    smooth = mission_robustness(mission, table, semantics=SmoothSemantics(smoothing))
    return float(exact), float(smooth), simulated, table


def _converged(model: PlanningModel, mission: CompiledMission, result: SolveResult,
               smoothing: float, flown: np.ndarray | None,
               verified: tuple[float, float, np.ndarray, pd.DataFrame],
               options: PlannerOptions
               ) -> tuple[tuple[float, float, np.ndarray, pd.DataFrame], int, float | None]:
    """(the verification, its RK4 substeps per sample, None or how far its robustness
    still moved from half the substeps when ``verify_max_substeps`` stopped the check):
    ``verified`` (at the model's substeps) when a re-simulation at twice as many gives a
    robustness within ``verify_tolerance`` of it; else that finer one, checked the same
    way, up to ``verify_max_substeps``. Fast dynamics (an arm's joints) make the
    integration error of a re-simulation as coarse as the NLP's a robustness the true
    dynamics do not reach."""
    substeps = model.verify_substeps
    if substeps == 0 or options.verify_tolerance == 0:
        return verified, substeps, None
    moved = None  # stays None when verify_substeps is already verify_max_substeps
    while substeps < options.verify_max_substeps:
        finer = _verify(model, mission, result, smoothing, flown, 2 * substeps)
        moved = abs(finer[0] - verified[0])
        if moved <= options.verify_tolerance:
            return verified, substeps, None
        verified, substeps = finer, 2 * substeps
    return verified, substeps, moved
