"""`stlmission risk`: VaR/CVaR of a plan's robustness under frame-pose uncertainty."""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace
from pathlib import Path

from stlmission.compiler.language.limits import MAX_COORDINATE
from stlmission.compiler.semantics.signals import TrajectoryError
from stlmission.experiments.cli.main import UsageError, add_mission_command, parse_overrides
from stlmission.experiments.cli.risk_output import (
    format_loops,
    format_table,
    plot_histogram,
    plot_loops,
)
from stlmission.experiments.risk.adaptive import analyse_adaptive_risk
from stlmission.experiments.risk.analysis import (
    RiskLevel,
    analyse_risk,
    frame_uncertainty,
    paper_levels,
    with_position_variance,
)
from stlmission.experiments.risk.attitude import (
    ATTITUDES,
    SAMPLED,
    attitude_levels,
    attitude_reading,
)
from stlmission.experiments.risk.defaults import BETAS, DELTA, SAMPLES
from stlmission.experiments.risk.memory import check_means, risk_cost
from stlmission.experiments.risk.plan_folder import (
    PlanSource,
    check_plan_mission,
    read_plan_source,
)
from stlmission.experiments.risk.samples_file import SamplesFile
from stlmission.experiments.trajectory_grid import on_mission_grid
from stlmission.experiments.trajectory_io import write_table_atomic
from stlmission.mission import Mission, load_mission


def register(subparsers) -> None:
    """Add the ``risk`` subcommand."""
    risk = add_mission_command(
        subparsers, "risk", "VaR/CVaR of a plan's robustness under frame-pose uncertainty")
    source = risk.add_mutually_exclusive_group(required=True)
    source.add_argument("--plan", type=Path, metavar="DIR",
                        help="a plan directory (trajectory.parquet, plan.parquet)")
    source.add_argument("--trajectory", type=Path, metavar="FILE",
                        help="a trajectory table (.parquet or .csv)")
    risk.add_argument("--samples", type=int, default=SAMPLES,
                      help="realisations K per level")
    risk.add_argument("--seed", type=int, default=0)
    risk.add_argument("--cov", metavar="[FRAME:]X,Y,Z",
                      help="position variance [m^2] of the uncertain frame, e.g. 0.25,0.25,0")
    risk.add_argument("--levels", choices=["paper"],
                      help="the paper's four position variances (eq. humanPoses)")
    risk.add_argument("--beta", type=float, action="append",
                      help="risk level in (0, 1); repeat for several (default "
                      f"{' '.join(f'{b:g}' for b in BETAS)})")
    risk.add_argument("--delta", type=float, default=DELTA,
                      help="failure probability of the confidence statements")
    risk.add_argument("--target", type=float, default=0.8,
                      help="success probability to certify at confidence 1 - delta")
    risk.add_argument("--smooth", action="store_true",
                      help="also the smooth robustness, beside the exact one")
    risk.add_argument("--robustness", choices=["exact", "smooth"], default="exact",
                      help="the robustness scored: exact (default) or smooth (the mission's "
                      "smoothing parameter, the paper's pipeline); risk.parquet's "
                      "'semantics' column says which")
    risk.add_argument("--attitude", choices=list(ATTITUDES), default=SAMPLED,
                      help="the uncertain frame's roll, pitch, yaw: sampled from each level's "
                      "Gaussian (default, as declared), held at its mean, or held at zero; "
                      "risk.parquet's 'attitude' column says which")
    risk.add_argument("--margins", action="store_true",
                      help="per-predicate margins per realisation in samples.parquet")
    risk.add_argument("--rpy-cov", metavar="R,P,Y",
                      help="roll, pitch, yaw variance [rad^2] of the sampled frame (e.g. "
                      "0,0,0: the attitude at its mean)")
    risk.add_argument("--adaptive", action="store_true",
                      help="also the closed loop: re-plan warm from --plan for each sampled "
                      "pose and score the re-plan against it")
    risk.add_argument("--observe-at", type=float, default=0.0, metavar="T",
                      help="with --adaptive: the time [s] the pose is known; the plan's "
                      "samples before it stay (default 0: before take-off)")
    risk.add_argument("--workers", type=int, default=None,
                      help="with --adaptive: worker processes of the re-plans (default 2)")
    risk.add_argument("--keep-verified", action="store_true",
                      help="with --adaptive: keep the plan for a pose where it already "
                      "reaches kappa instead of re-planning it")
    risk.add_argument("--no-progress", action="store_true", help="no progress bar")
    risk.add_argument("--allow-mismatch", action="store_true",
                      help="score a plan made for other params or another mission text "
                      "(default: an error naming the differing params)")
    risk.add_argument("--out", type=Path, default=None, metavar="DIR",
                      help="output folder (default: DIR/risk next to --plan DIR, else "
                      "out/<mission name>/risk)")
    risk.set_defaults(run=run_risk)


