"""The multirotor planner's NLP (paper eq. optimizationProblem / optimizationProblemSmooth):
multiple shooting of the RK4 dynamics, the energy term, and the exact method's margins or
the smooth robustness; docs/planner.md describes the transcription."""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi
import numpy as np

from stlmission.compiler.planning.choices import (
    choice_margins,
    mapped_components,
    sliced_components,
)
from stlmission.compiler.planning.multirotor_trajectory import (
    effort_limits,
    final_rest,
    hold_inputs,
    joint_torques,
    nlp_dynamics,
    normalised_energy,
    reads_torques,
    regularisation,
)
from stlmission.compiler.planning.options import PlannerOptions
from stlmission.compiler.planning.request import SolveRequest, SolveResult
from stlmission.compiler.semantics.casadi_margins import signal_matrix, state_signals
from stlmission.compiler.semantics.smooth_casadi import SmoothRobustness, hold
from stlmission.compiler.vehicles.dynamics import initial_state
from stlmission.compiler.walk import formula_horizon

IPOPT_OPTIONS = {"print_level": 0, "mumps_pivot_order": 0, "sb": "yes"}
# the free barrier update and MUMPS without its own scaling (the margins are already
# scaled) take fewer iterations on the exact method's NLP; a Hessian regularisation that
# would pass 1e6 sends IPOPT to its restoration phase instead of factorising on up to 1e20
# (docs/planner.md)
EXACT_IPOPT_OPTIONS = {"mu_strategy": "adaptive", "mumps_scaling": 0,
                       "max_hessian_perturbation": 1e6}
# the smooth NLP fights its nonconvex objective with an exact Hessian; quasi-Newton SR1
# updates stopped at IPOPT's acceptable level converge, and the verification decides
SMOOTH_IPOPT_OPTIONS = {
    "hessian_approximation": "limited-memory", "limited_memory_update_type": "sr1",
    "acceptable_tol": 1e-3, "acceptable_iter": 3, "acceptable_constr_viol_tol": 1e-3,
    "acceptable_dual_inf_tol": 1e-3, "acceptable_compl_inf_tol": 1e-3,
}


def ipopt_options(method: str, options: PlannerOptions) -> dict:
    """IPOPT's settings for ``method``'s NLP."""
    limit = {"max_wall_time": options.max_wall_time} if options.max_wall_time > 0 else {}
    if method == "smooth":
        return {**IPOPT_OPTIONS, **SMOOTH_IPOPT_OPTIONS, "max_iter": options.smooth_max_iter,
                **limit}
    return {**IPOPT_OPTIONS, "max_iter": options.max_iter, "tol": options.tol,
            **EXACT_IPOPT_OPTIONS, **limit}


def solve(request: SolveRequest) -> SolveResult:
    """Build and solve one multirotor NLP."""
    started = time.perf_counter()
    m, options = request.mission, request.options
    vehicle = m.vehicle
    N, nx, nu = m.steps, vehicle.layout.state_size, vehicle.layout.input_size
    F = nlp_dynamics(vehicle, m.step, options.nlp_substeps, options.compile)
    lbx, ubx, lbu, ubu, lbd, ubd = variable_bounds(request)
    terms = stl_terms(request)

    X = casadi.MX.sym("X", nx, N + 1)
    U = casadi.MX.sym("U", nu, N)
    E = casadi.MX.sym("E", terms.extra_init.size)
    if terms.parts is None:
        objective, g_terms, _ = terms.function(X, U, E)
    else:
        objective, g_terms = (part(X, U, E) for part in terms.parts)
    parallelism = "thread" if options.threads > 1 else "serial"
    mapped = F.map(N, parallelism, options.threads)
    dynamics = casadi.vec(mapped(X[:, :-1], U) - X[:, 1:])
    w = casadi.vertcat(casadi.vec(X), casadi.vec(U), E)
    nlp = {"x": w, "f": objective, "g": casadi.vertcat(dynamics, g_terms)}
    solver = casadi.nlpsol("planner", "ipopt", nlp, {
        "print_time": False, "ipopt": ipopt_options(request.method, options)})
    build_time = time.perf_counter() - started
    inputs = hold_inputs(vehicle, N) if request.inputs is None else request.inputs
    init = np.concatenate([request.states.ravel(order="F"), inputs.ravel(order="F"),
                           terms.extra_init])
    started = time.perf_counter()
    out = solver(x0=init,
                 lbx=np.concatenate([lbx.ravel(order="F"), lbu.ravel(order="F"),
                                     terms.extra_lower]),
                 ubx=np.concatenate([ubx.ravel(order="F"), ubu.ravel(order="F"),
                                     terms.extra_upper]),
                 lbg=np.concatenate([lbd.ravel(order="F"), terms.g_lower]),
                 ubg=np.concatenate([ubd.ravel(order="F"), terms.g_upper]))
    solve_time = time.perf_counter() - started
    stats = solver.stats()
    sol = np.array(out["x"]).ravel()
    states = sol[: nx * (N + 1)].reshape((nx, N + 1), order="F")
    inputs = sol[nx * (N + 1): nx * (N + 1) + nu * N].reshape((nu, N), order="F")
    rho_value = float(terms.function(states, inputs, sol[nx * (N + 1) + nu * N:])[2])
    return SolveResult(states, inputs, str(stats.get("return_status")),
                       bool(stats.get("success")), int(stats.get("iter_count", 0)),
                       build_time, solve_time, rho_value)


