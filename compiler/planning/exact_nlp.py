"""The exact method's NLP built once per mission structure, vehicle and options, then
solved again and again (docs/planner.md, "Re-planning"): the frame poses (per sample), the
energy weight and the discrete choices (selectors of candidate margin rows) are
parameters; kappa, the start and a flown prefix are variable bounds; a process-wide cache
keeps the built NLPs."""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import replace

import casadi
import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.planning.candidates import (
    AtomCandidates,
    atom_candidates,
    selectors,
)
from stlmission.compiler.planning.choices import AtomChoice, atoms_of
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
        self.final_count = int(final.shape[0])
        self.candidates, pick, margins = self._margins(mission, X, poses)
        self.margin_count = int(margins.shape[0])
        # the sample each margin row reads (rows in the order of `candidates.selectors`)
        self.row_times = np.concatenate([
            c.times if c.negated else np.repeat(c.times, c.components)
            for c in self.candidates]) if self.candidates else np.zeros(0, int)
        active = casadi.MX.sym("active", self.margin_count)
        energy = trajectory_energy(X, U, vehicle) / ((N + 1) * hover_stage_energy(vehicle))
        regular = options.input_regularisation * casadi.sumsqr(U) / N
        objective = weight * energy - t + regular
        w = casadi.vertcat(casadi.vec(X), casadi.vec(U), t)
        p = casadi.vertcat(weight, *(casadi.vec(poses[name]) for name in self.frame_names),
                           active, pick)
        # an unselected row is the constant 0 with infinite bounds: IPOPT's slack of a
        # free constant row has no barrier term and no residual, so the iterations are
        # those of the NLP of the selected rows alone (docs/planner.md, "Re-planning")
        g = casadi.vertcat(dynamics, final, active * (margins - t))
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

    def _margins(self, mission: CompiledMission, X: casadi.MX, poses: dict[str, casadi.MX]
                 ) -> tuple[tuple[AtomCandidates, ...], casadi.MX, casadi.MX]:
        """(the candidate atoms, the component selector parameters, the margin of every
        candidate row): each atom's rows as one one-sample function of (state, poses[,
        component selector]) mapped over its candidate times; a negated predicate's row is
        the selected component's -margin."""
        x = casadi.SX.sym("x", self.nx)
        pose_symbols = [casadi.SX.sym(f"pose_{name}", POSE_ROWS) for name in self.frame_names]
        signals = state_signals(x, mission.rotor_count, mission.force_coefficient,
                                mission.vehicle.layout)
        frames = {name: SymbolicPose(symbol)
                  for name, symbol in zip(self.frame_names, pose_symbols, strict=True)}
        components = {}
        for atom in atoms_of(mission.formula):
            pred = atom.arg if isinstance(atom, ir.Not) else atom
            components[atom] = casadi.vertcat(*predicate_components(
                pred, signals, mission.regions, frames, 1))
        candidates = atom_candidates(mission.formula, self.N + 1,
                                     {a: int(rows.shape[0]) for a, rows in components.items()})
        pick_count = sum(c.times.size * c.components for c in candidates if c.negated)
        pick = casadi.MX.sym("pick", pick_count)
        blocks, offset = [], 0
        for cand in candidates:
            rows, times = components[cand.atom], cand.times.tolist()
            inputs = [X[:, times], *(poses[name][:, times] for name in self.frame_names)]
            if cand.negated:  # the selected component's -margin, one row per time
                chosen = casadi.SX.sym("chosen", cand.components)
                column = casadi.Function("atom_row", [x, *pose_symbols, chosen],
                                         [-casadi.dot(chosen, rows)])
                size = cand.times.size * cand.components
                inputs.append(casadi.reshape(pick[offset: offset + size], cand.components,
                                             cand.times.size))
                offset += size
            else:
                column = casadi.Function("atom_rows", [x, *pose_symbols], [rows])
            blocks.append(casadi.vec(column.map(len(times))(*inputs)))
        margins = casadi.vertcat(*blocks) if blocks else casadi.MX(0, 1)
        return candidates, pick, margins

    def held_margin(self, states: np.ndarray, pose_values: dict[str, casadi.DM],
                    choices: tuple[AtomChoice, ...], start: int) -> float:
        """The least margin the ``choices`` select at samples ``start``..N of ``states``
        (inf for none): what a solve holding that tail can reach at most."""
        active, pick = selectors(self.candidates, choices)
        held = (active > 0) & (self.row_times >= start)
        if not held.any():
            return float("inf")
        poses = [pose_values[name] for name in self.frame_names]
        margins = np.array(self.margin_values(states, *poses, pick)).ravel()
        return float(margins[held].min())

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
        final = np.zeros(self.final_count)
        if request.held_from is not None:
            hold_tail((lbx, ubx, lbu, ubu, lbd, ubd), states, inputs, request.held_from)
            final = np.full(self.final_count, np.inf)  # its states and inputs are held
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
            lbg=np.concatenate([lbd.ravel(order="F"), -final,
                                np.where(active > 0, 0.0, -np.inf)]),
            ubg=np.concatenate([ubd.ravel(order="F"), final,
                                np.full(self.margin_count, np.inf)]))
        solve_time = time.perf_counter() - started
        stats = solver.stats()
        sol = np.array(out["x"]).ravel()
        states = sol[: nx * (N + 1)].reshape((nx, N + 1), order="F")
        inputs = sol[nx * (N + 1): nx * (N + 1) + nu * N].reshape((nu, N), order="F")
        return SolveResult(states, inputs, str(stats.get("return_status")),
                           bool(stats.get("success")), int(stats.get("iter_count", 0)),
                           0.0, solve_time, float(sol[-1]))


