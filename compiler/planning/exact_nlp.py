"""The exact method's NLP built once per mission structure, vehicle, options and discrete
choices, then solved again and again (docs/planner.md, "Re-planning"): the frame poses
(per sample) and the energy weight are parameters; kappa, the start and a flown prefix
are variable bounds; a process-wide cache keeps the built NLPs."""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import replace

import casadi
import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.planning.choices import AtomChoice
from stlmission.compiler.planning.multirotor_trajectory import (
    final_rest,
    hover_stage_energy,
    nlp_dynamics,
    trajectory_energy,
)
from stlmission.compiler.planning.options import PlannerOptions
from stlmission.compiler.planning.request import SolveRequest, SolveResult
from stlmission.compiler.semantics.casadi_margins import (
    POSE_ROWS,
    SymbolicPose,
    predicate_components,
    state_signals,
)

CACHE_SIZE = 16  # built NLPs kept per process


def structure_key(mission: CompiledMission, options: PlannerOptions) -> tuple:
    """Everything that shapes the exact NLP: the formula and regions (after params), the
    frames' names, the vehicle's content, the clock and the options. Not the poses, the
    start, kappa or the energy weight: those are parameters and bounds."""
    return (mission.formula, tuple(mission.regions.items()), tuple(mission.frames),
            mission.vehicle, mission.step, mission.steps, mission.rotor_count, options)


class ExactNlp:
    """The exact method's NLP of one mission structure (`structure_key`) and one set of
    discrete choices, built once."""

    def __init__(self, mission: CompiledMission, options: PlannerOptions,
                 choices: tuple[AtomChoice, ...]):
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
        self.final_count = int(final.shape[0])
        margins = self._margins(mission, X, poses, choices)
        self.margin_count = int(margins.shape[0])
        energy = trajectory_energy(X, U, vehicle) / ((N + 1) * hover_stage_energy(vehicle))
        regular = options.input_regularisation * casadi.sumsqr(U) / N
        objective = weight * energy - t + regular
        w = casadi.vertcat(casadi.vec(X), casadi.vec(U), t)
        p = casadi.vertcat(weight, *(casadi.vec(poses[name]) for name in self.frame_names))
        g = casadi.vertcat(dynamics, final, margins - t)
        self.nlp = {"x": w, "f": objective, "g": g, "p": p}
        self.solver = self._solver()
        self.margin_values = casadi.Function(
            "margin_values", [X, *(poses[name] for name in self.frame_names)], [margins])
        self.build_time = time.perf_counter() - started

    def _solver(self) -> casadi.Function:
        from stlmission.compiler.planning.transcribe import ipopt_options

        return casadi.nlpsol("exact_planner", "ipopt", self.nlp, {
            "print_time": False, "ipopt": ipopt_options("exact", self.options)})

    def _margins(self, mission: CompiledMission, X: casadi.MX, poses: dict[str, casadi.MX],
                 choices: tuple[AtomChoice, ...]) -> casadi.MX:
        """The margin rows the choices ask (`choices.choice_margins`' rows), each atom's
        as one one-sample function of (state, poses) mapped over its times."""
        x = casadi.SX.sym("x", self.nx)
        pose_symbols = [casadi.SX.sym(f"pose_{name}", POSE_ROWS) for name in self.frame_names]
        signals = state_signals(x, mission.rotor_count, mission.force_coefficient,
                                mission.vehicle.layout)
        frames = {name: SymbolicPose(symbol)
                  for name, symbol in zip(self.frame_names, pose_symbols, strict=True)}
        blocks = []
        for choice in choices:
            negated = isinstance(choice.atom, ir.Not)
            pred = choice.atom.arg if negated else choice.atom
            rows = casadi.vertcat(*predicate_components(pred, signals, mission.regions,
                                                        frames, 1))
            rows = -rows if negated else rows
            count = int(rows.shape[0])
            times = choice.times.tolist()
            column = casadi.Function("atom_rows", [x, *pose_symbols], [rows])
            out = casadi.vec(column.map(len(times))(
                X[:, times], *(poses[name][:, times] for name in self.frame_names)))
            if negated:  # the chosen component at each time
                out = out[[i * count + int(c) for i, c in enumerate(choice.component)]]
            blocks.append(out)
        return casadi.vertcat(*blocks) if blocks else casadi.MX(0, 1)

    def solve(self, request: SolveRequest, pose_values: dict[str, casadi.DM]) -> SolveResult:
        """Solve with the request's warm start, choices, floor, prefix and energy weight
        for the frame poses ``pose_values`` (name -> 12 x (N+1) rows)."""
        from stlmission.compiler.planning.transcribe import variable_bounds

        options = self.options
        N, nx, nu = self.N, self.nx, self.nu
        lbx, ubx, lbu, ubu, lbd, ubd = variable_bounds(replace(request, options=options))
        poses = [pose_values[name] for name in self.frame_names]
        states = request.states
        inputs = np.zeros((nu, N)) if request.inputs is None else request.inputs
        numeric = np.array(self.margin_values(states, *poses)).ravel()
        t_init = max(float(numeric.min()) if numeric.size else request.kappa, request.kappa)
        weight = max(request.energy_weight, options.tie_break_weight)
        solver = self.solver
        started = time.perf_counter()
        out = solver(
            x0=np.concatenate([states.ravel(order="F"), inputs.ravel(order="F"), [t_init]]),
            p=np.concatenate([[weight], *(np.array(pose).ravel(order="F") for pose in poses)]),
            lbx=np.concatenate([lbx.ravel(order="F"), lbu.ravel(order="F"), [request.kappa]]),
            ubx=np.concatenate([ubx.ravel(order="F"), ubu.ravel(order="F"), [np.inf]]),
            lbg=np.concatenate([lbd.ravel(order="F"), np.zeros(self.final_count),
                                np.zeros(self.margin_count)]),
            ubg=np.concatenate([ubd.ravel(order="F"), np.zeros(self.final_count),
                                np.full(self.margin_count, np.inf)]))
        solve_time = time.perf_counter() - started
        stats = solver.stats()
        sol = np.array(out["x"]).ravel()
        states = sol[: nx * (N + 1)].reshape((nx, N + 1), order="F")
        inputs = sol[nx * (N + 1): nx * (N + 1) + nu * N].reshape((nu, N), order="F")
        return SolveResult(states, inputs, str(stats.get("return_status")),
                           bool(stats.get("success")), int(stats.get("iter_count", 0)),
                           0.0, solve_time, float(sol[-1]))