def variable_bounds(request: SolveRequest) -> tuple[np.ndarray, ...]:
    """The NLP's bounds (lbx, ubx) of the states (nx, N+1), (lbu, ubu) of the inputs
    (nu, N) and (lbd, ubd) of the dynamics rows (nx, N): rotor forces and tilt, an arm's
    joint angles and rates (its URDF's limits; its torques are rows, `effort_limits`) and
    commanded accelerations (option ``joint_acceleration_limit``), the final rest, the
    start or the flown prefix."""
    m, options = request.mission, request.options
    vehicle = m.vehicle
    layout = vehicle.layout
    N, nx, nu = m.steps, layout.state_size, layout.input_size
    prefix = request.prefix
    j = 0 if prefix is None else prefix.steps
    flown = initial_state(m, vehicle)[:, None] if prefix is None else prefix.states
    lbx = np.full((nx, N + 1), -np.inf)
    ubx = np.full((nx, N + 1), np.inf)
    lbx[layout.rotor_forces, 1:] = vehicle.force_min
    ubx[layout.rotor_forces, 1:] = vehicle.force_max
    for index, joint in enumerate(vehicle.joints):
        angle, rate = layout.joint_angles.start + index, layout.joint_rates.start + index
        lbx[angle, 1:], ubx[angle, 1:] = joint.lower, joint.upper
        lbx[rate, 1:], ubx[rate, 1:] = -joint.velocity, joint.velocity
    # Euler angles are singular at 90 deg
    lbx[3:5, 1:] = -options.tilt_limit
    ubx[3:5, 1:] = options.tilt_limit
    # the plan ends at rest and level: nothing after the formula's last need may be
    # traded for energy (e.g. cutting the rotors once the handover hold is over)
    lbx[3:5, N] = ubx[3:5, N] = 0.0
    lbx[6:12, N] = ubx[6:12, N] = 0.0
    lbx[layout.joint_rates, N] = ubx[layout.joint_rates, N] = 0.0
    # the flown samples are fixed; the dynamics between them are not asked (they were
    # flown under disturbances the model does not know)
    lbx[:, : j + 1] = ubx[:, : j + 1] = flown
    lbu = np.full((nu, N), -np.inf)
    ubu = np.full((nu, N), np.inf)
    lbu[layout.joint_accelerations] = -options.joint_acceleration_limit
    ubu[layout.joint_accelerations] = options.joint_acceleration_limit
    if prefix is not None:
        lbu[:, :j] = ubu[:, :j] = prefix.input_matrix(nu)
    lbd = np.zeros((nx, N))
    ubd = np.zeros((nx, N))
    lbd[:, :j], ubd[:, :j] = -np.inf, np.inf
    return lbx, ubx, lbu, ubu, lbd, ubd


@dataclass
class StlTerms:
    """Everything of the NLP but the dynamics, as one CasADi function (see `stl_terms`).

    ``function(X (nx, N+1), U (nu, N), E) -> (objective, g, rho)``: E are the method's
    extra variables (exact: the epigraph t; smooth: none), g the constraints other than
    the dynamics, with bounds ``g_lower``/``g_upper``, and rho the optimiser's robustness
    (t or the smooth robustness at k = 0).
    """

    function: casadi.Function
    extra_init: np.ndarray
    extra_lower: np.ndarray
    extra_upper: np.ndarray
    g_lower: np.ndarray
    g_upper: np.ndarray
    # (objective, g) as separate functions of (X, U, E) for the NLP (smooth method)
    parts: tuple[casadi.Function, casadi.Function] | None = None