def hold_tail(bounds: tuple[np.ndarray, ...], states: np.ndarray, inputs: np.ndarray,
              start: int) -> None:
    """Hold samples ``start``..N of ``states`` and inputs ``start``..N-1 of ``inputs`` in
    the bounds (lbx, ubx, lbu, ubu, lbd, ubd) of `transcribe.variable_bounds`, in place:
    fixed variables (IPOPT takes them out of its KKT system), and the dynamics rows wholly
    inside the held tail free (constants; the verification re-simulates the inputs). Row
    start - 1, joining the free samples to the tail, stays."""
    lbx, ubx, lbu, ubu, lbd, ubd = bounds
    lbx[:, start:] = ubx[:, start:] = states[:, start:]
    lbu[:, start:] = ubu[:, start:] = inputs[:, start:]
    lbd[:, start:], ubd[:, start:] = -np.inf, np.inf


_BUILT: OrderedDict[tuple, ExactNlp] = OrderedDict()
_BUILDS = [0]  # NLPs built in this process (benchmarks count the rebuilds)


def build_count() -> int:
    """How many exact NLPs this process has built."""
    return _BUILDS[0]


def exact_nlp(mission: CompiledMission, options: PlannerOptions) -> tuple[ExactNlp, bool]:
    """The process-wide built NLP of this mission's structure, and whether it was built
    now."""
    key = structure_key(mission, options)
    nlp = _BUILT.get(key)
    if nlp is not None:
        _BUILT.move_to_end(key)
        return nlp, False
    if len(_BUILT) >= CACHE_SIZE:
        _BUILT.popitem(last=False)
    nlp = _BUILT[key] = ExactNlp(mission, options)
    _BUILDS[0] += 1
    return nlp, True


def pose_values(mission: CompiledMission) -> dict[str, casadi.DM]:
    """The NLP's pose parameters (name -> 12 x (N+1) rows) of the mission's frames."""
    return {name: SymbolicPose.values(pose, mission.steps + 1)
            for name, pose in mission.frame_poses().items()}


def solve(request: SolveRequest) -> SolveResult:
    """Solve an exact request on the built NLP of its structure."""
    started = time.perf_counter()
    nlp, built = exact_nlp(request.mission, request.options)
    poses = pose_values(request.mission)
    result = nlp.solve(request, poses)
    result.build_time = nlp.build_time if built else time.perf_counter() - started \
        - result.solve_time
    return result
