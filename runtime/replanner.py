"""The recovery problem (paper eq. eventDrivenProblem), built once per mission, solved on
every trigger.

Horizon. A trigger at t_l starts the recovery at ``t_0 = t_l + t_c`` from the state
predicted there (the caller predicts it). The reconnection waypoint is the first time on the
T_g grid (``g T_g``, g = 0, 1, ...) at least ``min_recovery_time`` after t_0; the paper's
"next waypoint" with a floor so that the recovery never has to cover a metre in a tenth of a
second. The N_r steps split ``[t_0, t_g]`` evenly: ``h = (t_g - t_0) / N_r`` [s] is a
parameter of the problem (RK4 of ``compiler.dynamics.continuous_dynamics`` with step h),
so one built problem serves every trigger.

Problem (decision variables X (nx, N_r + 1), U (nu, N_r), t, s)::

    min   w_r [ mean_k |X_k - X*_k|^2_W + terminal |X_N - X*_N|^2_W ]
          + w_u mean_k |U_k / input_scale|^2 - t + slack_weight s
    s.t.  X_0 = x_0,  X_{k+1} = RK4(X_k, U_k, h),
          C_k p_k + d_k + s decay_k >= t  (k = 1..N_r),   t >= kappa_crit,   s >= 0,
          force_min <= xi_k <= force_max,   |roll|, |pitch| <= tilt_limit.

``|.|^2_W`` weighs position, attitude, velocity, angular velocity and rotor forces by
``[replanner.deviation_weights]`` (the paper writes an unweighted norm of the whole state,
whose parts have different units; we use the squared, weighted norm). ``-t`` is the paper's
``-rho_hat_crit`` term: t is the least margin over the horizon. The rows ``C_k p + d_k``
are `CriticalSet.linear_rows` at the frame poses of t_0 with the discrete choice (which face
of each avoided box to stay beyond) fixed per step from the straight blend between the
current position and the nominal one, ``q_k = p_0 + (k / N_r)(p*_k - p_0)``; with it fixed,
every margin is linear in p and ``C_k p_k + d_k >= kappa`` implies ``rho_hat_crit(p_k) >=
kappa``. ``decay_k = max(0, 1 - k h / margin_ramp_time)`` lets a recovery that *starts*
below kappa_crit (a trigger on rho_hat fires below it by definition) climb back linearly
within ``margin_ramp_time``; from then on the margin holds exactly. When the start is safe,
s = 0 at the optimum and every step keeps rho_hat_crit >= kappa_crit.

Solver: IPOPT (MUMPS, pivot order AMD, ``max_wall_time = t_c``) or ``sqpmethod`` with
``qrqp``, chosen by ``[replanner] solver``. Each solve is warm-started from the previous
solution shifted onto the new grid when there is one, else from the reference offset by
the initial error, decaying to zero at the reconnection.
"""

from __future__ import annotations

import hashlib
import math
import os
import subprocess
import tempfile
import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import casadi
import numpy as np

from stlmission.compiler.dynamics import continuous_dynamics, state_size
from stlmission.compiler.geometry import FramePose
from stlmission.compiler.vehicle import Vehicle

from .config import ReplannerConfig
from .monitor import CriticalSet
from .reference import Trajectory

__all__ = ["RecoveryProblem", "RecoveryResult", "reconnection_time"]


QPSOL_OPTIONS: dict[str, dict] = {
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False,
             "error_on_fail": False},
    "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6,
                      "max_iter": 20000, "polish": True}, "error_on_fail": False,
             "warm_start_primal": True},
    "highs": {"highs": {"output_flag": False}, "error_on_fail": False},
    "proxqp": {"error_on_fail": False},
}


def cache_directory() -> Path:
    """Where compiled recovery dynamics are cached: ``$STLMISSION_CACHE/replanner``, else
    ``~/.cache/stlmission/replanner``."""
    root = os.environ.get("STLMISSION_CACHE")
    base = Path(root) if root else Path.home() / ".cache" / "stlmission"
    return base / "replanner"


