"""Planning a mission: warm start, discrete choices, NLP, independent verification.

The exact method (default):
1. `choices.coarse_milp_guess`: a point-mass MILP (cvxpy + HiGHS, big-M) of the whole
   formula on the coarsest clock on which every interval bound is still exact; it picks
   route and timing globally and maximises a common margin. Its path, interpolated to the
   mission's samples, is the warm start.
2. `choices.atom_choices`: the witness of the exact robustness on that warm start fixes
   every discrete choice (which disjunct, which face of an avoided box, when each
   eventually/until is met); the formula then decomposes into per-step margins.
3. `transcribe.solve`: the full-dynamics NLP maximises t subject to every margin >= t
   (t >= kappa when the first solve ends below kappa), minus the energy term.
4. The inputs are re-simulated with RK4 at finer substeps and scored by the exact
   evaluator; the masks are re-taken from the verified trajectory and the NLP re-solved
   warm while the verified robustness improves (at most ``ROUNDS`` solves).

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

from . import transcribe
from .choices import atom_choices, coarse_milp_guess
from .errors import PlanningError
from .robustness import SmoothSemantics

ROUNDS = 3  # NLP solves of the exact method at most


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
    total_time: float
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
            "solves", "mission_hash")}
        row.update({f"margin_{k}": v for k, v in self.margins.items()})
        row.update({f"param_{k}": str(v) for k, v in self.params.items()})
        return pd.DataFrame([row])


def plan_mission(mission, method: str | None = None, energy_weight: float | None = None,
                 kappa: float | None = None, smoothing: float | None = None,
                 rounds: int = ROUNDS) -> Plan:
    """Plan ``mission`` (a `stlmission.Mission`); None takes the mission's plan block."""
    started = time.perf_counter()
    spec = mission.ir.plan
    method = method or spec.method
    w = spec.energy_weight if energy_weight is None else energy_weight
    kappa = spec.kappa if kappa is None else kappa
    smoothing = spec.smoothing if smoothing is None else smoothing
    if method not in ("exact", "smooth"):
        raise PlanningError(f"unknown method '{method}': use exact or smooth")
    if mission.vehicle_path is None:
        raise PlanningError("the mission has no `vehicle` line; planning needs a vehicle")
    if mission.ir.start is None:
        raise PlanningError("the mission has no `start position ...`; planning needs one")
    if mission.ir.rotor_count == 0:
        raise PlanningError("the planner supports multirotor vehicles only (so far); "
                            f"'{mission.ir.vehicle}' has no rotors")
    vehicle = transcribe.vehicle_of(str(mission.vehicle_path))
    x0 = transcribe.initial_state(mission, vehicle)
    guess = coarse_milp_guess(mission, vehicle, x0)
    states, inputs = guess.states, None
    best = None
    iterations = solves = 0
    build = solve_time = 0.0
    if method == "smooth":
        rounds = 1
    floor = -math.inf if method == "exact" else kappa
    for _ in range(rounds):
        table = transcribe.trajectory_table(mission, states, _zeros_or(inputs, vehicle, mission))
        choices = atom_choices(mission, states, table) if method == "exact" else None
        result = transcribe.solve(mission, method, w, floor, smoothing, states, inputs, choices)
        solves += 1
        iterations += result.iterations
        build += result.build_time
        solve_time += result.solve_time
        verified = _verify(mission, result, smoothing)
        if best is None or verified[0] > best[1][0] + 1e-6:
            best = (result, verified)
        if method == "smooth" or best[1][0] >= kappa:
            break
        # below kappa: re-take the choices from the best verified trajectory and insist
        # on t >= kappa, warm
        floor = kappa
        states, inputs = best[1][2], best[0].inputs
    result, (rho, smooth, simulated, table) = best
    margins = mission.margins(table)
    success = bool(result.success and rho >= kappa)
    if success:
        message = "verified"
    elif result.success:
        message = (f"LOUD FAILURE: the solver reports success but the verified exact "
                   f"robustness {rho:.4f} is below kappa {kappa:g}")
    else:
        failing = [k for k, v in margins.items() if v < kappa]
        if rho >= kappa:
            message = (f"solver status {result.status}: not converged, although what it "
                       f"found verifies at robustness {rho:.4f} >= kappa")
        else:
            message = f"solver status {result.status}; predicates below kappa: " + (
                ", ".join(failing) if failing else "(none named)")
    stats = transcribe.stage_summary(mission, simulated)
    return Plan(
        method=method, status=result.status, success=success, message=message,
        iterations=iterations, build_time=build, solve_time=solve_time,
        total_time=time.perf_counter() - started, robustness=rho,
        optimizer_robustness=result.objective_robustness, smooth_robustness=smooth,
        kappa=kappa, energy_weight=w, smoothing=smoothing, guess=guess.source,
        solves=solves, mission_hash=mission.content_hash, params=mission.params,
        margins=margins, trajectory=table, **stats,
    )


def _zeros_or(inputs, vehicle, mission) -> np.ndarray:
    return np.zeros((vehicle.n_rotors, mission.ir.steps)) if inputs is None else inputs


def _verify(mission, result, smoothing: float):
    """(exact, smooth robustness, states, table) of the re-simulated inputs."""
    simulated = transcribe.simulate(mission, result.inputs)
    table = transcribe.trajectory_table(mission, simulated, result.inputs)
    exact = mission.robustness(table)
    smooth = mission.robustness(table, semantics=SmoothSemantics(smoothing))
    return float(exact), float(smooth), simulated, table
