"""The exact method's NLP built once per mission structure, vehicle and options, then
solved again and again (docs/planner.md, "Re-planning"): the frame poses (per sample), the
energy weight and the discrete choices (selectors of candidate margin rows) are
parameters; kappa, the start and a flown prefix are variable bounds; a process-wide cache
keeps the built NLPs."""

from __future__ import annotations

import time
from dataclasses import replace

import casadi
import numpy as np

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.planning.built_cache import BuiltCache
from stlmission.compiler.planning.candidate_margins import margin_rows, row_times
from stlmission.compiler.planning.candidates import (
    atom_candidates,
    selectors,
)
from stlmission.compiler.planning.choices import AtomChoice
from stlmission.compiler.planning.multirotor_trajectory import (
    effort_limits,
    final_rest,
    joint_torques,
    nlp_dynamics,
    normalised_energy,
    regularisation,
)
from stlmission.compiler.planning.options import PlannerOptions
from stlmission.compiler.planning.request import SolveRequest, SolveResult
from stlmission.compiler.semantics.casadi_margins import (
    POSE_ROWS,
    SymbolicPose,
)

CACHE_SIZE = 8  # built NLPs (mission structures) kept per process


def structure_key(mission: CompiledMission, options: PlannerOptions) -> tuple:
    """Everything that shapes the exact NLP: the formula and regions (after params), the
    frames' names, the vehicle's content, the clock and the options. Not the poses, the
    start, kappa, the energy weight or the discrete choices: those are parameters and
    bounds."""
    return (mission.formula, tuple(mission.regions.items()), tuple(mission.frames),
            mission.vehicle, mission.step, mission.steps, mission.rotor_count, options)


class ExactNlp:
    """The exact method's NLP of one mission structure (`structure_key`), built once over
    the margin rows every discrete choice may select (`candidates`); a choice set is a
    parameter: a selected row is ``margin - t >= 0``, an unselected one the constant 0,
    free (infinite bounds)."""

    def __init__(self, mission: CompiledMission, options: PlannerOptions):
        started = time.perf_counter()
        self.options = options
        vehicle = mission.vehicle
        N, nx, nu = mission.steps, vehicle.layout.state_size, vehicle.layout.input_size
        self.N, self.nx, self.nu = N, nx, nu
        self.frame_names = tuple(mission.frames)
        X = casadi.MX.sym("X", nx, N + 1)
        U = casadi.MX.sym("U", nu, N)
        t = casadi.MX.sym("t")
        weight = casadi.MX.sym("w")
        poses = {name: casadi.MX.sym(f"pose_{name}", POSE_ROWS, N + 1)
                 for name in self.frame_names}
        F = nlp_dynamics(vehicle, mission.step, options.nlp_substeps, options.compile)
        parallelism = "thread" if options.threads > 1 else "serial"
        dynamics = casadi.vec(F.map(N, parallelism, options.threads)(X[:, :-1], U)
                              - X[:, 1:])
        final = final_rest(vehicle, X[:, N], U[:, N - 1])
        torques = joint_torques(vehicle, X, U, options.compile)
        # the final rest's rows (= 0), then an arm's torques within its efforts
        self.lower_rows, self.upper_rows = (
            np.concatenate([np.zeros(final.shape[0]), bound])
            for bound in effort_limits(vehicle, N))
        self.candidates, pick, margins = margin_rows(
            mission, self.frame_names, X, poses,
            lambda counts: atom_candidates(mission.formula, N + 1, counts))
        self.margin_count = int(margins.shape[0])
        self.row_times = row_times(self.candidates)
        active = casadi.MX.sym("active", self.margin_count)
        energy = normalised_energy(X, torques, vehicle, N)
        regular = regularisation(vehicle.layout, X, U, options, N)
        objective = weight * energy - t + regular
        w = casadi.vertcat(casadi.vec(X), casadi.vec(U), t)
        p = casadi.vertcat(weight, *(casadi.vec(poses[name]) for name in self.frame_names),
                           active, pick)
        # an unselected row is the constant 0 with infinite bounds: IPOPT's slack of a
        # free constant row has no barrier term and no residual, so the iterations are
        # those of the NLP of the selected rows alone (docs/planner.md, "Re-planning")
        g = casadi.vertcat(dynamics, final, casadi.vec(torques), active * (margins - t))
        self.nlp = {"x": w, "f": objective, "g": g, "p": p}
        self.solver = self._solver()
        self.margin_values = casadi.Function(
            "margin_values", [X, *(poses[name] for name in self.frame_names), pick],
            [margins])
        self.build_time = time.perf_counter() - started

    def _solver(self) -> casadi.Function:
        from stlmission.compiler.planning.transcribe import ipopt_options

        return casadi.nlpsol("exact_planner", "ipopt", self.nlp, {
            "print_time": False, "ipopt": ipopt_options("exact", self.options)})

    def selected_margins(self, states: np.ndarray, pose_values: dict[str, casadi.DM],
                         choices: tuple[AtomChoice, ...]) -> tuple[np.ndarray, np.ndarray]:
        """(the sample, the margin) of every row the ``choices`` select, on ``states``."""
        active, pick = selectors(self.candidates, choices)
        poses = [pose_values[name] for name in self.frame_names]
        margins = np.array(self.margin_values(states, *poses, pick)).ravel()
        return self.row_times[active > 0], margins[active > 0]

    def solve(self, request: SolveRequest, pose_values: dict[str, casadi.DM]) -> SolveResult:
        """Solve with the request's warm start, choices, floor, prefix and energy weight
        for the frame poses ``pose_values`` (name -> 12 x (N+1) rows)."""
        from stlmission.compiler.planning.transcribe import variable_bounds

        options = self.options
        N, nx, nu = self.N, self.nx, self.nu
        lbx, ubx, lbu, ubu, lbd, ubd = variable_bounds(replace(request, options=options))
        poses = [pose_values[name] for name in self.frame_names]
        active, pick = selectors(self.candidates, request.choices)
        states = request.states
        inputs = np.zeros((nu, N)) if request.inputs is None else request.inputs
        numeric = np.array(self.margin_values(states, *poses, pick)).ravel()[active > 0]
        t_init = max(float(numeric.min()) if numeric.size else request.kappa, request.kappa)
        weight = max(request.energy_weight, options.tie_break_weight)
        solver = self.solver
        started = time.perf_counter()
        out = solver(
            x0=np.concatenate([states.ravel(order="F"), inputs.ravel(order="F"), [t_init]]),
            p=np.concatenate([[weight], *(np.array(pose).ravel(order="F") for pose in poses),
                              active, pick]),
            lbx=np.concatenate([lbx.ravel(order="F"), lbu.ravel(order="F"), [request.kappa]]),
            ubx=np.concatenate([ubx.ravel(order="F"), ubu.ravel(order="F"), [np.inf]]),
            lbg=np.concatenate([lbd.ravel(order="F"), self.lower_rows,
                                np.where(active > 0, 0.0, -np.inf)]),
            ubg=np.concatenate([ubd.ravel(order="F"), self.upper_rows,
                                np.full(self.margin_count, np.inf)]))
        solve_time = time.perf_counter() - started
        stats = solver.stats()
        sol = np.array(out["x"]).ravel()
        states = sol[: nx * (N + 1)].reshape((nx, N + 1), order="F")
        inputs = sol[nx * (N + 1): nx * (N + 1) + nu * N].reshape((nu, N), order="F")
        return SolveResult(states, inputs, str(stats.get("return_status")),
                           bool(stats.get("success")), int(stats.get("iter_count", 0)),
                           0.0, solve_time, float(sol[-1]))


