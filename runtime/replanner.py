"""The recovery problem (paper eq. eventDrivenProblem), built once per mission, solved on
every trigger: a short horizon from the state predicted at ``t_0 = t_l + t_c`` back to the
nominal plan at the next T_g waypoint, keeping the critical margins above kappa_crit. Its
formulation, stage-wise form and solvers are described in ``docs/runtime.md``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass

import casadi
import numpy as np

from stlmission.compiler.semantics.geometry import FramePose
from stlmission.compiler.vehicles.codegen import compiled_library
from stlmission.compiler.vehicles.dynamics import continuous_dynamics, rk4_step, state_size
from stlmission.compiler.vehicles.multirotor import Vehicle
from stlmission.runtime.config import ReplannerConfig
from stlmission.runtime.monitor import CriticalSet
from stlmission.runtime.reference import Trajectory

__all__ = ["RecoveryProblem", "RecoveryResult", "reconnection_time"]


COMPILER_FLAGS = ("-O2", "-fPIC", "-shared")
QPSOL_OPTIONS: dict[str, dict] = {
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False,
             "error_on_fail": False},
    "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6,
                      "max_iter": 20000, "polish": True}, "error_on_fail": False,
             "warm_start_primal": True},
    "highs": {"highs": {"output_flag": False}, "error_on_fail": False},
    "proxqp": {"error_on_fail": False},
}


def reconnection_time(t0: float, config: ReplannerConfig) -> float:
    """The first T_g grid time at least ``min_recovery_time`` after ``t0`` [s]."""
    earliest = t0 + config.min_recovery_time
    return math.ceil(earliest / config.T_g - 1e-9) * config.T_g


@dataclass
class RecoveryResult:
    """One recovery solve: the replanned segment and how the solver fared.

    Attributes:
        trajectory: States and inputs on the recovery grid (t_0 .. t_g).
        success: The solver converged to a point satisfying the constraints.
        status: Solver return status.
        iterations: Solver iterations.
        solve_time: Wall time of the solver call [s].
        cpu_time: CPU time of this process during the solver call [s].
        t0: Recovery start [s]; t_g: reconnection time [s]; step: h [s].
        least_margin: Optimal t (least linearised margin, [m]); slack: optimal s.
    """

    trajectory: Trajectory
    success: bool
    status: str
    iterations: int
    solve_time: float
    cpu_time: float
    t0: float
    t_g: float
    step: float
    least_margin: float
    slack: float


class RecoveryProblem:
    """The recovery NLP (``docs/runtime.md``), built once.

    Args:
        vehicle: The vehicle (dynamics, force limits).
        critical: The critical predicates (their row count fixes the problem's shape).
        config: ``[replanner]`` settings.
    """

    def __init__(self, vehicle: Vehicle, critical: CriticalSet, config: ReplannerConfig):
        started = time.perf_counter()
        self.vehicle = vehicle
        self.critical = critical
        self.config = config
        N = self.N = config.N_r
        nx = self.nx = state_size(vehicle)
        nu = self.nu = vehicle.n_rotors
        R = self.rows = critical.row_count()
        nz = self.nz = nx + 2  # stage state: X_k, then t_k and s_k carried along

        xs, us, hs = casadi.SX.sym("x", nx), casadi.SX.sym("u", nu), casadi.SX.sym("h")
        fs = casadi.SX.sym("force", 3)
        # the vehicle's dynamics with a constant external force [N, world] on the CoM: it
        # only adds fs / m to the world acceleration (rows 6:9 of x_dot)
        nominal_f = continuous_dynamics(vehicle)
        push = casadi.vertcat(casadi.SX.zeros(6), fs / vehicle.mass, casadi.SX.zeros(nx - 9))
        f = casadi.Function("f_forced", [xs, us, fs], [nominal_f(xs, us) + push])
        rk4 = casadi.Function("recovery_rk4", [xs, us, hs, fs],
                              [rk4_step(lambda x, u: f(x, u, fs), xs, us, hs)])
        # stage-wise decision vector w = [z_0, U_0, z_1, U_1, ..., z_{N-1}, U_{N-1}, z_N]
        stages = casadi.MX.sym("w", nz + nu, N)
        z_last = casadi.MX.sym("zN", nz)
        Z = casadi.horzcat(stages[:nz, :], z_last)
        U = stages[nz:, :]
        X, t, s = Z[:nx, :], Z[nx, :], Z[nx + 1, :]
        P_ref = casadi.MX.sym("ref", nx, N + 1)
        P_h = casadi.MX.sym("h")
        P_force = casadi.MX.sym("force", 3)
        P_C = [casadi.MX.sym(f"C{axis}", R, N) for axis in "xyz"]
        P_d = casadi.MX.sym("d", R, N)
        P_decay = casadi.MX.sym("decay", 1, N)

        weights = config.deviation_weights
        w = np.concatenate([np.full(3, weights.position), np.full(3, weights.attitude),
                            np.full(3, weights.velocity), np.full(3, weights.angular_velocity),
                            np.full(nu, weights.rotor_force)])
        W = casadi.DM(w)
        error = X - P_ref
        deviation = casadi.sum1(casadi.sum2(W * error[:, 1:] ** 2)) / N
        terminal = casadi.sum1(W * error[:, N] ** 2) * weights.terminal
        effort = casadi.sumsqr(U / config.input_scale) / N
        objective = (config.w_r * (deviation + terminal) + config.w_u * effort - t[0]
                     + config.slack_weight * s[0])

        step = rk4.map(N)(X[:, :-1], U, casadi.repmat(P_h, 1, N), casadi.repmat(P_force, 1, N))
        gaps = Z[:, 1:] - casadi.vertcat(step, Z[nx:, :-1])  # x_{k+1} - F(x_k, u_k)
        if config.solver == "sqpmethod" and config.qpsol == "hpipm":
            gaps = -gaps  # HPIPM wants F(x_k, u_k) - x_{k+1}, fatrop the other sign
        margins = P_d + casadi.repmat(s[1:] * P_decay - t[1:], R, 1)
        for axis in range(3):
            margins = margins + P_C[axis] * casadi.repmat(X[axis, 1:], R, 1)
        # rows ordered by stage: gap 0, then (gap k, margins k) for k = 1..N-1, margins N
        g = casadi.vertcat(gaps[:, 0], casadi.vec(casadi.vertcat(gaps[:, 1:], margins[:, :-1])),
                           margins[:, -1])
        self._equality = np.concatenate(
            [np.ones(nz), np.tile(np.r_[np.ones(nz), np.zeros(R)], N - 1), np.zeros(R)]
        ).astype(bool)
        variables = casadi.vertcat(casadi.vec(stages), z_last)
        parameters = casadi.vertcat(casadi.vec(P_ref), P_h, *(casadi.vec(c) for c in P_C),
                                    casadi.vec(P_d), casadi.vec(P_decay), P_force)
        nlp = {"x": variables, "f": objective, "g": g, "p": parameters}
        self.solver, self.compiled = self._nlpsol(nlp)
        self._lbg = np.zeros(g.shape[0])
        self._ubg = np.where(self._equality, 0.0, np.inf)
        self._previous: RecoveryResult | None = None
        self.build_time = time.perf_counter() - started

    def _nlpsol(self, nlp: dict) -> tuple[casadi.Function, bool]:
        """The solver of ``nlp`` chosen by ``[replanner] solver`` with the Gauss-Newton
        Hessian, and whether its functions run as compiled C."""
        c = self.config
        x, p, f, g = nlp["x"], nlp["p"], nlp["f"], nlp["g"]
        lam_f = casadi.MX.sym("lam_f")
        lam_g = casadi.MX.sym("lam_g", g.shape[0])
        hessian = lam_f * casadi.hessian(f, x)[0]
        lagrangian = lam_f * f + casadi.dot(lam_g, g)
        symbols = _Symbols(x, p, f, g, [x, p, lam_f, lam_g], ["x", "p", "lam_f", "lam_g"],
                           hessian, lagrangian, casadi.jacobian(g, x),
                           {"N": self.N, "nx": [self.nz] * (self.N + 1),
                            "nu": [self.nu] * self.N + [0], "ng": [0] + [self.rows] * self.N})
        functions = [
            casadi.Function("nlp", [x, p], [f, g], ["x", "p"], ["f", "g"]),
            casadi.Function("nlp_grad", symbols.inputs,
                            [f, g, casadi.gradient(lagrangian, x), casadi.gradient(lagrangian, p)],
                            symbols.names, ["f", "g", "grad_gamma_x", "grad_gamma_p"])]
        extra, hess_l, options = _ORACLES[c.solver](symbols, c)
        options["print_time"] = False
        every = [*functions, *extra, hess_l]
        library = compiled_library(f"recovery_{c.solver}", lambda: every,
                                   "".join(f.serialize() for f in every), "replanner",
                                   COMPILER_FLAGS, enabled=c.compiled_dynamics)
        if library is not None:
            return casadi.nlpsol("recovery", c.solver, str(library), options), True
        if c.solver != "fatrop":  # fatrop takes no user Hessian: the exact one then
            options["hess_lag"] = hess_l
        return casadi.nlpsol("recovery", c.solver, nlp, options), False

    def forget(self) -> None:
        """Drop the previous solution, so that the next solve does not warm-start from it
        (a new flight: the last recovery belongs to another one, even when its times
        overlap)."""
        self._previous = None

    def _pack(self, Z: np.ndarray, U: np.ndarray) -> np.ndarray:
        """The stage-wise decision vector from Z (nz, N + 1) and U (nu, N)."""
        return np.concatenate([np.vstack([Z[:, :-1], U]).ravel(order="F"), Z[:, -1]])

    def _unpack(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Z (nz, N + 1) and U (nu, N) from the stage-wise decision vector."""
        nz, N = self.nz, self.N
        stages = w[: (nz + self.nu) * N].reshape((nz + self.nu, N), order="F")
        Z = np.hstack([stages[:nz], w[(nz + self.nu) * N:, None]])
        return Z, stages[nz:]

    def solve(self, x0: np.ndarray, t0: float, nominal: Trajectory,
              frames: Mapping[str, FramePose], kappa_crit: float,
              force: np.ndarray | None = None) -> RecoveryResult:
        """Solves one recovery.

        Args:
            x0: Predicted state at t0 (paper state).
            t0: Recovery start [s] (t_l + t_c).
            nominal: The nominal plan x* (sampled on the recovery grid).
            frames: Frame poses (the worker's current pose) for the critical regions.
            kappa_crit: Required margin [m].
            force: External force [N, world] assumed constant over the horizon (the
                controller's estimate at the trigger); default none.

        Returns:
            The result; ``success`` is False when the solver failed or ran out of time.
        """
        c = self.config
        N, nx, nu, R = self.N, self.nx, self.nu, self.rows
        t_g = reconnection_time(t0, c)
        h = (t_g - t0) / N
        times = t0 + h * np.arange(N + 1)
        reference = np.array([nominal.sample(float(t))[0] for t in times])
        ref_inputs = np.array([nominal.sample(float(t))[1] for t in times[:-1]])
        x0 = np.array(x0, dtype=float)
        force_world = np.zeros(3) if force is None else np.asarray(force, dtype=float)
        # align the heading with the reference's unwrapped yaw
        x0[5] += 2.0 * math.pi * round((reference[0, 5] - x0[5]) / (2.0 * math.pi))
        # the fixed x0 may sit a hair outside the force bounds after saturation
        x0[12:] = np.clip(x0[12:], self.vehicle.force_min, self.vehicle.force_max)

        C = np.empty((3, R, N))
        d = np.empty((R, N))
        for k in range(1, N + 1):
            blend = x0[0:3] + (k / N) * (reference[k, 0:3] - x0[0:3])
            rows_c, rows_d = self.critical.linear_rows(blend, frames)
            C[:, :, k - 1] = rows_c.T
            d[:, k - 1] = rows_d
        decay = np.maximum(0.0, 1.0 - h * np.arange(1, N + 1) / c.margin_ramp_time)

        guess_X, guess_U = self._guess(x0, times, reference, ref_inputs,
                                       bool(np.any(force_world)))
        margin0 = float(np.min(C[:, :, 0].T @ guess_X[0:3, 1] + d[:, 0]))
        guess_Z = np.vstack([guess_X, np.full((1, N + 1), min(kappa_crit, margin0)),
                             np.full((1, N + 1), max(0.0, kappa_crit - margin0))])
        guess = self._pack(guess_Z, guess_U)

        lb_Z = np.full((self.nz, N + 1), -np.inf)
        ub_Z = np.full((self.nz, N + 1), np.inf)
        lb_Z[:nx, 0] = ub_Z[:nx, 0] = x0
        lb_Z[12:nx, 1:] = self.vehicle.force_min
        ub_Z[12:nx, 1:] = self.vehicle.force_max
        # a vehicle leaning into a gust may already be tilted beyond tilt_limit: it may
        # stay as tilted as it starts (per axis), not more
        tilt = np.maximum(c.tilt_limit, np.abs(x0[3:5]))
        lb_Z[3:5, 1:] = -tilt[:, None]
        ub_Z[3:5, 1:] = tilt[:, None]
        lb_Z[nx, 0] = kappa_crit  # t_k = t_0 and s_k = s_0 through the stage "dynamics"
        lb_Z[nx + 1, 0] = 0.0
        free_U = np.full((nu, N), np.inf)
        lbx, ubx = self._pack(lb_Z, -free_U), self._pack(ub_Z, free_U)
        parameters = np.concatenate([reference.T.ravel(order="F"), [h],
                                     *(C[axis].ravel(order="F") for axis in range(3)),
                                     d.ravel(order="F"), decay, force_world])

        started, cpu_started = time.perf_counter(), time.process_time()
        out = self.solver(x0=guess, lbx=lbx, ubx=ubx, lbg=self._lbg, ubg=self._ubg,
                          p=parameters)
        solve_time = time.perf_counter() - started
        cpu_time = time.process_time() - cpu_started
        stats = self.solver.stats()
        Z, U = self._unpack(np.array(out["x"]).ravel())
        X = Z[:nx]
        status = str(stats.get("return_status", stats.get("unified_return_status", "")))
        success = bool(stats.get("success", False))
        inputs = np.vstack([U.T, U.T[-1:]])
        result = RecoveryResult(Trajectory(times, X.T, inputs), success, status,
                                int(stats.get("iter_count", 0)), solve_time, cpu_time, t0, t_g, h,
                                float(Z[nx, 0]), float(Z[nx + 1, 0]))
        if success:
            self._previous = result
        return result

    def _guess(self, x0: np.ndarray, times: np.ndarray, reference: np.ndarray,
               ref_inputs: np.ndarray, forced: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Warm start: the previous solution where it overlaps the new grid (offset to start
        at x0), else the reference offset by the initial error decaying to zero. Under an
        external force (``forced``) the roll, pitch and rotor-force offsets are kept
        instead of decaying: x0 already leans into the force, and so must the whole
        recovery (this halves the SQP iterations of a strong gust's recovery)."""
        N = self.N
        fade = np.tile((1.0 - np.arange(N + 1) / N)[:, None], (1, self.nx))
        if forced:
            fade[:, 3:5] = 1.0
            fade[:, 12:] = 1.0
        previous = self._previous
        if previous is not None and previous.t0 < times[0] < previous.t_g:
            shifted = np.array([previous.trajectory.sample(float(t))[0] for t in times])
            inside = times <= previous.t_g
            X = np.where(inside[:, None], shifted, reference)
            X = X + fade * (x0 - X[0])
        else:
            X = reference + fade * (x0 - reference[0])
        X[0] = x0
        X[:, 12:] = np.clip(X[:, 12:], self.vehicle.force_min, self.vehicle.force_max)
        return X.T, ref_inputs.T


@dataclass(frozen=True)
class _Symbols:
    """The recovery NLP's expressions from which each solver's oracle functions are built."""

    x: casadi.MX
    p: casadi.MX
    f: casadi.MX
    g: casadi.MX
    inputs: list
    names: list[str]
    hessian: casadi.MX  # Gauss-Newton: lam_f times the objective's Hessian
    lagrangian: casadi.MX
    jac_g: casadi.MX
    structure: dict


Oracle = tuple[list[casadi.Function], casadi.Function, dict]


def _sqpmethod_oracle(s: _Symbols, c: ReplannerConfig) -> Oracle:
    """SQP: the functions sqpmethod asks for, and its QP solver's options (HPIPM gets the
    stage structure)."""
    x, p, f, g = s.x, s.p, s.f, s.g
    hess_l = casadi.Function("nlp_hess_l", s.inputs, [s.hessian], s.names, ["hess_gamma_x_x"])
    functions = [
        casadi.Function("nlp_fg", [x, p], [f, g], ["x", "p"], ["f", "g"]),
        casadi.Function("nlp_jac_fg", [x, p], [f, casadi.gradient(f, x), g, s.jac_g],
                        ["x", "p"], ["f", "grad_f_x", "g", "jac_g_x"])]
    qpsol_options = dict(QPSOL_OPTIONS.get(c.qpsol, {}))
    if c.qpsol == "hpipm":
        hpipm = dict(c.hpipm)
        qpsol_options = {"error_on_fail": False, **s.structure,
                         "inf": hpipm.pop("inf", 1e8), "hpipm": hpipm}
    options: dict = {"print_header": False, "print_iteration": False,
                     "print_status": False, "qpsol": c.qpsol, "max_iter": c.max_iter,
                     "qpsol_options": qpsol_options, "error_on_fail": False,
                     **dict(c.sqpmethod)}
    return functions, hess_l, options


def _interior_functions(s: _Symbols, grad_f: casadi.Function) -> list[casadi.Function]:
    """The functions an interior point plugin (fatrop, ipopt) asks for besides the Hessian."""
    x, p, g = s.x, s.p, s.g
    return [casadi.Function("nlp_f", [x, p], [s.f], ["x", "p"], ["f"]),
            casadi.Function("nlp_g", [x, p], [g], ["x", "p"], ["g"]),
            grad_f,
            casadi.Function("nlp_jac_g", [x, p], [g, s.jac_g], ["x", "p"], ["g", "jac_g_x"])]


def _fatrop_oracle(s: _Symbols, c: ReplannerConfig) -> Oracle:
    """fatrop reads the Lagrangian's gradient and the full Hessian from nlp_hess_l."""
    hess_l = casadi.Function("nlp_hess_l", s.inputs,
                             [casadi.gradient(s.lagrangian, s.x), s.hessian],
                             s.names, ["grad_gamma_x", "hess_gamma_x_x"])
    grad_f = casadi.Function("nlp_grad_f", [s.x, s.p], [casadi.gradient(s.f, s.x)],
                             ["x", "p"], ["grad_f_x"])
    options = {"structure_detection": "manual", **s.structure,
               "fatrop": {"print_level": 0, "max_iter": c.max_iter, **dict(c.fatrop)}}
    return _interior_functions(s, grad_f), hess_l, options


def _ipopt_oracle(s: _Symbols, c: ReplannerConfig) -> Oracle:
    """IPOPT reads the upper triangle of the Hessian; its wall time is the budget t_c."""
    hess_l = casadi.Function("nlp_hess_l", s.inputs, [casadi.triu(s.hessian)], s.names,
                             ["triu_hess_gamma_x_x"])
    grad_f = casadi.Function("nlp_grad_f", [s.x, s.p], [s.f, casadi.gradient(s.f, s.x)],
                             ["x", "p"], ["f", "grad_f_x"])
    options = {"ipopt": {"print_level": 0, "sb": "yes", "mumps_pivot_order": 0,
                         "max_iter": c.max_iter, "max_wall_time": c.t_c, **dict(c.ipopt)}}
    return _interior_functions(s, grad_f), hess_l, options


# the oracle of each solver plugin of ``[replanner] solver`` (`config.SOLVERS`)
_ORACLES = {"sqpmethod": _sqpmethod_oracle, "fatrop": _fatrop_oracle, "ipopt": _ipopt_oracle}
