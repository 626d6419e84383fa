"""`stlmission check` and `stlmission robustness`: look at a mission, score a trajectory."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from stlmission.compiler.language.unparse import definition_text, formula_text
from stlmission.compiler.normalize import normalize
from stlmission.compiler.walk import formula_horizon
from stlmission.experiments.cli.main import add_mission_command, parse_overrides
from stlmission.experiments.trajectory_grid import read_mission_trajectory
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
        "params: " + ", ".join(f"{p.name}={_param_value(p)}" for p in m.params),
        "",
        "normalised formula (negation normal form, intervals in steps):",
        "  " + formula_text(mission.formula, names),
        "",
        "predicates:",
    ]
    lines += [f"  {d.name} := {definition_text(d.formula, names)}" for d in m.definitions]
    lines.append("")
    if mission.critical is not None:
        lines.append("critical: " + formula_text(mission.critical, names))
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


def _param_value(param) -> str:
    from stlmission.compiler.language.units import format_quantity

    if param.choices:
        return str(param.value)
    return format_quantity(param.value, param.dimension).replace(" ", "")


def run_robustness(args: argparse.Namespace) -> int:
    mission = load_mission(args.mission, parse_overrides(args.set))
    trajectory, note = read_mission_trajectory(args.trajectory, mission.compiled)
    if note:
        print(f"stlmission: note: {note}", file=sys.stderr)
    value = mission.robustness(trajectory)
    margins = mission.margins(trajectory)
    if not math.isfinite(value):  # finite inputs give finite robustness: a bug, not input
        raise RuntimeError(f"the robustness of {args.trajectory} is {value}")
    verdict = "satisfied" if value > 0 else "VIOLATED"
    print(f"robustness {value:.4f}  ({verdict})")
    print("margins (the smallest value each predicate has where the formula needs it):")
    width = max((len(n) for n in margins), default=0)
    for name, margin in margins.items():
        flag = "" if not np.isfinite(margin) or margin > 0 else "  <- fails"
        shown = "not needed" if not np.isfinite(margin) else f"{margin:.4f}"
        print(f"  {name:<{width}}  {shown}{flag}")
    return 0 if value > 0 else 1