def _levels(mission: Mission, args: argparse.Namespace) -> list[RiskLevel] | None:
    """The levels of --levels/--cov, with --rpy-cov or --attitude applied (None: the
    declared ones)."""
    levels = _position_levels(mission, args)
    if args.attitude != SAMPLED:
        if args.rpy_cov is not None:
            raise UsageError(f"--attitude {args.attitude} and --rpy-cov exclude each other "
                             "(both set the attitude's spread)")
        return attitude_levels(
            levels or [RiskLevel("declared", tuple(mission.compiled.uncertainties))],
            args.attitude)
    if args.rpy_cov is None:
        return levels
    variance = _variances(args.rpy_cov, "--rpy-cov", "R,P,Y", "rad^2", MAX_ANGLE_VARIANCE)
    if levels is None:
        levels = [RiskLevel("declared", tuple(mission.compiled.uncertainties))]
    return [RiskLevel(level.name, tuple(replace(u, rpy_variance=tuple(variance))
                                        for u in level.uncertainties)) for level in levels]


# The largest variances the flags take. A position's: the square of the largest coordinate
# a mission may hold (`limits.MAX_COORDINATE`, 1e6 m): beyond it the sampled poses and the
# robustness overflow (1e308 printed NumPy warnings, "std inf" and 150-digit numbers). An
# angle's: a standard deviation of a full turn (2 pi rad), beyond which the wrapped angle
# is uniform and a larger variance changes nothing.
MAX_POSITION_VARIANCE = MAX_COORDINATE**2  # [m^2]
MAX_ANGLE_VARIANCE = (2 * math.pi) ** 2  # [rad^2]


def _variances(text: str, flag: str, form: str, unit: str, limit: float) -> list[float]:
    """The three variances [``unit``] of ``text`` ("X,Y,Z"), each finite, >= 0 and <=
    ``limit``; else `UsageError` naming ``flag``."""
    try:
        variance = [float(v) for v in text.split(",")]
    except ValueError:
        raise UsageError(f"{flag} expects {form} in {unit}, got '{text}'") from None
    if len(variance) != 3 or not all(math.isfinite(v) and v >= 0 for v in variance):
        # a diagonal covariance is positive semi-definite exactly when these are >= 0
        raise UsageError(f"{flag} needs three finite non-negative variances in {unit} (the "
                         f"diagonal of a positive semi-definite covariance), got '{text}'")
    if max(variance) > limit:
        raise UsageError(f"{flag}: variance {max(variance):g} {unit} is beyond the largest "
                         f"this analysis takes, {limit:.6g} {unit} ({_limit_reason(unit)}), "
                         f"got '{text}'")
    return variance


def check_declared_variances(levels: list[RiskLevel]) -> None:
    """The variances the mission declares (or a --set of its params gives) within the
    bounds of --cov and --rpy-cov; `UsageError` naming the frame otherwise."""
    for level in levels:
        for u in level.uncertainties:
            for part, values, limit, unit in (
                    ("position", u.position_variance, MAX_POSITION_VARIANCE, "m^2"),
                    ("rpy", u.rpy_variance, MAX_ANGLE_VARIANCE, "rad^2")):
                if max(values) > limit:
                    raise UsageError(
                        f"the {part} variance of frame '{u.frame}' ({level.name}): "
                        f"{max(values):g} {unit} is beyond the largest this analysis takes, "
                        f"{limit:.6g} {unit} ({_limit_reason(unit)})")


def _limit_reason(unit: str) -> str:
    if unit == "m^2":
        return f"a standard deviation of {MAX_COORDINATE:g} m, the largest coordinate"
    return "a standard deviation of a full turn, 2 pi rad"


