"""A windowed re-plan's NLP (docs/planner.md, "Re-planning"): only the L samples of a
window after the flown prefix are free, the samples before it and after it are held (the
prefix, and the old plan carried with the moved frame); built once per mission structure,
options and window length, wherever the window starts, and solved again and again."""

from __future__ import annotations

import time
from dataclasses import replace

import casadi
import numpy as np

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.planning.built_cache import BuiltCache
from stlmission.compiler.planning.candidate_margins import margin_rows
from stlmission.compiler.planning.candidates import AtomCandidates, selectors
from stlmission.compiler.planning.choices import AtomChoice
from stlmission.compiler.planning.multirotor_trajectory import (
    effort_limits,
    joint_torques,
    nlp_dynamics,
    normalised_energy,
    regularisation,
)
from stlmission.compiler.planning.options import PlannerOptions
from stlmission.compiler.planning.request import SolveRequest, SolveResult
from stlmission.compiler.semantics.casadi_margins import POSE_ROWS

CACHE_SIZE = 8  # built window NLPs kept per process


class WindowNlp:
    """The NLP of L free samples j+1..j+L between the prefix's last state x_j and the
    first held state x_{j+L+1}: the L+1 dynamics steps joining them, every atom's margin
    rows at every free sample (the choices select them: `candidates.selectors`), the
    epigraph t between the floor and the least margin of the held samples, and the
    window's share of the energy term (normalised as in `exact_nlp`, so the weights mean
    the same)."""

    def __init__(self, mission: CompiledMission, options: PlannerOptions, steps: int):
        started = time.perf_counter()
        self.options, self.steps = options, steps
        vehicle = mission.vehicle
        N, nx, nu = mission.steps, vehicle.layout.state_size, vehicle.layout.input_size
        self.nx, self.nu = nx, nu
        self.frame_names = tuple(mission.frames)
        X = casadi.MX.sym("X", nx, steps + 2)  # x_j, the free samples, the first held
        U = casadi.MX.sym("U", nu, steps + 1)
        t = casadi.MX.sym("t")
        weight = casadi.MX.sym("w")
        poses = {name: casadi.MX.sym(f"pose_{name}", POSE_ROWS, steps)
                 for name in self.frame_names}
        F = nlp_dynamics(vehicle, mission.step, options.nlp_substeps, options.compile)
        # serial: on the window's 31 steps the threads' hand-offs cost more than they
        # share (option threads is for the whole horizon's NLP)
        dynamics = casadi.vec(F.map(steps + 1)(X[:, :-1], U) - X[:, 1:])
        free = X[:, 1: steps + 1]
        S = casadi.MX.sym("S", nx, steps)  # the free samples, for the margins' function
        self.candidates, pick, margins = margin_rows(
            mission, self.frame_names, S, poses,
            lambda counts: tuple(AtomCandidates(atom, np.arange(steps), count)
                                 for atom, count in counts.items()))
        self.margin_count = int(margins.shape[0])
        self.margin_values = casadi.Function(
            "window_margin_values", [S, *(poses[name] for name in self.frame_names), pick],
            [margins])
        margins = self.margin_values(free, *(poses[name] for name in self.frame_names), pick)
        active = casadi.MX.sym("active", self.margin_count)
        torques = joint_torques(vehicle, X, U, options.compile)
        self.effort_lower, self.effort_upper = effort_limits(vehicle, steps + 1)
        energy = normalised_energy(free, torques, vehicle, N)
        regular = regularisation(vehicle.layout, free, U, options, N)
        objective = weight * energy - t + regular
        nlp = {"x": casadi.vertcat(casadi.vec(X), casadi.vec(U), t), "f": objective,
               "g": casadi.vertcat(dynamics, casadi.vec(torques), active * (margins - t)),
               "p": casadi.vertcat(weight, *(casadi.vec(poses[name])
                                             for name in self.frame_names), active, pick)}
        from stlmission.compiler.planning.transcribe import ipopt_options

        self.solver = casadi.nlpsol("window_planner", "ipopt", nlp, {
            "print_time": False, "ipopt": ipopt_options("exact", options)})
        self.build_time = time.perf_counter() - started

    def solve(self, request: SolveRequest, pose_values: dict[str, casadi.DM],
              held_margin: float) -> SolveResult:
        """Solve the request's window (samples j+1..held_from-1) from its warm start, for
        the frame poses ``pose_values`` (name -> 12 x (N+1) rows), with t at most
        ``held_margin`` (the least margin the choices select on the held samples)."""
        from stlmission.compiler.planning.transcribe import variable_bounds

        j = 0 if request.prefix is None else request.prefix.steps
        held = request.held_from
        if held is None or held - j - 1 != self.steps:
            raise ValueError(f"a window NLP of {self.steps} samples cannot solve samples "
                             f"{j + 1}..{held}")
        lbx, ubx, lbu, ubu, _, _ = variable_bounds(replace(request, options=self.options))
        states = request.states
        inputs = np.zeros((self.nu, states.shape[1] - 1)) if request.inputs is None \
            else request.inputs
        lbx, ubx = lbx[:, j: held + 1].copy(), ubx[:, j: held + 1].copy()
        lbx[:, -1] = ubx[:, -1] = states[:, held]  # x_j is the prefix's already
        poses = [np.array(pose_values[name])[:, j + 1: held] for name in self.frame_names]
        active, pick = selectors(self.candidates, window_choices(request.choices, j, held))
        numeric = np.array(self.margin_values(states[:, j + 1: held], *poses, pick)).ravel()
        numeric = numeric[active > 0]
        reach = min(float(numeric.min()) if numeric.size else held_margin, held_margin)
        t_init = min(max(reach, request.kappa), held_margin)
        weight = max(request.energy_weight, self.options.tie_break_weight)
        started = time.perf_counter()
        out = self.solver(
            x0=np.concatenate([states[:, j: held + 1].ravel(order="F"),
                               inputs[:, j: held].ravel(order="F"), [t_init]]),
            p=np.concatenate([[weight], *(pose.ravel(order="F") for pose in poses),
                              active, pick]),
            lbx=np.concatenate([lbx.ravel(order="F"), lbu[:, j: held].ravel(order="F"),
                                [request.kappa]]),
            ubx=np.concatenate([ubx.ravel(order="F"), ubu[:, j: held].ravel(order="F"),
                                [held_margin]]),
            lbg=np.concatenate([np.zeros(self.nx * (self.steps + 1)), self.effort_lower,
                                np.where(active > 0, 0.0, -np.inf)]),
            ubg=np.concatenate([np.zeros(self.nx * (self.steps + 1)), self.effort_upper,
                                np.full(self.margin_count, np.inf)]))
        solve_time = time.perf_counter() - started
        stats = self.solver.stats()
        sol = np.array(out["x"]).ravel()
        size = self.nx * (self.steps + 2)
        solved_states, solved_inputs = states.copy(), inputs.copy()
        solved_states[:, j: held + 1] = sol[:size].reshape((self.nx, -1), order="F")
        solved_inputs[:, j: held] = sol[size: size + self.nu * (self.steps + 1)].reshape(
            (self.nu, -1), order="F")
        return SolveResult(solved_states, solved_inputs, str(stats.get("return_status")),
                           bool(stats.get("success")), int(stats.get("iter_count", 0)),
                           0.0, solve_time, float(sol[-1]))


def window_choices(choices: tuple[AtomChoice, ...], start: int, held: int
                   ) -> tuple[AtomChoice, ...]:
    """The choices at the free samples start+1..held-1, their times counted from start+1."""
    out = []
    for choice in choices:
        inside = (choice.times > start) & (choice.times < held)
        if inside.any():
            out.append(AtomChoice(choice.atom, choice.times[inside] - start - 1,
                                  choice.component[inside]))
    return tuple(out)


_BUILT: BuiltCache[WindowNlp] = BuiltCache(CACHE_SIZE)


def window_nlp(mission: CompiledMission, options: PlannerOptions, steps: int,
               structure: tuple) -> tuple[WindowNlp, bool]:
    """The process-wide built window NLP of ``steps`` free samples for this mission
    ``structure`` (`exact_nlp.structure_key`), and whether it was built now."""
    return _BUILT.get((structure, steps), lambda: WindowNlp(mission, options, steps))