def stl_terms(request: SolveRequest) -> StlTerms:
    """The objective, the final-equilibrium, margin or smooth-robustness rows and rho.

    The exact margins are MX (one mapped one-sample function per predicate, which CasADi
    differentiates faster than one SX graph over the trajectory); the smooth robustness is
    one SX graph, which CasADi's virtual machine runs as a few thousand instructions.
    """
    m, options = request.mission, request.options
    vehicle = m.vehicle
    layout = vehicle.layout
    N, nx, nu = m.steps, layout.state_size, layout.input_size
    symbol = casadi.MX if request.method == "exact" else casadi.SX
    X = symbol.sym("X", nx, N + 1)
    U = symbol.sym("U", nu, N)
    final = final_rest(vehicle, X[:, N], U[:, N - 1])
    # an external (compiled) torque function takes MX only; SX inlines the SX one
    torques = joint_torques(vehicle, X, U, options.compile and symbol is casadi.MX)
    effort_lower, effort_upper = effort_limits(vehicle, N)
    g = [final, casadi.vec(torques)]
    lbg = [np.zeros(final.shape[0]), effort_lower]
    ubg = [np.zeros(final.shape[0]), effort_upper]
    energy = normalised_energy(X, torques, vehicle, N)
    # an arm's joint torques are signals too (stacked under the states, `signal_matrix`);
    # only when the formula reads one: else CasADi carries the torques' second derivatives
    # through the margins' Hessian anyway
    S = signal_matrix(X, torques) if layout.n_joints and reads_torques(m) else X
    # keeps w = 0 well posed and the inputs smooth enough to survive re-simulation; a
    # free heading from wandering (option yaw_rate_regularisation)
    regular = regularisation(layout, X, U, options, N)
    regions = m.regions
    frames = m.frame_poses()
    kappa = request.kappa
    choices = list(request.choices)
    if request.method == "exact":
        t = symbol.sym("t")
        extra = [t]
        stacked = choice_margins(choices, mapped_components(
            S, lambda x: state_signals(x, m.rotor_count, m.force_coefficient, layout),
            regions, frames))
        g.append(stacked - t)
        lbg.append(np.zeros(stacked.shape[0]))
        ubg.append(np.full(stacked.shape[0], np.inf))
        numeric = np.array(casadi.Function("margins", [X, U], [stacked])(
            request.states, hold_inputs(vehicle, N) if request.inputs is None
            else request.inputs))
        extra_init = np.array([max(float(numeric.min()), kappa)])
        extra_lower, extra_upper = np.array([kappa]), np.array([np.inf])
        rho = t
    else:
        signals = state_signals(S, m.rotor_count, m.force_coefficient, layout)
        pad = max(0, formula_horizon(m.formula, 1.0) - N)
        epsilon = options.smooth_heading_epsilon
        components = (options.smooth_components * request.smoothing
                      if options.smooth_components else None)
        walk = SmoothRobustness(hold(signals, pad), regions, frames, request.smoothing, None,
                                (0, 0), components, epsilon)
        rho = walk.formula(m.formula)[0, 0]
        # the kappa floor is kept on (a lower bound of) the exact robustness, docs/planner.md
        if options.smooth_floor == "choices":
            floor = choice_margins(choices, sliced_components(signals, regions, frames, N + 1,
                                                              epsilon))
        elif options.smooth_floor == "decomposed":
            floor = casadi.horzcat(*walk.floor_rows(m.formula)).T
        else:
            floor = rho
        extra = []
        g.append(floor)
        lbg.append(np.full(floor.shape[0], kappa))
        ubg.append(np.full(floor.shape[0], np.inf))
        extra_init = extra_lower = extra_upper = np.zeros(0)
    # w = 0 leaves a plateau of equally robust plans on which IPOPT wanders
    objective = max(request.energy_weight, options.tie_break_weight) * energy - rho + regular
    E = casadi.vertcat(*extra)
    function = casadi.Function("stl_terms", [X, U, E],
                               [objective, casadi.vertcat(*g), rho])
    parts = None
    if request.method == "smooth":
        # objective and constraints as two functions: one function with both outputs
        # made nlpsol build their joint Jacobian, the objective's dense row included
        parts = (casadi.Function("stl_objective", [X, U, E], [objective]),
                 casadi.Function("stl_constraints", [X, U, E], [casadi.vertcat(*g)]))
    return StlTerms(function, extra_init, extra_lower, extra_upper,
                    np.concatenate(lbg), np.concatenate(ubg), parts)