def _position_levels(mission: Mission, args: argparse.Namespace) -> list[RiskLevel] | None:
    declared = {u.frame: u for u in mission.ir.uncertainties}
    if args.levels == "paper":
        if args.cov is not None:
            raise UsageError("--levels paper and --cov exclude each other")
        frames = list(declared) or [f.name for f in mission.ir.frames]
        if len(frames) != 1:
            raise UsageError("--levels paper needs exactly one (uncertain) frame in the mission")
        return list(paper_levels(frame_uncertainty(mission.ir, frames[0])))
    if args.cov is None:
        if not declared:
            raise UsageError("the mission declares no uncertainty; give --cov FRAME:X,Y,Z")
        return None
    frame, sep, numbers = args.cov.rpartition(":")
    variance = _variances(numbers, "--cov", "[FRAME:]X,Y,Z", "m^2", MAX_POSITION_VARIANCE)
    if not sep:
        if len(declared) != 1:
            raise UsageError("--cov without FRAME: needs exactly one declared uncertainty "
                             f"(the mission declares {len(declared)})")
        frame = next(iter(declared))
    try:
        base = frame_uncertainty(mission.ir, frame)
    except ValueError as error:
        raise UsageError(f"--cov: {error}") from None
    chosen = with_position_variance(base, variance)
    others = tuple(u for name, u in declared.items() if name != frame)
    return [RiskLevel(f"cov {numbers}", (chosen, *others))]


def check_numbers(args: argparse.Namespace) -> tuple[float, ...]:
    """Every number of the command line in its range (`UsageError` naming the flag);
    returns the betas."""
    if args.samples < 1:
        raise UsageError(f"--samples must be a positive integer, got {args.samples}")
    if args.seed < 0:
        raise UsageError(f"--seed must be a non-negative integer, got {args.seed}")
    if not 0.0 < args.delta < 1.0:  # also refuses NaN
        raise UsageError(f"--delta must be in (0, 1), got {args.delta}")
    if not 0.0 <= args.target <= 1.0:
        raise UsageError(f"--target must be in [0, 1], got {args.target}")
    betas = tuple(args.beta) if args.beta else BETAS
    if not all(0.0 < b < 1.0 for b in betas):
        raise UsageError(f"--beta values must be in (0, 1), got {list(betas)}")
    if not math.isfinite(args.observe_at) or args.observe_at < 0:
        raise UsageError(f"--observe-at must be a time >= 0 s, got {args.observe_at}")
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers must be a positive integer, got {args.workers}")
    if (args.observe_at != 0.0 or args.workers is not None or args.keep_verified) \
            and not args.adaptive:
        raise UsageError("--observe-at, --workers and --keep-verified are for --adaptive")
    if args.robustness == "smooth" and args.smooth:
        raise UsageError("--smooth adds the smooth robustness beside the exact one; "
                         "--robustness smooth scores it alone: give one of them")
    if args.robustness == "smooth" and args.adaptive:
        raise UsageError("--adaptive scores the re-plans by their exact robustness; "
                         "--robustness smooth is for the open loop")
    return betas


def load_scored_plan(args: argparse.Namespace, mission: Mission) -> PlanSource:
    """The plan of ``--plan``/``--trajectory`` on the mission's grid, made for this mission
    (else an error naming the differing params, or a note with ``--allow-mismatch``)."""
    source = read_plan_source(args.plan, args.trajectory)
    table, note = on_mission_grid(source.trajectory, mission.compiled, str(source.path))
    if note is not None:
        print(f"stlmission: note: {note}", file=sys.stderr)
    source = replace(source, trajectory=table)
    note = check_plan_mission(source, mission.compiled, args.allow_mismatch, "score")
    if note is not None:
        print(f"stlmission: note: {note}", file=sys.stderr)
    return source


def output_folder(args: argparse.Namespace, mission: Mission) -> Path:
    if args.out is not None:
        return args.out
    if args.plan is not None:
        return args.plan / "risk"
    return Path("out") / mission.name / "risk"


