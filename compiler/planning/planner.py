"""Planning a mission: warm start, discrete choices, NLP, independent verification.

The vehicle's model (`planning_model`) supplies the warm start, the NLP, the re-simulation
and the trajectory table: `MultirotorModel` (full dynamics, steps below) or
`kinematic_planner.KinematicModel` (integrators, unicycle: the MILP on the exact model).

The exact method (default), for a multirotor:
1. `milp.coarse_milp_guess`: a point-mass MILP (HiGHS, big-M) of the whole
   formula on the coarsest clock on which every interval bound is still exact; it picks
   route and timing globally and maximises a common margin. Its path, interpolated to the
   mission's samples, is the warm start.
2. `choices.atom_choices`: the witness of the exact robustness on that warm start fixes
   every discrete choice (which disjunct, which face of an avoided box, when each
   eventually/until is met); the formula then decomposes into per-step margins.
3. `transcribe.solve`: the full-dynamics NLP maximises t subject to every margin >= t
   (t >= kappa when the first solve ends below kappa), minus the energy term.
4. The inputs are re-simulated with RK4 at finer substeps and scored by the exact
   evaluator. When that ends below kappa (the energy term traded it away), the choices are
   re-taken from the more robust of the warm start and the verified trajectory and the NLP
   re-solved warm with t >= kappa (at most ``ROUNDS`` solves).

The smooth method (the paper's) solves eq. optimizationProblemSmooth from the same warm
start. Either way a solver "success" whose verified exact robustness is below kappa is
reported as a failure, with the predicates that fail.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.language.errors import PlanningError
from stlmission.compiler.planning import transcribe
from stlmission.compiler.planning.choices import Guess, atom_choices
from stlmission.compiler.planning.kinematic_planner import KinematicModel
from stlmission.compiler.semantics.robustness import SmoothSemantics
from stlmission.compiler.semantics.signals import PLANNED_KINDS
from stlmission.compiler.semantics.trajectory import mission_margins, mission_robustness
from stlmission.compiler.vehicles.dynamics import initial_state

ROUNDS = 3  # NLP solves of the exact method at most
# IPOPT meets constraints to ~1e-8; a verified robustness this close to kappa meets it
KAPPA_TOLERANCE = 1e-6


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
    params: dict = field(repr=False)
    margins: dict = field(repr=False)
    trajectory: pd.DataFrame = field(repr=False)

    @property
    def summary(self) -> pd.DataFrame:
        """One row: every scalar of the plan, the margins as margin_<name>, the params."""
        row = {k: getattr(self, k) for k in (
            "method", "status", "success", "message", "iterations", "build_time",
            "solve_time", "total_time", "robustness", "optimizer_robustness",
            "smooth_robustness", "kappa", "energy_weight", "smoothing", "energy",
            "energy_normalised", "peak_rotor_speed", "peak_speed", "path_length", "guess",
            "guess_time", "guess_robustness", "global_optimum", "solves", "mission_hash")}
        row.update({f"margin_{k}": v for k, v in self.margins.items()})
        row.update({f"param_{k}": str(v) for k, v in self.params.items()})
        return pd.DataFrame([row])


def plan_mission(mission: CompiledMission, method: str | None = None,
                 energy_weight: float | None = None,
                 kappa: float | None = None, smoothing: float | None = None,
                 rounds: int = ROUNDS, warm_start: Guess | None = None) -> Plan:
    """Plan ``mission`` (a `stlmission.Mission`); None takes the mission's plan block.
    ``warm_start``: the vehicle model's warm start computed elsewhere (e.g. in a forked
    process, `experiments.warm_start`); None computes it here."""
    started = time.perf_counter()
    spec = mission.plan
    method = method or spec.method
    w = spec.energy_weight if energy_weight is None else energy_weight
    kappa = spec.kappa if kappa is None else kappa
    smoothing = spec.smoothing if smoothing is None else smoothing
    if method not in ("exact", "smooth"):
        raise PlanningError(f"unknown method '{method}': use exact or smooth")
    if mission.vehicle_path is None:
        raise PlanningError("the mission has no `vehicle` line; planning needs a vehicle")
    if mission.start is None:
        raise PlanningError("the mission has no `start position ...`; planning needs one")
    model = planning_model(mission)
    guess = warm_start if warm_start is not None else model.guess(smoothing)
    states, inputs = guess.states, guess.inputs
    # the table of the trajectory the next solve starts from (the choices are read on it)
    table = guess_table = model.table(
        states, model.zero_inputs() if inputs is None else inputs)
    guess_rho = float(mission_robustness(mission, guess_table))
    best = None
    iterations = solves = 0
    build = solve_time = 0.0
    if method == "smooth":
        rounds = 1
    floor = -math.inf if method == "exact" else kappa
    for _ in range(rounds):
        # the discrete choices: the exact method's decomposition, and the multirotor smooth
        # method's kappa floor (`transcribe.SMOOTH_FLOOR`)
        choices = atom_choices(mission, states, table, model.choice_signals(states, inputs))
        result = model.solve(method, w, floor, smoothing, states, inputs, choices)
        solves += 1
        iterations += result.iterations
        build += result.build_time
        solve_time += result.solve_time
        verified = _verify(model, mission, result, smoothing)
        if best is None or verified[0] > best[1][0] + 1e-6:
            best = (result, verified)
        if method == "smooth" or best[1][0] >= kappa - KAPPA_TOLERANCE:
            break
        # below kappa (the energy term won): insist on t >= kappa, with the choices of the
        # more robust of the warm start and the best verified trajectory
        floor = kappa
        if guess_rho > best[1][0]:
            states, inputs, table = guess.states, guess.inputs, guess_table
        else:  # the verification's table is that of (simulated states, solved inputs)
            states, inputs, table = best[1][2], best[0].inputs, best[1][3]
    result, (rho, smooth, simulated, table) = best
    margins = mission_margins(mission, table)
    success = bool(result.success and rho >= kappa - KAPPA_TOLERANCE)
    message = _message(result, rho, kappa, margins, guess) if not success else "verified"
    stats = model.summary(simulated, result.inputs)
    return Plan(
        method=method, status=result.status, success=success, message=message,
        iterations=iterations, build_time=build, solve_time=solve_time,
        total_time=time.perf_counter() - started + (
            _finite(guess.milp_time) if warm_start is not None else 0.0), robustness=rho,
        optimizer_robustness=result.objective_robustness, smooth_robustness=smooth,
        kappa=kappa, energy_weight=w, smoothing=smoothing, guess=guess.source,
        guess_time=_finite(guess.milp_time),
        guess_robustness=guess.milp_margin, global_optimum=guess.global_optimum,
        solves=solves, mission_hash=mission.content_hash, params=mission.params,
        margins=margins, trajectory=table, **stats,
    )


def _finite(seconds: float) -> float:
    return seconds if math.isfinite(seconds) else 0.0


def _message(result, rho: float, kappa: float, margins: dict[str, float], guess) -> str:
    """Why a plan is not a success: a verification that contradicts the optimiser (loud),
    a solve that did not converge, or no plan reaching kappa (with the MILP's proof)."""
    failing = [k for k, v in margins.items() if v < kappa]
    below = "predicates below kappa: " + (", ".join(failing) if failing else "(none named)")
    if result.success and result.objective_robustness >= kappa - KAPPA_TOLERANCE:
        return (f"LOUD FAILURE: the solver reports success at robustness "
                f"{result.objective_robustness:.4f} but the verified exact robustness "
                f"{rho:.4f} is below kappa {kappa:g}; {below}")
    if rho >= kappa - KAPPA_TOLERANCE:
        return (f"solver status {result.status}: not converged, although what it found "
                f"verifies at robustness {rho:.4f} >= kappa")
    proof = ""
    if guess.global_optimum and guess.milp_margin < kappa:
        proof = (f"; the MILP proves that no trajectory of this vehicle has robustness above "
                 f"{guess.milp_margin:.4f}")
    return (f"solver status {result.status}: the best verified robustness {rho:.4f} is below "
            f"kappa {kappa:g}; {below}{proof}")


def planning_model(mission: CompiledMission):
    """The vehicle model the planner works with: a multirotor's full dynamics
    (`transcribe`) or a kinematic vehicle's (`kinematic_planner`)."""
    if mission.vehicle_kind in PLANNED_KINDS:
        return KinematicModel(mission)
    return MultirotorModel(mission)


class MultirotorModel:
    """The planner's view of a multirotor: point-mass MILP warm start, full-dynamics NLP."""

    def __init__(self, mission: CompiledMission):
        self.mission = mission
        self.vehicle = mission.vehicle
        self.x0 = initial_state(mission, self.vehicle)

    def guess(self, smoothing: float) -> Guess:
        del smoothing  # the point-mass MILP needs none
        # highspy loads only when a MILP runs (`milp`): `stlmission plan` imports the rest
        # while a forked process runs it (`experiments.warm_start`)
        from stlmission.compiler.planning.milp import coarse_milp_guess

        return coarse_milp_guess(self.mission, self.vehicle, self.x0)

    def zero_inputs(self) -> np.ndarray:
        return np.zeros((self.vehicle.n_rotors, self.mission.steps))

    def choice_signals(self, states: np.ndarray, inputs) -> None:
        del states, inputs  # `atom_choices` reads a multirotor's signals from its states

    def solve(self, method, energy_weight, kappa, smoothing, states, inputs, choices):
        return transcribe.solve(self.mission, method, energy_weight, kappa, smoothing, states,
                                inputs, choices)

    def simulate(self, inputs: np.ndarray) -> np.ndarray:
        return transcribe.simulate(self.mission, inputs)

    def table(self, states: np.ndarray, inputs: np.ndarray) -> pd.DataFrame:
        return transcribe.trajectory_table(self.mission, states, inputs)

    def summary(self, states: np.ndarray, inputs: np.ndarray) -> dict[str, float]:
        del inputs
        return transcribe.stage_summary(self.mission, states)


def _verify(model, mission, result, smoothing: float):
    """(exact, smooth robustness, states, table) of the re-simulated inputs."""
    simulated = model.simulate(result.inputs)
    table = model.table(simulated, result.inputs)
    exact = mission_robustness(mission, table)
    smooth = mission_robustness(mission, table, semantics=SmoothSemantics(smoothing))
    return float(exact), float(smooth), simulated, table