_BUILT: BuiltCache[ExactNlp] = BuiltCache(CACHE_SIZE)
_BUILDS = [0]  # NLPs built in this process (benchmarks count the rebuilds)


def build_count() -> int:
    """How many exact NLPs this process has built."""
    return _BUILDS[0]


def exact_nlp(mission: CompiledMission, options: PlannerOptions) -> tuple[ExactNlp, bool]:
    """The process-wide built NLP of this mission's structure, and whether it was built
    now."""
    nlp, built = _BUILT.get(structure_key(mission, options),
                            lambda: ExactNlp(mission, options))
    _BUILDS[0] += built
    return nlp, built


def pose_values(mission: CompiledMission) -> dict[str, casadi.DM]:
    """The NLP's pose parameters (name -> 12 x (N+1) rows) of the mission's frames."""
    return {name: SymbolicPose.values(pose, mission.steps + 1)
            for name, pose in mission.frame_poses().items()}


def solve(request: SolveRequest) -> SolveResult:
    """Solve an exact request on the built NLP of its structure; a request that holds
    samples after a window (`SolveRequest.held_from`) on the window's NLP."""
    started = time.perf_counter()
    nlp, built = exact_nlp(request.mission, request.options)
    poses = pose_values(request.mission)
    if request.held_from is not None:
        return solve_window(request, nlp, poses, started)
    result = nlp.solve(request, poses)
    result.build_time = nlp.build_time if built else time.perf_counter() - started \
        - result.solve_time
    return result


def solve_window(request: SolveRequest, nlp: ExactNlp, poses: dict[str, casadi.DM],
                 started: float) -> SolveResult:
    """Solve only the window between the prefix and ``request.held_from`` (`window_nlp`);
    a held tail whose margins fall below the floor is not solved (status
    "Held_Margin_Below_Floor": nothing in the window can lift them)."""
    from stlmission.compiler.planning.window_nlp import window_nlp

    j = 0 if request.prefix is None else request.prefix.steps
    free = range(j + 1, request.held_from)
    times, margins = nlp.selected_margins(request.states, poses, request.choices)
    outside = (times < free.start) | (times >= free.stop)
    held = float(margins[outside].min()) if outside.any() else float("inf")
    if held < request.kappa:
        inputs = np.zeros((nlp.nu, nlp.N)) if request.inputs is None else request.inputs
        return SolveResult(request.states, inputs, "Held_Margin_Below_Floor", False, 0,
                           0.0, 0.0, held)
    window, built = window_nlp(request.mission, request.options, len(free),
                               structure_key(request.mission, request.options))
    result = window.solve(request, poses, held)
    result.build_time = window.build_time if built else time.perf_counter() - started \
        - result.solve_time
    return result