def run_risk(args: argparse.Namespace) -> int:
    """Run the analysis, print the table, write risk.parquet, samples.parquet and the
    histogram."""
    betas = check_numbers(args)
    mission = load_mission(args.mission, parse_overrides(args.set))
    source = load_scored_plan(args, mission)
    levels = _levels(mission, args)
    check_declared_variances(levels or [
        RiskLevel("declared", tuple(mission.compiled.uncertainties))])
    out = output_folder(args, mission)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out '{out}' is a file, not a folder")
    frames = (max(len(level.uncertainties) for level in levels) if levels
              else len(mission.compiled.uncertainties))
    smooth = args.smooth or args.robustness == "smooth"
    cost = risk_cost(args.samples, len(levels or [None]), frames, 1 + smooth,
                     len(mission.compiled.definitions) if args.margins else 0,
                     mission.compiled.steps + 1)
    check_means(args.samples, cost, out)
    if args.adaptive:
        return run_adaptive(args, mission, source, levels, betas, out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        with SamplesFile(out / "samples.parquet") as samples_file:
            result = analyse_risk(mission.compiled, source.trajectory, samples=args.samples,
                                  seed=args.seed, betas=betas, delta=args.delta,
                                  levels=levels, smooth=smooth, margins=args.margins,
                                  target=args.target, plan_id=source.plan_id,
                                  chunk=cost.chunk, sink=samples_file.write)
    except OSError as error:
        raise UsageError(f"cannot write to '{out}': {error.strerror or error}") from None
    except ValueError as error:
        if isinstance(error, TrajectoryError):
            raise
        raise UsageError(str(error)) from None
    table = result.table
    if args.robustness == "smooth":  # the exact rows were a by-product of the evaluation
        table = table[table["semantics"] == "smooth"].reset_index(drop=True)
    reading = attitude_reading(args.attitude, levels or [
        RiskLevel("declared", tuple(mission.compiled.uncertainties))])
    result = replace(result, table=table.assign(attitude=reading))
    write_table_atomic(result.table, out / "risk.parquet")
    plot_histogram(result, out / "risk_histogram.png")
    print(format_table(result, mission, source.plan_id))
    print(f"wrote {out / 'risk.parquet'}, {out / 'samples.parquet'}, "
          f"{out / 'risk_histogram.png'}")
    return 0


def run_adaptive(args: argparse.Namespace, mission: Mission, source: PlanSource,
                 levels: list[RiskLevel] | None, betas: tuple[float, ...], out: Path) -> int:
    """The open and closed loop on the same poses: risk.parquet (``loop`` open|closed),
    samples.parquet (both robustness values, success, cause, message), replans.parquet
    (every re-planned trajectory) and the histogram of both."""
    if args.plan is None or source.summary is None:
        raise UsageError("--adaptive re-plans warm from a plan folder: give --plan DIR "
                         "written by `stlmission plan` (with its plan.parquet)")
    if args.observe_at >= mission.compiled.horizon:
        raise UsageError(f"--observe-at must be before the horizon "
                         f"{mission.compiled.horizon:g} s, got {args.observe_at:g}")
    if levels is None:
        levels = [RiskLevel("declared", tuple(mission.compiled.uncertainties))]
    try:
        result, replanned = analyse_adaptive_risk(
            mission, source.trajectory, source.summary, levels, args.samples, seed=args.seed,
            betas=betas, delta=args.delta, target=args.target, observe_at=args.observe_at,
            plan_id=source.plan_id, params=parse_overrides(args.set), workers=args.workers or 2,
            progress=not args.no_progress and sys.stderr.isatty(),
            keep_verified=args.keep_verified)
    except ValueError as error:
        if isinstance(error, TrajectoryError):
            raise
        raise UsageError(str(error)) from None
    result = replace(result, table=result.table.assign(
        attitude=attitude_reading(args.attitude, levels)))
    out.mkdir(parents=True, exist_ok=True)
    write_table_atomic(result.table, out / "risk.parquet")
    write_table_atomic(result.samples, out / "samples.parquet")
    write_table_atomic(replanned, out / "replans.parquet")
    plot_loops(result, out / "risk_histogram.png")
    print(format_loops(result, mission, source.plan_id))
    print(f"wrote {out / 'risk.parquet'}, {out / 'samples.parquet'}, "
          f"{out / 'replans.parquet'}, {out / 'risk_histogram.png'}")
    return 0


__all__ = ["format_table", "plot_histogram", "register", "run_risk"]
