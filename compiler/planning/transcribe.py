"""The planner's NLP (paper eq. optimizationProblem / optimizationProblemSmooth) and its
verification.

Transcription: multiple shooting, CasADi MX, the one-step RK4 dynamics
(`dynamics.discrete_dynamics`, an SX Function) applied to all steps at once by
``F.map(N)``. F is generated C with its Jacobian and Lagrangian-Hessian parts
(`dynamics.compiled_with_derivatives`, compiled once and cached under
``~/.cache/stlmission/planner``; the SX function when no C compiler works): the exact
method's Jacobian and Hessian evaluations were 90 % of its solve time in CasADi's virtual
machine. Everything else (energy, final equilibrium, margins or smooth robustness, rho)
is one function `StlTerms` of (X, U, extra variables) called once in the MX graph (MX
with mapped per-sample margins for the exact method; SX for the smooth one, as two
functions, objective and constraints).
x_0 fixed at the mission's start in level hover (hover rotor forces);
rotor forces bounded by the vehicle's [force_min, force_max] [N] as variable bounds;
the last sample at rest, level and in equilibrium (zero v, omega, roll, pitch and zero
accelerations under its rotor forces);
|roll|, |pitch| <= ``TILT_LIMIT`` rad (Euler angles are singular at 90 deg). IPOPT with
MUMPS pivot order AMD (``mumps_pivot_order 0``); default tolerances for the exact method,
with MUMPS's scaling off (``EXACT_IPOPT_OPTIONS``).

Energy (eq. energyTermMotionPlanner): per sample
``l_k = sum_i c_f Omega_i^{3/2} + 1/2 m |v|^2 + 1/2 omega^T J omega`` with
Omega_i = xi_i / c_f the squared rotor speed [Hz^2]; ``energy = sum_k l_k`` (paper
units). The objective uses the *normalised* energy ``L = energy / ((N+1) l_hover)``
(1 for hovering the whole horizon), so ``w`` trades a fraction of the hover energy
against one unit of (scaled, dimensionless) robustness: w = 0.5 values 1 % less energy as
much as 0.005 robustness. A regulariser ``U_REGULARISATION * mean(u^2)`` [(N/s)^-2]
keeps w = 0 well posed and the inputs smooth (the handover then verifies within 0.001 of
the optimiser's robustness).

Methods:
- ``exact``: with the discrete choices fixed (`choices.AtomChoice`), every needed margin
  component is a constraint ``c >= t``, ``t >= kappa``; objective ``w L - t``. The
  optimum t is the exact robustness of the decomposition.
- ``smooth`` (the paper's eq. optimizationProblemSmooth): objective ``w L - rho~`` with
  rho~ the smooth robustness at k = 0 (`smooth_casadi`: every subformula built only on
  the samples its parents read, wide windows as van Herk prefix/suffix chains), one SX
  graph of the trajectory with shared rows; the rows are lifted into variables only for
  an exact Hessian (`smooth_lifted`).
  The kappa floor is kept on the *exact* robustness (DESIGN.md), by ``SMOOTH_FLOOR``:
  ``"choices"`` (default): the exact method's margin components >= kappa with the
  discrete choices taken from the warm start (`choices.atom_choices`);
  ``"decomposed"``: top-level and/always split exactly, the rest through its smooth row
  (`SmoothRobustness.floor_rows`); ``"smooth"``: the paper's ``rho~ >= kappa``. All are
  sound (smooth <= exact). The paper's floor is infeasible in practice here: the exact
  method's optimum (exact 0.596 on the left approach) has rho~ = -0.147, mostly the
  log-sum-exp of the 31-sample hold and the 41 nested smooth levels of the until.
  A predicate's own components are combined by a log-sum-exp min at the smoothing
  parameter (``SMOOTH_COMPONENTS``), so the optimiser's rho~ differs from the plan's
  reported smooth robustness (`robustness.SmoothSemantics`, exact component min); both
  stay below the exact robustness.
  Quasi-Newton (SR1) Hessian, stopped at IPOPT's acceptable level 1e-3
  (Solved_To_Acceptable_Level), at most ``SMOOTH_IPOPT_OPTIONS["max_iter"]`` iterations;
  the heading angle regularised at rest by ``SMOOTH_HEADING_EPSILON`` (1 cm/s).

Verification (`verify`): the inputs u are re-simulated from x_0 with RK4 at
``VERIFY_SUBSTEPS`` substeps per sample and scored by `Mission.robustness` (exact).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import lru_cache

import casadi
import numpy as np
import pandas as pd

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.planning.choices import (
    AtomChoice,
    choice_margins,
    mapped_components,
    sliced_components,
)
from stlmission.compiler.semantics.casadi_margins import state_signals
from stlmission.compiler.semantics.signals import rotor_columns
from stlmission.compiler.semantics.smooth_casadi import SmoothRobustness, hold
from stlmission.compiler.vehicles.dynamics import (
    compiled_with_derivatives,
    continuous_dynamics,
    discrete_dynamics,
    hover_state,
    initial_state,
)
from stlmission.compiler.vehicles.multirotor import Vehicle, load_vehicle
from stlmission.compiler.walk import formula_horizon

TILT_LIMIT = 1.2  # [rad] bound on |roll| and |pitch|
# weight of mean(u^2), u in N/s. It keeps w = 0 well posed and the inputs smooth enough
# that the plan survives re-simulation at finer substeps: at 1e-6 the energy term made
# the rotor-force rates jerky (mean u^2 = 2.3 (N/s)^2) and the verified robustness fell
# 0.005-0.011 short of the optimiser's 0.600 (left/front/above 0.5946/0.5889/0.5946); at 1e-4
# (mean u^2 0.3) all three verify at 0.5996, for 0.007 % more energy and 2.7 Hz less peak
# rotor speed
U_REGULARISATION = 1e-4
# w = 0 leaves a plateau of equally robust plans on which IPOPT wanders (270 iterations
# on the handover); a tiny energy weight picks one: 1 % of hover energy = 1e-4 robustness
TIE_BREAK_WEIGHT = 0.01
VERIFY_SUBSTEPS = 4
NLP_SUBSTEPS = 2
MAX_ITER = 1000
MAP_PARALLELISM = "thread"  # the N one-step dynamics evaluated on MAP_THREADS threads
MAP_THREADS = 2
COMPILED_DYNAMICS = True  # generated C for the NLP's dynamics and derivatives, cached
IPOPT_OPTIONS = {"print_level": 0, "mumps_pivot_order": 0, "sb": "yes"}
# how the smooth method keeps robustness >= kappa (module docstring): choices, decomposed
# or smooth (the paper's rho~ >= kappa)
SMOOTH_FLOOR = "choices"
# c > 0: a predicate's own components (box faces, both sides of a band) enter the smooth
# robustness by a log-sum-exp min at c x smoothing, as the paper writes boxes: conjunctions
# of half-space predicates under its smooth min; 0: by their exact min, as
# `robustness.SmoothSemantics` (and the plan's reported smooth robustness) does. Measured,
# L-BFGS, 150 iterations from the MILP guess, verified exact robustness left/front/above:
# c = 1: 0.501 / 0.463 / 0.346; c = 0: 0.072 / 0.458 / 0.504 (the optimiser keeps
# crossing the kinks of the exact min at the box centres). Neither converges in 150.
# With `SMOOTH_IPOPT_OPTIONS` (SR1, unlifted, acceptable 1e-3): c = 1: 47 / 48 / 33
# iterations, c = 0: 104 / 100 / 101 (heading regularisation 1e-3: 68 / 95 / 44 against
# 241 / 246 / 97).
SMOOTH_COMPONENTS = 1.0
# [m/s] the heading angle's regularisation at rest in the smooth NLP, its robustness and
# its kappa floor (the exact method keeps `casadi_predicates.HEADING_EPSILON` = 1e-3): the
# smooth max over "not moving or heading within gamma" crosses v = 0, where the angle's
# curvature ~ 1/e^2 broke the quasi-Newton updates (dual infeasibility 1e10, lg(rg) 10-14).
# Measured over 12 cases (3 approaches x 2 MILP warm starts x U_REGULARISATION 1e-4 / 1e-6),
# converged / median / max iterations: e = 1e-3: 9 / 96 / 250 (cap); 3e-3: 12 / 96 / 131;
# 1e-2: 12 / 48 / 75; 3e-2: 12 / 38 / 98; 1e-2 in the smooth robustness only (floor at
# 1e-3): 12 / 90 / 160; BFGS updates at 1e-2: 7 / 212 / 250. Regularising |v| instead
# (SPEED_EPSILON 1e-4 m^2/s^2): 12 / 90 / 248. The angle's relative error is
# O(e^2 / |v|^2): 4 % at the handover's v_moving = 5 cm/s, 0.25 % at 20 cm/s (it shrinks
# the angle: the floor's heading margins may be optimistic by that much); the
# verification is exact.
SMOOTH_HEADING_EPSILON = 1e-2
# the free (Mehrotra-like) barrier update: 43/42/35 -> 25/26/25 iterations on the
# handover's left/front/above approaches against IPOPT's default monotone one; MUMPS
# without its own row/column scaling (the predicates are already scaled): 33/32/36 ->
# 26/26/25 iterations, about 30 % less solve time, the same verified robustness (0.5996)
EXACT_IPOPT_OPTIONS = {"mu_strategy": "adaptive", "mumps_scaling": 0}
# The smooth NLP: quasi-Newton SR1 updates on the unlifted smooth robustness
# (`smooth_lifted`), stopped at IPOPT's acceptable level 1e-3 (primal and dual
# infeasibility and complementarity, 3 iterations running). Measured on the handover,
# left/front/above, same MILP warm start, heading regularisation 1e-3 (before
# `SMOOTH_HEADING_EPSILON`, which halves the counts of SR1 unlifted): BFGS (IPOPT's
# default update), lifted: not converged in 200 iterations (verified 0.50 / 0.51 / 0.36);
# BFGS unlifted: its dynamics defects keep jumping to 1-5, not acceptable in 150; SR1
# lifted: acceptable after 88 / 92 / 127 iterations, 0.16-0.23 s each; SR1 unlifted:
# 92 / 87 / 100, 0.05 s each, verified 0.415 / 0.425 / 0.424, rho~ 0.039-0.042.
# Acceptable level 1e-4 is not reached in 300 iterations (rho~ 0.046-0.048 by then,
# verified 0.42-0.46) nor IPOPT's tol 1e-8 in 200 by any of the above: the tail below
# 1e-3 is flat, and the verification decides.
# The counts move with the warm start (68 / 95 / 44 from another MILP path, verified
# 0.431 / 0.394 / 0.438); w = 0 on the front approach needed 199 (0.06 s each). With
# `SMOOTH_HEADING_EPSILON`: 29-75 over 12 cases, w = 0: 110 / 86 / 37. The cap bounds a
# failing solve to about 13 s.
SMOOTH_IPOPT_OPTIONS = {
    "hessian_approximation": "limited-memory", "limited_memory_update_type": "sr1",
    "acceptable_tol": 1e-3, "acceptable_iter": 3, "acceptable_constr_viol_tol": 1e-3,
    "acceptable_dual_inf_tol": 1e-3, "acceptable_compl_inf_tol": 1e-3, "max_iter": 250,
}


def smooth_lifted() -> bool:
    """Whether the smooth NLP lifts its rows into variables (`smooth_casadi`): only for an
    exact Hessian, which is dense over the trajectory without them. A quasi-Newton
    Hessian needs no second derivatives, and the lifted rows only add variables and
    nonlinear equalities (3,469 of each on the handover) whose curvature it cannot model."""
    return SMOOTH_IPOPT_OPTIONS.get("hessian_approximation", "exact") == "exact"


@lru_cache(maxsize=8)
def vehicle_of(path: str) -> Vehicle:
    return load_vehicle(path)


@lru_cache(maxsize=8)
def _dynamics(path: str, step: float, substeps: int) -> casadi.Function:
    return discrete_dynamics(vehicle_of(path), step, substeps)


@lru_cache(maxsize=8)
def _nlp_dynamics(path: str, step: float, substeps: int) -> casadi.Function:
    """The NLP's one-step dynamics: compiled with its derivatives when possible
    (`dynamics.compiled_with_derivatives`), else the SX function."""
    F = _dynamics(path, step, substeps)
    if not COMPILED_DYNAMICS:
        return F
    return compiled_with_derivatives(F) or F


def stage_energy(states, vehicle: Vehicle):
    """l_k per column of a state matrix (CasADi or NumPy), see the module docstring."""
    lib = casadi if isinstance(states, casadi.MX | casadi.SX | casadi.DM) else np
    xi = states[12:12 + vehicle.n_rotors, :]
    v = states[6:9, :]
    w = states[9:12, :]
    J = np.diag(vehicle.inertia_matrix)
    rotor = lib.sum1(vehicle.c_f * (lib.fmax(xi, 0) / vehicle.c_f) ** 1.5) \
        if lib is casadi else np.sum(vehicle.c_f * (np.maximum(xi, 0) / vehicle.c_f) ** 1.5,
                                     axis=0)
    kinetic_v = 0.5 * vehicle.mass * (lib.sum1(v**2) if lib is casadi else np.sum(v**2, 0))
    Jw = casadi.DM(J) * w**2 if lib is casadi else J[:, None] * w**2
    kinetic_w = 0.5 * (lib.sum1(Jw) if lib is casadi else np.sum(Jw, 0))
    return rotor + kinetic_v + kinetic_w


def hover_stage_energy(vehicle: Vehicle) -> float:
    x = hover_state(vehicle, np.zeros(3))
    return float(stage_energy(x[:, None], vehicle)[0])


@dataclass
class SolveResult:
    """Raw NLP outcome: states (nx, N+1), inputs (nu, N), IPOPT status, timings [s]."""

    states: np.ndarray
    inputs: np.ndarray
    status: str
    success: bool
    iterations: int
    build_time: float
    solve_time: float
    objective_robustness: float


def solve(mission: CompiledMission, method: str, energy_weight: float, kappa: float,
          smoothing: float,
          guess_states: np.ndarray, guess_inputs: np.ndarray | None = None,
          choices: list[AtomChoice] | None = None, max_iter: int = MAX_ITER) -> SolveResult:
    """Build and solve one NLP (``choices``: the exact method's decomposition and the
    smooth method's kappa floor, `choices.atom_choices`); see the module docstring."""
    started = time.perf_counter()
    m = mission
    vehicle = mission.vehicle
    N, nx, nu = m.steps, 12 + vehicle.n_rotors, vehicle.n_rotors
    F = _nlp_dynamics(str(mission.vehicle_path), m.step, NLP_SUBSTEPS)
    x0 = initial_state(mission, vehicle)
    lbx = np.full((nx, N + 1), -np.inf)
    ubx = np.full((nx, N + 1), np.inf)
    lbx[:, 0] = ubx[:, 0] = x0
    lbx[12:, 1:] = vehicle.force_min
    ubx[12:, 1:] = vehicle.force_max
    lbx[3:5, 1:] = -TILT_LIMIT
    ubx[3:5, 1:] = TILT_LIMIT
    # the plan ends at rest and level: nothing after the formula's last need may be
    # traded for energy (e.g. cutting the rotors once the handover hold is over)
    lbx[3:5, N] = ubx[3:5, N] = 0.0
    lbx[6:12, N] = ubx[6:12, N] = 0.0
    terms = _stl_terms(mission, method, energy_weight, kappa, smoothing, guess_states,
                       choices or [])

    X = casadi.MX.sym("X", nx, N + 1)
    U = casadi.MX.sym("U", nu, N)
    E = casadi.MX.sym("E", terms.extra_init.size)
    if terms.parts is None:
        objective, g_terms, _ = terms.function(X, U, E)
    else:
        objective, g_terms = (part(X, U, E) for part in terms.parts)
    dynamics = casadi.vec(F.map(N, MAP_PARALLELISM, MAP_THREADS)(X[:, :-1], U) - X[:, 1:])
    w = casadi.vertcat(casadi.vec(X), casadi.vec(U), E)
    nlp = {"x": w, "f": objective, "g": casadi.vertcat(dynamics, g_terms)}
    options = {**IPOPT_OPTIONS, "max_iter": max_iter}
    if method == "smooth":
        # with the exact Hessian IPOPT needs 3-4 trial factorisations per iteration
        # (inertia correction, lg(rg) climbing to 8), also with approach := pr alone (no
        # speed/heading predicates) and with their regularisations 1e4x larger: the
        # nonconvex smooth objective, not the 1/|v| curvature, is what it fights. Exact
        # Hessian + mu_strategy adaptive converged once (left: 210 iterations, 9 s build,
        # 93 s solve) but front and above took 4.5-5.8 s per iteration (35 and 29 in
        # 150 s, not converged). On front, lg(rg) 2-6 fell to -5..0 with SPEED_EPSILON
        # 1e-4 m^2/s^2 (1e8x the default: |v|'s curvature at rest does matter), but that
        # NLP had still not converged after 170 iterations on left and front (0.42 s
        # each, 12 s build). The quasi-Newton settings: `SMOOTH_IPOPT_OPTIONS`
        options.update(SMOOTH_IPOPT_OPTIONS)
    else:
        options.update(EXACT_IPOPT_OPTIONS)
    solver = casadi.nlpsol("planner", "ipopt", nlp, {"print_time": False, "ipopt": options})
    build_time = time.perf_counter() - started
    init = np.concatenate([guess_states.ravel(order="F"),
                           np.zeros(nu * N) if guess_inputs is None
                           else guess_inputs.ravel(order="F"), terms.extra_init])
    started = time.perf_counter()
    out = solver(x0=init,
                 lbx=np.concatenate([lbx.ravel(order="F"), np.full(nu * N, -np.inf),
                                     terms.extra_lower]),
                 ubx=np.concatenate([ubx.ravel(order="F"), np.full(nu * N, np.inf),
                                     terms.extra_upper]),
                 lbg=np.concatenate([np.zeros(nx * N), terms.g_lower]),
                 ubg=np.concatenate([np.zeros(nx * N), terms.g_upper]))
    solve_time = time.perf_counter() - started
    stats = solver.stats()
    sol = np.array(out["x"]).ravel()
    states = sol[: nx * (N + 1)].reshape((nx, N + 1), order="F")
    inputs = sol[nx * (N + 1): nx * (N + 1) + nu * N].reshape((nu, N), order="F")
    rho_value = float(terms.function(states, inputs, sol[nx * (N + 1) + nu * N:])[2])
    return SolveResult(states, inputs, str(stats.get("return_status")),
                       bool(stats.get("success")), int(stats.get("iter_count", 0)),
                       build_time, solve_time, rho_value)


@dataclass
class StlTerms:
    """Everything of the NLP but the dynamics, as one CasADi function (see `_stl_terms`).

    ``function(X (nx, N+1), U (nu, N), E) -> (objective, g, rho)``: E are the method's
    extra variables (exact: the epigraph t; smooth: the lifted rows), g the constraints
    other than the dynamics, with bounds ``g_lower``/``g_upper``, and rho the optimiser's
    robustness (t or the smooth robustness at k = 0).
    """

    function: casadi.Function
    extra_init: np.ndarray
    extra_lower: np.ndarray
    extra_upper: np.ndarray
    g_lower: np.ndarray
    g_upper: np.ndarray
    # (objective, g) as separate functions of (X, U, E) for the NLP (smooth method)
    parts: tuple[casadi.Function, casadi.Function] | None = None


def _stl_terms(mission: CompiledMission, method: str, energy_weight: float, kappa: float,
               smoothing: float,
               guess_states: np.ndarray, choices: list[AtomChoice]) -> StlTerms:
    """The objective, the final-equilibrium, margin or smooth-robustness rows and rho.

    The smooth rows are built on SX symbols so that CasADi's virtual machine runs them,
    and their derivatives, as one function of a few thousand scalar instructions: as MX,
    the lifted smooth rows were thousands of tiny 1 x L slicing nodes whose Jacobian cost
    0.6 s per evaluation. The exact margins are MX: one mapped one-sample function per
    predicate (`mapped_components`), which CasADi differentiates 3x faster than the same
    margins as one SX graph over the trajectory.
    """
    m = mission
    vehicle = mission.vehicle
    N, nx, nu = m.steps, 12 + vehicle.n_rotors, vehicle.n_rotors
    symbol = casadi.MX if method == "exact" else casadi.SX
    X = symbol.sym("X", nx, N + 1)
    U = symbol.sym("U", nu, N)
    # the last rotor forces hold the final state (zero linear and angular acceleration),
    # so a controller can keep hovering after the plan ends
    g = [continuous_dynamics(vehicle)(X[:, N], casadi.DM.zeros(nu))[6:12]]
    lbg, ubg = [np.zeros(6)], [np.zeros(6)]
    energy = casadi.sum2(stage_energy(X, vehicle)) / ((N + 1) * hover_stage_energy(vehicle))
    regular = U_REGULARISATION * casadi.sumsqr(U) / N
    regions = m.regions
    frames = mission.frame_poses()
    if method == "exact":
        t = symbol.sym("t")
        extra = [t]
        stacked = choice_margins(choices, mapped_components(
            X, lambda x: state_signals(x, m.rotor_count, mission.force_coefficient),
            regions, frames))
        g.append(stacked - t)
        lbg.append(np.zeros(stacked.shape[0]))
        ubg.append(np.full(stacked.shape[0], np.inf))
        numeric = np.array(casadi.Function("margins", [X], [stacked])(guess_states))
        extra_init = np.array([max(float(numeric.min()), kappa)])
        extra_lower, extra_upper = np.array([kappa]), np.array([np.inf])
        rho = t
    else:
        signals = state_signals(X, m.rotor_count, mission.force_coefficient)
        pad = max(0, formula_horizon(mission.formula, 1.0) - N)
        lifted = []

        lifting = smooth_lifted()

        def lift(row, first: int, last: int):
            if not lifting:
                return row
            # entries outside [first, last] are never read (`needed_columns`): zeros
            y = casadi.SX.sym(f"y{len(lifted)}", 1, last - first + 1)
            lifted.append((y, row[:, first:last + 1]))
            return casadi.horzcat(casadi.SX(1, first), y,
                                  casadi.SX(1, row.shape[1] - 1 - last))

        components = SMOOTH_COMPONENTS * smoothing if SMOOTH_COMPONENTS else None
        walk = SmoothRobustness(hold(signals, pad), regions, frames, smoothing, lift, (0, 0),
                                components, SMOOTH_HEADING_EPSILON)
        rho = walk.formula(mission.formula)[0, 0]
        if SMOOTH_FLOOR == "choices":
            floor = choice_margins(choices, sliced_components(signals, regions, frames, N + 1,
                                                              SMOOTH_HEADING_EPSILON))
        elif SMOOTH_FLOOR == "decomposed":
            floor = casadi.horzcat(*walk.floor_rows(mission.formula)).T
        else:
            floor = rho
        extra = [casadi.vec(y) for y, _ in lifted]
        g += [casadi.vec(y - row) for y, row in lifted] + [floor]
        size = sum(y.numel() for y, _ in lifted)
        lbg += [np.zeros(size), np.full(floor.shape[0], kappa)]
        ubg += [np.zeros(size), np.full(floor.shape[0], np.inf)]
        # initial values of the lifted rows: the same walk on the numbers of the guess
        # calls ``lift`` in the same order, so its rows are the ys' values
        values = []

        def record(row, first: int, last: int):
            values.append(np.array(row[:, first:last + 1]).ravel(order="F"))
            return row

        if lifting:
            numeric_signals = state_signals(casadi.DM(guess_states), m.rotor_count,
                                            mission.force_coefficient)
            SmoothRobustness(hold(numeric_signals, pad), regions, frames, smoothing, record,
                             (0, 0), components, SMOOTH_HEADING_EPSILON
                             ).formula(mission.formula)
        extra_init = np.concatenate(values) if values else np.zeros(0)
        extra_lower, extra_upper = np.full(size, -np.inf), np.full(size, np.inf)
    objective = max(energy_weight, TIE_BREAK_WEIGHT) * energy - rho + regular
    E = casadi.vertcat(*extra)
    function = casadi.Function("stl_terms", [X, U, E],
                               [objective, casadi.vertcat(*g), rho])
    parts = None
    if method == "smooth":
        # objective and constraints as two functions: differentiating one call with both
        # outputs built their joint Jacobian, the objective's dense row included, and
        # made nlpsol take 5.0 s instead of 0.5 s (unlifted handover, left)
        parts = (casadi.Function("stl_objective", [X, U, E], [objective]),
                 casadi.Function("stl_constraints", [X, U, E], [casadi.vertcat(*g)]))
    return StlTerms(function, extra_init, extra_lower, extra_upper,
                    np.concatenate(lbg), np.concatenate(ubg), parts)


def simulate(mission: CompiledMission, inputs: np.ndarray,
             substeps: int = VERIFY_SUBSTEPS) -> np.ndarray:
    """Re-simulate ``inputs`` (nu, N) from x_0 with RK4; states (nx, N+1)."""
    vehicle = mission.vehicle
    F = _dynamics(str(mission.vehicle_path), mission.step, substeps)
    x0 = initial_state(mission, vehicle)
    rollout = F.mapaccum(inputs.shape[1])
    states = np.array(rollout(x0, inputs))
    return np.column_stack([x0, states])


def trajectory_table(mission: CompiledMission, states: np.ndarray,
                     inputs: np.ndarray) -> pd.DataFrame:
    """The trajectory columns (README "Trajectory tables") of a state/input sequence."""
    vehicle = mission.vehicle
    n = vehicle.n_rotors
    N = states.shape[1] - 1
    names = ["p_x", "p_y", "p_z", "roll", "pitch", "yaw", "v_x", "v_y", "v_z",
             "omega_x", "omega_y", "omega_z"]
    table = {"t": np.arange(N + 1) * mission.step}
    table.update({name: states[i] for i, name in enumerate(names)})
    xi = states[12:12 + n]
    for i, name in enumerate(rotor_columns("xi", n)):
        table[name] = xi[i]
    speeds = np.sqrt(np.maximum(xi, 0.0) / vehicle.c_f)
    for i, name in enumerate(rotor_columns("rotor_speed", n)):
        table[name] = speeds[i]
    u = np.column_stack([inputs, np.zeros((n, 1))])  # u_N is not used: 0
    for i, name in enumerate(rotor_columns("u", n)):
        table[name] = u[i]
    return pd.DataFrame(table)


def stage_summary(mission: CompiledMission, states: np.ndarray) -> dict[str, float]:
    """Energy (paper units and normalised), peak rotor speed [Hz], peak speed [m/s] and
    path length [m] of a state sequence."""
    vehicle = mission.vehicle
    energy = float(np.sum(stage_energy(states, vehicle)))
    xi = states[12:12 + vehicle.n_rotors]
    speeds = np.sqrt(np.maximum(xi, 0.0) / vehicle.c_f)
    steps = np.diff(states[0:3], axis=1)
    return {
        "energy": energy,
        "energy_normalised": energy / (states.shape[1] * hover_stage_energy(vehicle)),
        "peak_rotor_speed": float(speeds.max()),
        "peak_speed": float(np.linalg.norm(states[6:9], axis=0).max()),
        "path_length": float(np.linalg.norm(steps, axis=0).sum()),
    }
