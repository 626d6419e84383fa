"""`stlmission plan`: plan, verify, print the summary, write Parquet and a figure."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from stlmission.compiler.planning.options import PlannerOptions
from stlmission.experiments.cli.main import UsageError, add_mission_command, parse_overrides
from stlmission.experiments.cli.warm_start import start_warm_start
from stlmission.experiments.output_paths import cannot_write_in, nearest_existing
from stlmission.mission import Mission, load_mission

# The smooth max exp(k * value) overflows beyond k * spread ~ 709: a sharper smoothing
# than this is no closer to the exact robustness, only nan.
MAX_SMOOTHING = 1e6


def register(subparsers) -> None:
    plan = add_mission_command(subparsers, "plan", "plan a verified trajectory for a mission")
    plan.add_argument("--method", choices=("exact", "smooth"), default=None,
                      help="default: the mission's plan block (exact)")
    plan.add_argument("--energy-weight", "-w", type=float, default=None,
                      help="w of `minimize w * energy - robustness` (default: the mission's)")
    plan.add_argument("--kappa", type=float, default=None, help="robustness >= kappa")
    plan.add_argument("--smoothing", type=float, default=None,
                      help="the smooth robustness' sharpness k > 0 (default: the mission's)")
    plan.add_argument("--option", action="append", metavar="NAME=VALUE", default=None,
                      help="a planner option over the plan block's (repeatable; "
                           "docs/planner.md lists them)")
    plan.add_argument("--out", type=Path, default=None,
                      help="output folder (default: out/<mission name>)")
    plan.add_argument("--no-figure", action="store_true", help="skip plan.png")
    plan.add_argument("--rerun", type=Path, default=None, metavar="FILE.rrd",
                      help="also write the plan as a Rerun recording for the 3-D viewer "
                           "(pip install 'stlmission[viewer]')")
    plan.set_defaults(run=run_plan)


def run_plan(args: argparse.Namespace) -> int:
    check_numbers(args)
    mission = load_mission(args.mission, parse_overrides(args.set))
    options = planner_options(mission, args.option)
    out = args.out or Path("out") / mission.name
    check_output_folder(out, "--out" if args.out else "the output folder")
    check_rerun_file(args.rerun)
    warm_start = start_warm_start(mission, options)
    # the planner's, the exact evaluator's (its windows) and pandas' libraries load while
    # the MILP runs; matplotlib only once the plan is written
    import scipy.ndimage  # noqa: F401

    import stlmission.compiler.planning.planner  # noqa: F401
    from stlmission.experiments.risk.trajectories import trajectory_plan_id
    from stlmission.experiments.trajectory_io import write_table_atomic
    plan = mission.plan(method=args.method, energy_weight=args.energy_weight,
                        kappa=args.kappa, smoothing=args.smoothing,
                        warm_start=warm_start(), options=options)
    out.mkdir(parents=True, exist_ok=True)
    summary = plan.summary
    summary["mission"] = str(mission.path)
    # the trajectory's own hash too: kappa, smoothing and options change the plan, not
    # the mission, method or w (two plans with one id gave two risk runs one run_id)
    summary["plan_id"] = (f"{mission.content_hash}-{plan.method}-w{plan.energy_weight:g}-"
                          f"{trajectory_plan_id(plan.trajectory)[:8]}")
    trajectory = plan.trajectory.copy()
    trajectory["plan_id"] = summary["plan_id"].iloc[0]
    write_table_atomic(trajectory, out / "trajectory.parquet")
    write_table_atomic(summary, out / "plan.parquet")
    print(describe(plan), flush=True)  # the plan is written: say so before the figure
    written = [out / "trajectory.parquet", out / "plan.parquet"]
    if not args.no_figure:
        from stlmission.experiments.figures.plan import plan_figure

        plan_figure(mission, plan.trajectory, out / "plan.png")
        written.append(out / "plan.png")
    if args.rerun is not None:
        from stlmission.experiments.viewer.rerun_export import export_plan

        export_plan(mission, plan.trajectory, args.rerun)
        written.append(args.rerun)
    print("wrote " + ", ".join(str(p) for p in written))
    return 0 if plan.success else 1


def check_numbers(args: argparse.Namespace) -> None:
    """The numeric flags are finite and in range; else a `UsageError` naming the flag."""
    checks = (
        ("--kappa", args.kappa, lambda v: True, "a finite number"),
        ("--energy-weight", args.energy_weight, lambda v: v >= 0.0, "a finite number >= 0"),
        ("--smoothing", args.smoothing, lambda v: 0.0 < v <= MAX_SMOOTHING,
         f"a number in (0, {MAX_SMOOTHING:g}]"),
    )
    for flag, value, in_range, wanted in checks:
        if value is not None and not (math.isfinite(value) and in_range(value)):
            raise UsageError(f"{flag}: expected {wanted}, got {value:g}")


def check_rerun_file(path: Path | None) -> None:
    """``--rerun FILE.rrd`` can be written and the viewer extra is installed: checked
    before the solve (a `UsageError` naming the flag otherwise)."""
    if path is None:
        return
    from stlmission.experiments.viewer.recording import ViewerError, check_recording_path

    try:
        check_recording_path(path)
    except ViewerError as error:
        raise UsageError(f"--rerun: {error}") from None


def check_output_folder(out: Path, flag: str) -> None:
    """``out`` is a folder or can be made one, and a file can be written in it: checked
    before a solve that may take minutes (a `UsageError` naming ``flag`` otherwise)."""
    existing = nearest_existing(out)
    if existing.exists() and not existing.is_dir():
        if existing == out:
            what = "is a file" if existing.is_file() else "is not a folder"
        else:
            what = (f"is under the file {existing}" if existing.is_file()
                    else f"is under {existing}, which is not a folder")
        raise UsageError(f"{flag}: {out} {what}; give a folder for the plan's files")
    reason = cannot_write_in(existing)
    if reason is not None:
        raise UsageError(f"{flag}: cannot write in {existing}: {reason}")


def planner_options(mission: Mission, items: list[str] | None) -> PlannerOptions | None:
    """The mission's planner options with the ``--option NAME=VALUE`` items applied (None
    without any); a bad name or value is a `UsageError` of one sentence."""
    if not items:
        return None
    options = PlannerOptions().with_settings(getattr(mission.compiled.plan, "options", ()))
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise UsageError(f"--option expects NAME=VALUE, got '{item}'")
        try:
            options = options.with_text(name.strip(), value)
        except ValueError as error:
            raise UsageError(str(error)) from None
    return options


def _refined(plan) -> str:
    """Where the verification needed finer re-simulation than the option asks, how fine."""
    asked = int(plan.options.get("verify_substeps", PlannerOptions().verify_substeps))
    if plan.verified_substeps <= asked:
        return ""
    return (f" (re-simulated at {plan.verified_substeps} RK4 substeps per sample: "
            f"{asked} were off by more than verify_tolerance)")


def describe(plan) -> str:
    """The plan summary as text."""
    lines = [
        f"method {plan.method}: {plan.status}, {plan.iterations} iterations in "
        f"{plan.solves} solve(s); {plan.message}",
        f"time: build {plan.build_time:.2f} s, solve {plan.solve_time:.2f} s, "
        f"total {plan.total_time:.2f} s  (warm start: {plan.guess}, {plan.guess_time:.2f} s"
        f"{_optimum(plan)})",
        f"robustness: verified exact {plan.robustness:.4f}{_refined(plan)}, optimiser "
        f"{plan.optimizer_robustness:.4f}, smooth {plan.smooth_robustness:.4f}  "
        f"(kappa {plan.kappa:g})",
        _energy(plan) + f"peak speed {plan.peak_speed:.3f} m/s, path {plan.path_length:.2f} m",
        "margins:",
    ]
    width = max((len(n) for n in plan.margins), default=0)
    for name, margin in plan.margins.items():
        shown = "not needed" if not math.isfinite(margin) else f"{margin:.4f}"
        flag = ("  <- fails" if margin <= 0 else "  <- below kappa" if margin < plan.kappa
                else "") if math.isfinite(margin) else ""
        lines.append(f"  {name:<{width}}  {shown}{flag}")
    return "\n".join(lines)


def _optimum(plan) -> str:
    if plan.global_optimum:
        return f"; its robustness {plan.guess_robustness:.4f} is the proven global optimum"
    if plan.guess_status in ("", "optimal"):
        return ""
    clock = (", so the plan may differ on a machine more or less loaded (a node limit, "
             "option milp_node_limit, would not)") if "time limit" in plan.guess_status else ""
    return f"; HiGHS stopped short of optimal: {plan.guess_status}{clock}"


def _energy(plan) -> str:
    """The energy with its unit: the paper's stage cost summed over the samples, in N Hz
    (rotors: c_f Omega^1.5, Omega [Hz^2]) plus J (kinetic), or the quadratic running cost
    of a kinematic vehicle file (no unit)."""
    if math.isnan(plan.peak_rotor_speed):  # no rotors: the quadratic running cost
        return (f"energy (running cost) {plan.energy:.4f} (sum of x'Qx + u'Ru, no unit), ")
    return (f"energy {plan.energy:.1f} paper units (sum over samples of c_f Omega^1.5 [N Hz]"
            f" + kinetic energy [J]; {plan.energy_normalised:.4f} of hovering), peak rotor "
            f"speed {plan.peak_rotor_speed:.1f} Hz, ")

