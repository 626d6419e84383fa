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
    s.t.  X_0 = x_0,  X_{k+1} = RK4(X_k, U_k, h; f_ext),
          C_k p_k + d_k + s decay_k >= t  (k = 1..N_r),   t >= kappa_crit,   s >= 0,
          force_min <= xi_k <= force_max,   |roll|, |pitch| <= tilt_limit.

``f_ext`` [N, world] is an external force held constant over the horizon: the caller
passes the tracking controller's estimate at the trigger (`controller.ForceObserver`), so
the recovery starts from the state the vehicle really has while leaning into a gust (its
attitude and rotor forces include the compensation) and plans forces it can really give;
the controller then cancels only the part of its estimate the segment does not already
assume (``Segment.force``). With no estimate (observer off) f_ext = 0, the paper's
problem. The tilt bound is ``max(tilt_limit, |roll_0|)`` (and pitch): a vehicle already
leaning further into a gust may stay that tilted.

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

Stage-wise form. The solvers see the same problem as an optimal-control problem in stages:
stage k holds ``z_k = (X_k, t_k, s_k)`` and ``U_k``, the decision vector is ordered
``z_0, U_0, z_1, U_1, ..., z_N``, and the constraints ``z_{k+1} - (RK4(X_k, U_k, h), t_k,
s_k) = 0`` and the margin rows of stage k follow each other stage by stage. Carrying t and s
along as constant states (instead of two variables shared by every stage) is what makes the
Jacobian and the Hessian block-banded, so that Riccati-based solvers apply; the optimum is
the same. The Hessian is Gauss-Newton: the objective's (constant) Hessian, the
constraints' curvature ignored (the dynamics over one short step are nearly linear), so
every Newton system is convex and the Hessian is a constant.

Solver (``[replanner] solver``):

- ``sqpmethod`` with ``qpsol = "hpipm"`` (default): CasADi's SQP with line search; each
  QP is solved by HPIPM, an interior point method whose Newton steps are Riccati recursions
  over the stages (cost linear in N_r). With the warm start below, 2-4 SQP iterations.
  Options in ``[replanner.sqpmethod]`` and ``[replanner.hpipm]``. The other QP solvers
  (``osqp``, ``highs``, ``proxqp``, ``qrqp``) ignore the structure and take seconds per
  recovery (osqp about 10 s), far beyond t_c: they are there for comparison only.
- ``fatrop``: a structure-exploiting interior point method for the whole NLP (Riccati
  steps like HPIPM, but about 15 iterations, each needing a new Jacobian); options in
  ``[replanner.fatrop]``.
- ``ipopt``: IPOPT with MUMPS (pivot order AMD), ``max_wall_time = t_c``; options in
  ``[replanner.ipopt]``.

With ``compiled_dynamics`` the NLP's functions (objective, constraints, their derivatives
and the Gauss-Newton Hessian) are generated as C, compiled once per solver with the system
compiler (about 40 s) and cached on disk (`compiler.codegen`); otherwise CasADi's virtual
machine evaluates them, several times slower, and ``fatrop`` then uses the exact Hessian
(it takes no user Hessian). A solve that fails or takes longer than t_c is reported as such
(``success``, ``solve_time``); the caller then falls back to holding the last safe point.

