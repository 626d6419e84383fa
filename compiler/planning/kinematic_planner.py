"""The planner's view of a kinematic vehicle (integrators, unicycle): the MILP on its exact
model or a smooth NLP as warm start, and its own NLP (docs/planner.md). Variables are
CasADi SX: these problems are small (tens of steps, a few states)."""

from __future__ import annotations

import time

import casadi
import numpy as np
import pandas as pd

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.planning.choices import Guess, choice_margins, sliced_components
from stlmission.compiler.planning.options import PlannerOptions
from stlmission.compiler.planning.request import SolveRequest, SolveResult
from stlmission.compiler.semantics.smooth_casadi import SmoothRobustness, hold
from stlmission.compiler.vehicles.kinematic import KinematicVehicle
from stlmission.compiler.walk import formula_horizon

IPOPT_OPTIONS = {"print_level": 0, "sb": "yes", "mumps_pivot_order": 0}


class KinematicModel:
    """A `model.PlanningModel` of a kinematic vehicle's mission (``smoothing``: the
    smooth NLP's that warm-starts a vehicle without a MILP)."""

    def __init__(self, mission: CompiledMission, options: PlannerOptions, smoothing: float):
        self.mission = mission
        self.options = options
        self.smoothing = smoothing
        self.vehicle: KinematicVehicle = mission.vehicle
        start = mission.start
        self.x0 = self.vehicle.start_state(start.position, start.rpy[2])
        self.step = mission.step
        self.steps = mission.steps

    # -- warm start -----------------------------------------------------------------------
    def guess(self) -> Guess:
        if self.vehicle.linear:
            # highspy loads only when a MILP runs
            from stlmission.compiler.planning.kinematic_milp import linear_vehicle_guess

            found = linear_vehicle_guess(self.mission, self.vehicle, self.x0, self.step,
                                         self.steps, self.options.exact_milp_time_limit,
                                         node_limit=self.options.milp_node_limit)
            if found is not None:
                return found
        rest = np.zeros((self.vehicle.nu, self.steps))
        states = self.vehicle.rollout(self.x0, rest, self.step)
        smooth = self.solve(SolveRequest(self.mission, "smooth", 0.0, -np.inf, self.smoothing,
                                         states, rest, options=self.options))
        return Guess(smooth.states, "smooth NLP on the vehicle's model", inputs=smooth.inputs)

    # -- the NLP --------------------------------------------------------------------------
    def solve(self, request: SolveRequest) -> SolveResult:
        """Build and solve one NLP (``exact`` needs ``choices``)."""
        started = time.perf_counter()
        method, kappa, guess_states = request.method, request.kappa, request.states
        v, m = self.vehicle, self.mission
        N = self.steps
        X = casadi.SX.sym("X", v.nx, N + 1)
        U = casadi.SX.sym("U", v.nu, N)
        lbx = [np.repeat(v.state_lower[:, None], N + 1, 1), np.repeat(v.input_lower[:, None], N, 1)]
        ubx = [np.repeat(v.state_upper[:, None], N + 1, 1), np.repeat(v.input_upper[:, None], N, 1)]
        lbx[0][:, 0] = ubx[0][:, 0] = self.x0
        variables = [casadi.vec(X), casadi.vec(U)]
        lbx = [b.ravel(order="F") for b in lbx]
        ubx = [b.ravel(order="F") for b in ubx]
        inputs0 = np.zeros((v.nu, N)) if request.inputs is None else request.inputs
        init = [guess_states.ravel(order="F"), inputs0.ravel(order="F")]
        g = [casadi.vec(v.step(X[:, :-1], U, self.step) - X[:, 1:])]
        lbg, ubg = [np.zeros(v.nx * N)], [np.zeros(v.nx * N)]
        signals = v.signals(X, U)
        regions = m.regions
        frames = self.mission.frame_poses()
        energy = v.energy(X, U)
        if method == "exact":
            t = casadi.SX.sym("t")
            variables.append(t)
            lbx.append(np.array([kappa]))
            ubx.append(np.array([np.inf]))
            stacked = choice_margins(list(request.choices),
                                     sliced_components(signals, regions, frames, N + 1))
            g.append(stacked - t)
            lbg.append(np.zeros(stacked.shape[0]))
            ubg.append(np.full(stacked.shape[0], np.inf))
            numeric = casadi.Function("margins", [X, U], [stacked])(guess_states, inputs0)
            init.append(np.array([max(float(np.array(numeric).min()), kappa)]))
            rho = t
        else:
            pad = max(0, formula_horizon(self.mission.formula, 1.0) - N)
            walk = SmoothRobustness(hold(signals, pad), regions, frames, request.smoothing)
            rho = walk.formula(self.mission.formula)[0, 0]
            g.append(rho)
            lbg.append(np.array([kappa]))
            ubg.append(np.array([np.inf]))
        # w = 0 leaves a plateau of equally robust plans; a tiny energy weight picks a calm one
        tie_break = self.options.kinematic_tie_break_weight
        objective = max(request.energy_weight, tie_break) * energy - rho
        w = casadi.vertcat(*variables)
        solver = casadi.nlpsol("kinematic", "ipopt", {"x": w, "f": objective,
                                                      "g": casadi.vertcat(*g)},
                               {"print_time": False, "ipopt": {
                                   **IPOPT_OPTIONS, "max_iter": self.options.max_iter}})
        build = time.perf_counter() - started
        started = time.perf_counter()
        out = solver(x0=np.concatenate(init), lbx=np.concatenate(lbx),
                     ubx=np.concatenate(ubx), lbg=np.concatenate(lbg),
                     ubg=np.concatenate(ubg))
        elapsed = time.perf_counter() - started
        stats = solver.stats()
        sol = np.array(out["x"]).ravel()
        states = sol[: v.nx * (N + 1)].reshape((v.nx, N + 1), order="F")
        inputs = sol[v.nx * (N + 1): v.nx * (N + 1) + v.nu * N].reshape((v.nu, N), order="F")
        value = float(casadi.Function("rho", [w], [rho])(sol))
        return SolveResult(states, inputs, str(stats.get("return_status")),
                           bool(stats.get("success")), int(stats.get("iter_count", 0)), build,
                           elapsed, value)

    # -- tables and verification ----------------------------------------------------------
    verify_substeps = 0  # a kinematic vehicle is its discrete model: nothing to refine

    def simulate(self, inputs: np.ndarray, prefix: np.ndarray | None = None,
                 substeps: int | None = None) -> np.ndarray:
        if prefix is None:
            return self.vehicle.rollout(self.x0, inputs, self.step)
        j = prefix.shape[1] - 1
        rest = self.vehicle.rollout(prefix[:, j], inputs[:, j:], self.step)
        return np.column_stack([prefix, rest[:, 1:]])

    def zero_inputs(self) -> np.ndarray:
        return np.zeros((self.vehicle.nu, self.steps))

    def choice_signals(self, states: np.ndarray, inputs: np.ndarray) -> dict:
        return self.vehicle.signals(casadi.DM(states), casadi.DM(inputs))

    def table(self, states: np.ndarray, inputs: np.ndarray) -> pd.DataFrame:
        """Trajectory columns: t, the state's and the input's (u_N = 0)."""
        v = self.vehicle
        table = {"t": np.arange(states.shape[1]) * self.step}
        table.update({name: states[i] for i, name in enumerate(v.state_columns)})
        padded = np.hstack([inputs, np.zeros((v.nu, 1))])
        table.update({name: padded[i] for i, name in enumerate(v.input_columns)})
        return pd.DataFrame(table)

    def limit_excess(self, states: np.ndarray, inputs: np.ndarray,
                     planned_from: int) -> list[str]:
        return []  # the verified states are the NLP's, within its bounds

    def summary(self, states: np.ndarray, inputs: np.ndarray) -> dict[str, float]:
        """Energy (quadratic cost), peak speed [m/s], path length [m]; no rotors."""
        d = self.vehicle.dimension
        steps = np.diff(states[:d], axis=1)
        return {"energy": self.vehicle.energy(states, inputs),
                "energy_normalised": float("nan"), "peak_rotor_speed": float("nan"),
                "peak_speed": float(self.vehicle.speeds(states, inputs).max()),
                "path_length": float(np.linalg.norm(steps, axis=0).sum())}