def compiled_function(function: casadi.Function) -> casadi.Function | None:
    """``function`` and its Jacobian as generated C, compiled once with the system C
    compiler and cached on disk by the hash of the source; None (with a warning) when no
    compiler works, and the caller keeps the SX function."""
    directory = cache_directory()
    try:
        directory.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=directory) as scratch:
            generator = casadi.CodeGenerator(f"{function.name()}.c")
            generator.add(function)
            generator.add(function.jacobian())
            source_path = Path(scratch) / f"{function.name()}.c"
            previous = os.getcwd()
            os.chdir(scratch)  # CodeGenerator writes into the working directory
            try:
                generator.generate()
            finally:
                os.chdir(previous)
            digest = hashlib.sha256(source_path.read_bytes()).hexdigest()[:16]
            library = directory / f"{function.name()}_{digest}.so"
            if not library.exists():
                compiler = os.environ.get("CC", "gcc")
                built = Path(scratch) / library.name
                subprocess.run([compiler, "-O2", "-fPIC", "-shared", str(source_path), "-o",
                                str(built)], check=True, capture_output=True)
                os.replace(built, library)
        return casadi.external(function.name(), str(library))
    except (OSError, subprocess.CalledProcessError, RuntimeError) as error:
        warnings.warn(f"recovery dynamics not compiled ({error}); using CasADi's virtual "
                      "machine, which is slower", RuntimeWarning, stacklevel=2)
        return None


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
        t0: Recovery start [s]; t_g: reconnection time [s]; step: h [s].
        least_margin: Optimal t (least linearised margin, [m]); slack: optimal s.
    """

    trajectory: Trajectory
    success: bool
    status: str
    iterations: int
    solve_time: float
    t0: float
    t_g: float
    step: float
    least_margin: float
    slack: float


class RecoveryProblem:
    """The recovery NLP of the module docstring, built once.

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

        f = continuous_dynamics(vehicle)
        xs, us, hs = casadi.SX.sym("x", nx), casadi.SX.sym("u", nu), casadi.SX.sym("h")
        k1 = f(xs, us)
        k2 = f(xs + hs / 2 * k1, us)
        k3 = f(xs + hs / 2 * k2, us)
        k4 = f(xs + hs * k3, us)
        rk4 = casadi.Function("recovery_rk4", [xs, us, hs],
                              [xs + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
        self.compiled = False
        if config.compiled_dynamics:
            compiled = compiled_function(rk4)
            if compiled is not None:
                rk4, self.compiled = compiled, True

        X = casadi.MX.sym("X", nx, N + 1)
        U = casadi.MX.sym("U", nu, N)
        t = casadi.MX.sym("t")
        s = casadi.MX.sym("s")
        P_ref = casadi.MX.sym("ref", nx, N + 1)
        P_h = casadi.MX.sym("h")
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
        objective = (config.w_r * (deviation + terminal) + config.w_u * effort - t
                     + config.slack_weight * s)

        dynamics = rk4.map(N)(X[:, :-1], U, casadi.repmat(P_h, 1, N)) - X[:, 1:]
        margins = P_d + casadi.repmat(s * P_decay - t, R, 1)
        for axis in range(3):
            margins = margins + P_C[axis] * casadi.repmat(X[axis, 1:], R, 1)
        g = casadi.vertcat(casadi.vec(dynamics), casadi.vec(margins))
        self._n_dyn = nx * N
        self._n_margin = R * N
        variables = casadi.vertcat(casadi.vec(X), casadi.vec(U), t, s)
        parameters = casadi.vertcat(casadi.vec(P_ref), P_h, *(casadi.vec(c) for c in P_C),
                                    casadi.vec(P_d), casadi.vec(P_decay))
        nlp = {"x": variables, "f": objective, "g": g, "p": parameters}
        # Gauss-Newton Hessian: the objective's (constant) Hessian, the constraints'
        # curvature ignored; the dynamics over one short step are nearly linear.
        lam_f = casadi.MX.sym("lam_f")
        lam_g = casadi.MX.sym("lam_g", g.shape[0])
        hessian = casadi.triu(casadi.hessian(objective, variables)[0])
        hess_lag = casadi.Function("nlp_hess_l", [variables, parameters, lam_f, lam_g],
                                   [lam_f * hessian], ["x", "p", "lam_f", "lam_g"],
                                   ["hess_gamma_x_x"])
        if config.solver == "ipopt":
            options = {"print_time": False, "expand": False, "hess_lag": hess_lag, "ipopt": {
                "print_level": 0, "sb": "yes", "mumps_pivot_order": 0,
                "max_iter": config.max_iter, "max_wall_time": config.t_c,
                **dict(config.ipopt)}}
        else:
            options = {"print_time": False, "expand": False, "hess_lag": hess_lag,
                       "print_header": False, "print_iteration": False, "print_status": False,
                       "qpsol": config.qpsol, "max_iter": config.max_iter,
                       "qpsol_options": QPSOL_OPTIONS.get(config.qpsol, {}),
                       "error_on_fail": False}
        self.solver = casadi.nlpsol("recovery", config.solver, nlp, options)
        self._lbg = np.concatenate([np.zeros(self._n_dyn), np.zeros(self._n_margin)])
        self._ubg = np.concatenate([np.zeros(self._n_dyn), np.full(self._n_margin, np.inf)])
        self._previous: RecoveryResult | None = None
        self.build_time = time.perf_counter() - started

    def set_budget(self, seconds: float) -> None:
        """Rebuilds the solver with a new wall-time budget [s] (tests use a tiny one)."""
        if seconds != self.config.t_c:
            import dataclasses

            self.__init__(self.vehicle, self.critical,  # type: ignore[misc]
                          dataclasses.replace(self.config, t_c=seconds))

    def solve(self, x0: np.ndarray, t0: float, nominal: Trajectory,
              frames: Mapping[str, FramePose], kappa_crit: float) -> RecoveryResult:
        """Solves one recovery.

        Args:
            x0: Predicted state at t0 (paper state).
            t0: Recovery start [s] (t_l + t_c).
            nominal: The nominal plan x* (sampled on the recovery grid).
            frames: Frame poses (the worker's current pose) for the critical regions.
            kappa_crit: Required margin [m].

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
        # align the heading with the reference's unwrapped yaw
        x0[5] += 2.0 * math.pi * round((reference[0, 5] - x0[5]) / (2.0 * math.pi))

        C = np.empty((3, R, N))
        d = np.empty((R, N))
        for k in range(1, N + 1):
            blend = x0[0:3] + (k / N) * (reference[k, 0:3] - x0[0:3])
            rows_c, rows_d = self.critical.linear_rows(blend, frames)
            C[:, :, k - 1] = rows_c.T
            d[:, k - 1] = rows_d
        decay = np.maximum(0.0, 1.0 - h * np.arange(1, N + 1) / c.margin_ramp_time)

        guess_X, guess_U = self._guess(x0, times, reference, ref_inputs)
        margin0 = float(np.min(C[:, :, 0].T @ guess_X[0:3, 1] + d[:, 0]))
        guess = np.concatenate([guess_X.ravel(order="F"), guess_U.ravel(order="F"),
                                [min(kappa_crit, margin0)], [max(0.0, kappa_crit - margin0)]])

        lbx_X = np.full((nx, N + 1), -np.inf)
        ubx_X = np.full((nx, N + 1), np.inf)
        lbx_X[:, 0] = ubx_X[:, 0] = x0
        lbx_X[12:, 1:] = self.vehicle.force_min
        ubx_X[12:, 1:] = self.vehicle.force_max
        lbx_X[3:5, 1:] = -c.tilt_limit
        ubx_X[3:5, 1:] = c.tilt_limit
        lbx = np.concatenate([lbx_X.ravel(order="F"), np.full(nu * N, -np.inf), [kappa_crit], [0]])
        ubx = np.concatenate([ubx_X.ravel(order="F"), np.full(nu * N, np.inf), [np.inf], [np.inf]])
        # the fixed x0 may sit a hair outside the force bounds after saturation
        lbx_X0 = x0[12:]
        if np.any(lbx_X0 < self.vehicle.force_min) or np.any(lbx_X0 > self.vehicle.force_max):
            x0[12:] = np.clip(x0[12:], self.vehicle.force_min, self.vehicle.force_max)
            lbx[12:nx] = ubx[12:nx] = x0[12:]
            guess[12:nx] = x0[12:]
        parameters = np.concatenate([reference.T.ravel(order="F"), [h],
                                     *(C[axis].ravel(order="F") for axis in range(3)),
                                     d.ravel(order="F"), decay])

        started = time.perf_counter()
        out = self.solver(x0=guess, lbx=lbx, ubx=ubx, lbg=self._lbg, ubg=self._ubg,
                          p=parameters)
        solve_time = time.perf_counter() - started
        stats = self.solver.stats()
        solution = np.array(out["x"]).ravel()
        X = solution[: nx * (N + 1)].reshape((nx, N + 1), order="F")
        U = solution[nx * (N + 1): nx * (N + 1) + nu * N].reshape((nu, N), order="F")
        status = str(stats.get("return_status", stats.get("unified_return_status", "")))
        success = bool(stats.get("success", False))
        inputs = np.vstack([U.T, U.T[-1:]])
        result = RecoveryResult(Trajectory(times, X.T, inputs), success, status,
                                int(stats.get("iter_count", 0)), solve_time, t0, t_g, h,
                                float(solution[-2]), float(solution[-1]))
        if success:
            self._previous = result
        return result

    def _guess(self, x0: np.ndarray, times: np.ndarray, reference: np.ndarray,
               ref_inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Warm start: the previous solution where it overlaps the new grid (offset to start
        at x0), else the reference offset by the initial error decaying to zero."""
        N = self.N
        fade = 1.0 - np.arange(N + 1) / N
        previous = self._previous
        if previous is not None and previous.t0 < times[0] < previous.t_g:
            shifted = np.array([previous.trajectory.sample(float(t))[0] for t in times])
            inside = times <= previous.t_g
            X = np.where(inside[:, None], shifted, reference)
            X = X + np.outer(fade, x0 - X[0])
        else:
            X = reference + np.outer(fade, x0 - reference[0])
        X[0] = x0
        X[:, 12:] = np.clip(X[:, 12:], self.vehicle.force_min, self.vehicle.force_max)
        return X.T, ref_inputs.T