Each solve is warm-started from the previous solution shifted onto the new grid when there
is one, else from the reference offset by the initial error, decaying to zero at the
reconnection.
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
from stlmission.compiler.vehicles.dynamics import continuous_dynamics, state_size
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
        nz = self.nz = nx + 2  # stage state: X_k, then t_k and s_k carried along

        xs, us, hs = casadi.SX.sym("x", nx), casadi.SX.sym("u", nu), casadi.SX.sym("h")
        fs = casadi.SX.sym("force", 3)
        # the vehicle's dynamics with a constant external force [N, world] on the CoM: it
        # only adds fs / m to the world acceleration (rows 6:9 of x_dot)
        nominal_f = continuous_dynamics(vehicle)
        push = casadi.vertcat(casadi.SX.zeros(6), fs / vehicle.mass, casadi.SX.zeros(nx - 9))
        f = casadi.Function("f_forced", [xs, us, fs], [nominal_f(xs, us) + push])
        k1 = f(xs, us, fs)
        k2 = f(xs + hs / 2 * k1, us, fs)
        k3 = f(xs + hs / 2 * k2, us, fs)
        k4 = f(xs + hs * k3, us, fs)
        rk4 = casadi.Function("recovery_rk4", [xs, us, hs, fs],
                              [xs + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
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
        inputs, names = [x, p, lam_f, lam_g], ["x", "p", "lam_f", "lam_g"]
        structure = {"N": self.N, "nx": [self.nz] * (self.N + 1),
                     "nu": [self.nu] * self.N + [0], "ng": [0] + [self.rows] * self.N}
        # the derivative functions each plugin asks its oracle for, by name and signature
        jac_g = casadi.jacobian(g, x)
        functions = [
            casadi.Function("nlp", [x, p], [f, g], ["x", "p"], ["f", "g"]),
            casadi.Function("nlp_grad", inputs, [f, g, casadi.gradient(lagrangian, x),
                                                 casadi.gradient(lagrangian, p)],
                            names, ["f", "g", "grad_gamma_x", "grad_gamma_p"])]
        if c.solver == "sqpmethod":
            hess_l = casadi.Function("nlp_hess_l", inputs, [hessian], names,
                                     ["hess_gamma_x_x"])
            functions += [
                casadi.Function("nlp_fg", [x, p], [f, g], ["x", "p"], ["f", "g"]),
                casadi.Function("nlp_jac_fg", [x, p], [f, casadi.gradient(f, x), g, jac_g],
                                ["x", "p"], ["f", "grad_f_x", "g", "jac_g_x"])]
            qpsol_options = dict(QPSOL_OPTIONS.get(c.qpsol, {}))
            if c.qpsol == "hpipm":
                hpipm = dict(c.hpipm)
                qpsol_options = {"error_on_fail": False, **structure,
                                 "inf": hpipm.pop("inf", 1e8), "hpipm": hpipm}
            options: dict = {"print_header": False, "print_iteration": False,
                             "print_status": False, "qpsol": c.qpsol, "max_iter": c.max_iter,
                             "qpsol_options": qpsol_options, "error_on_fail": False,
                             **dict(c.sqpmethod)}
        else:
            if c.solver == "fatrop":
                # fatrop reads the Lagrangian's gradient and the full Hessian from nlp_hess_l
                hess_l = casadi.Function("nlp_hess_l", inputs,
                                         [casadi.gradient(lagrangian, x), hessian],
                                         names, ["grad_gamma_x", "hess_gamma_x_x"])
                grad_f = casadi.Function("nlp_grad_f", [x, p], [casadi.gradient(f, x)],
                                         ["x", "p"], ["grad_f_x"])
                options = {"structure_detection": "manual", **structure,
                           "fatrop": {"print_level": 0, "max_iter": c.max_iter,
                                      **dict(c.fatrop)}}
            else:
                hess_l = casadi.Function("nlp_hess_l", inputs, [casadi.triu(hessian)], names,
                                         ["triu_hess_gamma_x_x"])
                grad_f = casadi.Function("nlp_grad_f", [x, p], [f, casadi.gradient(f, x)],
                                         ["x", "p"], ["f", "grad_f_x"])
                options = {"ipopt": {"print_level": 0, "sb": "yes", "mumps_pivot_order": 0,
                                     "max_iter": c.max_iter, "max_wall_time": c.t_c,
                                     **dict(c.ipopt)}}
            functions += [
                casadi.Function("nlp_f", [x, p], [f], ["x", "p"], ["f"]),
                casadi.Function("nlp_g", [x, p], [g], ["x", "p"], ["g"]),
                grad_f,
                casadi.Function("nlp_jac_g", [x, p], [g, jac_g], ["x", "p"], ["g", "jac_g_x"])]
        options["print_time"] = False
        every = [*functions, hess_l]
        library = (compiled_library(f"recovery_{c.solver}", lambda: every,
                                    "".join(f.serialize() for f in every), "replanner",
                                    COMPILER_FLAGS) if c.compiled_dynamics else None)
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

    def set_budget(self, seconds: float) -> None:
        """Rebuilds the solver with a new wall-time budget [s] (tests use a tiny one)."""
        if seconds != self.config.t_c:
            import dataclasses

            self.__init__(self.vehicle, self.critical,  # type: ignore[misc]
                          dataclasses.replace(self.config, t_c=seconds))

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

        started = time.perf_counter()
        out = self.solver(x0=guess, lbx=lbx, ubx=ubx, lbg=self._lbg, ubg=self._ubg,
                          p=parameters)
        solve_time = time.perf_counter() - started
        stats = self.solver.stats()
        Z, U = self._unpack(np.array(out["x"]).ravel())
        X = Z[:nx]
        status = str(stats.get("return_status", stats.get("unified_return_status", "")))
        success = bool(stats.get("success", False))
        inputs = np.vstack([U.T, U.T[-1:]])
        result = RecoveryResult(Trajectory(times, X.T, inputs), success, status,
                                int(stats.get("iter_count", 0)), solve_time, t0, t_g, h,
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