_BUILT: OrderedDict[tuple, ExactNlp] = OrderedDict()


def choice_key(choices: tuple[AtomChoice, ...]) -> tuple:
    """The discrete choices as a hashable key."""
    return tuple((c.atom, c.times.tobytes(), c.component.tobytes()) for c in choices)


def exact_nlp(mission: CompiledMission, options: PlannerOptions,
              choices: tuple[AtomChoice, ...]) -> tuple[ExactNlp, bool]:
    """The process-wide built NLP of this mission's structure and choices, and whether it
    was built now."""
    key = (structure_key(mission, options), choice_key(choices))
    nlp = _BUILT.get(key)
    if nlp is not None:
        _BUILT.move_to_end(key)
        return nlp, False
    if len(_BUILT) >= CACHE_SIZE:
        _BUILT.popitem(last=False)
    nlp = _BUILT[key] = ExactNlp(mission, options, choices)
    return nlp, True


def solve(request: SolveRequest) -> SolveResult:
    """Solve an exact request on the built NLP of its structure and choices."""
    started = time.perf_counter()
    nlp, built = exact_nlp(request.mission, request.options, request.choices)
    poses = {name: SymbolicPose.values(pose, nlp.N + 1)
             for name, pose in request.mission.frame_poses().items()}
    result = nlp.solve(request, poses)
    result.build_time = nlp.build_time if built else time.perf_counter() - started \
        - result.solve_time
    return result
