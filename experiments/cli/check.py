"""`stlmission check` and `stlmission robustness`: look at a mission, score a trajectory."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from stlmission.compiler.language.unparse import definition_text, formula_text
from stlmission.compiler.normalize import normalize
from stlmission.compiler.semantics.signals import TrajectoryError
from stlmission.compiler.walk import formula_horizon
from stlmission.experiments.cli.main import add_mission_command, parse_overrides
from stlmission.experiments.trajectory_grid import mission_columns, read_mission_trajectory
from stlmission.mission import Mission, load_mission


def register(subparsers) -> None:
    check = add_mission_command(subparsers, "check", "check a mission and show its normal form")
    check.set_defaults(run=run_check)

    score = add_mission_command(subparsers, "robustness", "exact robustness of a trajectory")
    score.add_argument("--trajectory", type=Path, required=True,
                       help="a trajectory table (.parquet or .csv)")
    score.set_defaults(run=run_robustness)


def run_check(args: argparse.Namespace) -> int:
    mission = load_mission(args.mission, parse_overrides(args.set))
    print(describe(mission))
    return 0


def describe(mission: Mission) -> str:
    m = mission.ir
    horizon = formula_horizon(mission.formula, m.step)
    names = {normalize(d.formula, m.step): d.name for d in m.definitions}
    names.update({d.formula: d.name for d in m.definitions})
    lines = [
        f"mission {m.name}  ({mission.path}, hash {mission.content_hash})",
        f"trajectory: {m.steps + 1} samples, step {m.step:g} s, horizon {m.horizon:g} s"
        + ("  (extend hold)" if m.extend_hold else ""),
        f"formula horizon: {horizon} steps ({horizon * m.step:g} s)",
        *vehicle_lines(mission),
        *param_lines(m.params),
        "",
        "normalised formula (negation normal form, intervals in steps):",
        "  " + formula_text(mission.formula, names, display=True),
        "",
        "predicates:",
    ]
    lines += [f"  {d.name} := {definition_text(d.formula, names, display=True)}"
              for d in m.definitions]
    lines.append("")
    if mission.critical is not None:
        lines.append("critical: " + formula_text(mission.critical, names, display=True))
    else:
        lines.append("critical: (none)")
    plan = m.plan
    lines.append(f"plan: minimize {plan.energy_weight:g} * energy - robustness, "
                 f"robustness >= {plan.kappa:g}, smoothing {plan.smoothing:g}, "
                 f"method {plan.method}")
    if plan.options:
        lines.append("plan options: " + ", ".join(f"{name} = {_option_text(value)}"
                                                  for name, value in plan.options))
    return "\n".join(lines)


def _option_text(value: bool | int | float | str) -> str:
    return str(value).lower() if isinstance(value, bool) else f"{value:g}" if isinstance(
        value, float) else str(value)


def param_lines(params) -> list[str]:
    """One line per param, ``NAME=VALUE`` as `--set` takes it: a number in SI units
    (angles in degrees), a choice with its alternatives."""
    if not params:
        return ["params: (none)"]
    lines = ["params (override with --set NAME=VALUE):"]
    lines += [f"  {param.name}={param_value(param)}" for param in params]
    return lines


def param_value(param) -> str:
    """``0.4 m/s``, ``30 deg``, ``left  (choice of left, front, above)``: six significant
    digits, as `compiler.language.units.display_quantity` shows them."""
    from stlmission.compiler.language.units import display_quantity

    if param.choices:
        return f"{param.value}  (choice of {', '.join(param.choices)})"
    if isinstance(param.value, str):
        return param.value
    return display_quantity(param.value, param.dimension)


def vehicle_lines(mission: Mission) -> list[str]:
    """The vehicle file's summary: what the planner and the flight will use."""
    vehicle = mission.compiled.vehicle
    if vehicle is None:
        return ["vehicle: (none; robustness only)"]
    where = mission.vehicle_path
    if mission.ir.vehicle_kind != "multirotor":
        return [f"vehicle: {vehicle.name} ({where}), a {vehicle.dimension}-D {vehicle.kind}"]
    from stlmission.compiler.vehicles.multirotor import actuation_rank, hover_forces

    # an arm's rotors are placed about its root link: its hover is that of the arm locked
    # at rest, about the whole vehicle's centre of mass (`ArticulatedVehicle.rest_vehicle`;
    # not imported: it loads CasADi, which `check` does without)
    articulated = hasattr(vehicle, "rest_vehicle")
    rigid = vehicle.rest_vehicle() if articulated else vehicle
    hover = hover_forces(rigid)
    return [
        f"vehicle: {vehicle.name} ({where}), {vehicle.n_rotors} rotors, mass "
        f"{vehicle.mass:.6g} kg, rotor force {vehicle.force_min:.6g}..{vehicle.force_max:.6g}"
        f" N, allocation rank {actuation_rank(rigid)}, hover {hover.min():.4g}.."
        f"{hover.max():.4g} N per rotor" + (" (the arm at rest)" if articulated else ""),
    ]


def run_robustness(args: argparse.Namespace) -> int:
    mission = load_mission(args.mission, parse_overrides(args.set))
    trajectory, note = read_mission_trajectory(args.trajectory, mission.compiled)
    if note:
        print(f"stlmission: note: {note}", file=sys.stderr)
    with np.errstate(over="ignore", invalid="ignore"):  # an overflow is reported below
        value = mission.robustness(trajectory)
        margins = mission.margins(trajectory)
    if not math.isfinite(value) or any(math.isnan(m) or m == -math.inf
                                       for m in margins.values()):
        raise overflow_error(trajectory, mission, args.trajectory)
    verdict = "satisfied" if value > 0 else "VIOLATED"
    print(f"robustness {score_text(value)}  ({verdict})")
    print("margins (the smallest value each predicate has where the formula needs it):")
    width = max((len(n) for n in margins), default=0)
    for name, margin in margins.items():
        flag = "" if not np.isfinite(margin) or margin > 0 else "  <- fails"
        shown = "not needed" if not np.isfinite(margin) else score_text(margin)
        print(f"  {name:<{width}}  {shown}{flag}")
    return 0 if value > 0 else 1


def overflow_error(trajectory, mission: Mission, source: Path) -> TrajectoryError:
    """Finite samples whose robustness is not finite: a value so large that squaring or
    subtracting it overflows. The error names the largest one."""
    columns = [c for c in mission_columns(mission.compiled, trajectory.columns)
               if c in trajectory.columns]
    magnitudes = trajectory[columns].abs()
    column = str(magnitudes.max().idxmax())
    row = int(magnitudes[column].to_numpy().argmax())
    # at t, not a row: the table may have been resampled
    return TrajectoryError(
        f"{source}: at t = {trajectory['t'].iloc[row]:g} s column '{column}' is "
        f"{trajectory[column].iloc[row]:g}, too large: the robustness overflows")


def score_text(value: float) -> str:
    """A robustness or margin: 4 decimals, or 6 significant digits when it is huge."""
    return f"{value:.4f}" if abs(value) < 1e6 else f"{value:.6g}"
