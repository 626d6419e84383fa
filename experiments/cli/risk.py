"""`stlmission risk`: VaR/CVaR of a plan's robustness under frame-pose uncertainty."""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace
from pathlib import Path

from stlmission.compiler import ir
from stlmission.compiler.semantics.signals import TrajectoryError
from stlmission.experiments.cli.main import UsageError, add_mission_command, parse_overrides
from stlmission.experiments.risk.adaptive import analyse_adaptive_risk
from stlmission.experiments.risk.analysis import (
    RiskLevel,
    RiskResult,
    analyse_risk,
    paper_levels,
    with_position_variance,
)
from stlmission.experiments.risk.attitude import ATTITUDES, SAMPLED, attitude_levels
from stlmission.experiments.risk.causes import CAUSES
from stlmission.experiments.risk.defaults import BETAS, DELTA, SAMPLES
from stlmission.experiments.risk.memory import check_means, risk_cost
from stlmission.experiments.risk.plan_folder import (
    PlanSource,
    plan_mismatch,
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
    variance = _variances(args.rpy_cov, "--rpy-cov", "R,P,Y", "rad^2")
    if levels is None:
        levels = [RiskLevel("declared", tuple(mission.compiled.uncertainties))]
    return [RiskLevel(level.name, tuple(replace(u, rpy_variance=tuple(variance))
                                        for u in level.uncertainties)) for level in levels]


def _variances(text: str, flag: str, form: str, unit: str) -> list[float]:
    try:
        variance = [float(v) for v in text.split(",")]
    except ValueError:
        raise UsageError(f"{flag} expects {form} in {unit}, got '{text}'") from None
    if len(variance) != 3 or not all(math.isfinite(v) and v >= 0 for v in variance):
        # a diagonal covariance is positive semi-definite exactly when these are >= 0
        raise UsageError(f"{flag} needs three finite non-negative variances in {unit} (the "
                         f"diagonal of a positive semi-definite covariance), got '{text}'")
    return variance


def _position_levels(mission: Mission, args: argparse.Namespace) -> list[RiskLevel] | None:
    declared = {u.frame: u for u in mission.ir.uncertainties}
    if args.levels == "paper":
        if args.cov is not None:
            raise UsageError("--levels paper and --cov exclude each other")
        frames = list(declared) or [f.name for f in mission.ir.frames]
        if len(frames) != 1:
            raise UsageError("--levels paper needs exactly one (uncertain) frame in the mission")
        return list(paper_levels(frames[0]))
    if args.cov is None:
        if not declared:
            raise UsageError("the mission declares no uncertainty; give --cov FRAME:X,Y,Z")
        return None
    frame, sep, numbers = args.cov.rpartition(":")
    variance = _variances(numbers, "--cov", "[FRAME:]X,Y,Z", "m^2")
    if not sep:
        if len(declared) != 1:
            raise UsageError("--cov without FRAME: needs exactly one declared uncertainty "
                             f"(the mission declares {len(declared)})")
        frame = next(iter(declared))
    frames = {f.name: f for f in mission.ir.frames}
    if frame not in frames:
        raise UsageError(f"--cov: the mission has no frame '{frame}'")
    base = declared.get(frame) or ir.FrameUncertainty(
        frame, frames[frame].position, (0.0, 0.0, 0.0), frames[frame].rpy, (0.0, 0.0, 0.0))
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
    mismatch = plan_mismatch(source.summary, mission.compiled)
    if mismatch is not None:
        if not args.allow_mismatch:
            raise UsageError(f"{mismatch} (give the plan's --set values, or "
                             "--allow-mismatch to score it anyway)")
        print(f"stlmission: note: {mismatch}; scored anyway (--allow-mismatch)",
              file=sys.stderr)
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
    result = replace(result, table=table.assign(attitude=args.attitude))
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
    result = replace(result, table=result.table.assign(attitude=args.attitude))
    out.mkdir(parents=True, exist_ok=True)
    write_table_atomic(result.table, out / "risk.parquet")
    write_table_atomic(result.samples, out / "samples.parquet")
    write_table_atomic(replanned, out / "replans.parquet")
    plot_loops(result, out / "risk_histogram.png")
    print(format_loops(result, mission, source.plan_id))
    print(f"wrote {out / 'risk.parquet'}, {out / 'samples.parquet'}, "
          f"{out / 'replans.parquet'}, {out / 'risk_histogram.png'}")
    return 0


def format_loops(result: RiskResult, mission: Mission, plan_id: str) -> str:
    """The printed report of --adaptive: open and closed loop side by side per level and
    beta, and the causes of the closed-loop violations."""
    table = result.table
    first = table.iloc[0]
    lines = [
        f"risk of mission {mission.name} (hash {mission.content_hash}), plan {plan_id}; "
        f"open loop: the plan as made; closed loop: re-planned for each pose known at "
        f"t = {first['observe_at']:g} s; attitude {_attitude_text(first['attitude'])}",
        f"K = {first['K']} poses per level, seed {first['seed']}, delta = {first['delta']:g}"
        f" (confidence {100 * (1 - first['delta']):g} %); robustness rho, loss Z = -rho, "
        "violation rho <= 0; VaR/CVaR of Z with DKW bounds [lower, upper].",
    ]
    for level in result.levels:
        rows = table[table["level"] == level.name]
        both = {loop: rows[rows["loop"] == loop] for loop in ("open", "closed")}
        lines.append("")
        lines += [_level_line(level.name, u) for u in level.uncertainties]
        for loop, group in both.items():
            head = group.iloc[0]
            lines.append(
                f"  {loop:>6}: mean rho {head['mean']:.4f}, P(violation) "
                f"{head['violation_probability']:.4f} [{head['violation_lower']:.4f}, "
                f"{head['violation_upper']:.4f}], lower bound of P(success) "
                f"{head['success_lower_bound']:.4f}")
        lines.append(f"  {'beta':>5} {'open VaR':>9} {'[lower,':>8} {'upper]':>7} "
                     f"{'CVaR':>7}   {'closed VaR':>10} {'[lower,':>8} {'upper]':>7} "
                     f"{'CVaR':>7}")
        for (_, o), (_, c) in zip(both["open"].iterrows(), both["closed"].iterrows(),
                                  strict=True):
            lines.append(
                f"  {o['beta']:>5.2f} {o['var']:>9.4f} {o['var_lower']:>8.4f} "
                f"{o['var_upper']:>7.4f} {o['cvar']:>7.4f}   {c['var']:>10.4f} "
                f"{c['var_lower']:>8.4f} {c['var_upper']:>7.4f} {c['cvar']:>7.4f}")
        closed = both["closed"].iloc[0]
        lines.append("  closed-loop violations by cause (fraction of all poses): " + ", ".join(
            f"{name} {closed[f'cause_{name}']:.4f}" for name in CAUSES))
    return "\n".join(lines)


def plot_loops(result: RiskResult, path: Path) -> None:
    """Histograms of the open- and closed-loop robustness per level, written atomically
    as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    levels = [level.name for level in result.levels]
    fig, axes = plt.subplots(len(levels), 1, figsize=(7, 2.2 * len(levels)), sharex=True,
                             squeeze=False)
    for ax, name in zip(axes[:, 0], levels, strict=True):
        rows = result.samples[result.samples["level"] == name]
        for column, label, color in (("robustness", "open loop", "tab:blue"),
                                     ("closed_robustness", "closed loop", "tab:green")):
            ax.hist(rows[column], bins=60, alpha=0.6, color=color, label=label)
        ax.axvline(0.0, color="k", linewidth=0.8)
        ax.set_ylabel("count")
        ax.set_title(name, fontsize=9)
        ax.legend(fontsize=7, loc="upper left")
    axes[-1, 0].set_xlabel("robustness (violation at rho <= 0)")
    fig.tight_layout()
    temporary = path.with_suffix(".tmp.png")
    fig.savefig(temporary, dpi=120)
    plt.close(fig)
    temporary.replace(path)


def format_table(result: RiskResult, mission: Mission, plan_id: str) -> str:
    """The printed report: header with units and conventions, one line per level/beta."""
    table = result.table
    first = table.iloc[0]
    lines = [
        f"risk of mission {mission.name} (hash {mission.content_hash}), plan {plan_id}",
        f"K = {first['K']} realisations per level, seed {first['seed']}, "
        f"delta = {first['delta']:g} (confidence {100 * (1 - first['delta']):g} %)",
        "conventions: robustness rho in the formula's units (metres for regions, scaled "
        "otherwise); loss Z = -rho; violation means rho <= 0.",
        "  VaR_b, CVaR_b are of Z, with [lower, upper] bounds holding jointly at confidence "
        "1 - delta (DKW band).",
        "  rho>=r: with probability >= beta the robustness is >= r (r = -VaR_b; "
        "certified r = -VaR_upper).",
        "  tail mean = -CVaR_b, mean robustness of the worst 1 - beta of realisations.",
        "  uncertainty: world-frame Gaussian, position [m, variance m^2], rpy [rad, "
        "variance rad^2].",
        "  paper q_b: the paper's VaR_b (eq. varIdeal) of rho itself, the beta-quantile of "
        "rho (= -VaR_{1-b}(Z) up to one order statistic), with its DKW [lower, upper].",
        f"  attitude: {_attitude_text(first['attitude'])}",
    ]
    for level in result.levels:
        rows = table[table["level"] == level.name]
        lines.append("")
        lines += [_level_line(level.name, u) for u in level.uncertainties]
        for semantics, group in rows.groupby("semantics", sort=False):
            head = group.iloc[0]
            lines.append(
                f"  [{semantics}] mean rho {head['mean']:.4f}, std {head['std']:.4f}; "
                f"support of rho [{head['support_rho_min']:g}, {head['support_rho_max']:g}]; "
                f"P(violation) {head['violation_probability']:.4f} "
                f"[{head['violation_lower']:.4f}, {head['violation_upper']:.4f}]")
            lines.append(f"  {'beta':>5} {'VaR':>8} {'[lower,':>9} {'upper]':>8} "
                         f"{'CVaR':>8} {'[lower,':>9} {'upper]':>8} {'rho>=r':>8} "
                         f"{'certified':>9} {'tail mean':>9} {'paper q_b':>9} "
                         f"{'[lower,':>9} {'upper]':>8}")
            for _, row in group.iterrows():
                lines.append(
                    f"  {row['beta']:>5.2f} {row['var']:>8.4f} {row['var_lower']:>9.4f} "
                    f"{row['var_upper']:>8.4f} {row['cvar']:>8.4f} {row['cvar_lower']:>9.4f} "
                    f"{row['cvar_upper']:>8.4f} {row['robustness_at_least']:>8.4f} "
                    f"{row['robustness_at_least_certified']:>9.4f} "
                    f"{row['robustness_tail_mean']:>9.4f} {row['paper_var_rho']:>9.4f} "
                    f"{row['paper_var_rho_lower']:>9.4f} {row['paper_var_rho_upper']:>8.4f}")
            lines.append(f"  {head['verdict']} (lower bound of P(success) "
                         f"{head['success_lower_bound']:.4f})")
    return "\n".join(lines)


def _attitude_text(attitude: str) -> str:
    return {"sampled": "sampled (roll, pitch, yaw drawn from each level's Gaussian)",
            "mean": "held at its mean (rpy variance 0)",
            "zero": "held at zero (rpy mean and variance 0)"}[attitude]


def _vec(values) -> str:
    return "(" + ", ".join(f"{v:g}" for v in values) + ")"


def plot_histogram(result: RiskResult, path: Path) -> None:
    """Histogram of the robustness per level (paper Fig. histogram), VaR marked as the
    robustness level -VaR_beta; written atomically as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    levels = [level.name for level in result.levels]
    fig, axes = plt.subplots(len(levels), 1, figsize=(7, 2.2 * len(levels)), sharex=True,
                             squeeze=False)
    semantics = "smooth" if "smooth" in set(result.table["semantics"]) else "exact"
    for ax, name in zip(axes[:, 0], levels, strict=True):
        counts, edges = result.histograms[name]
        ax.stairs(counts, edges, fill=True, color="tab:blue", alpha=0.75)
        rows = result.table[(result.table["level"] == name)
                            & (result.table["semantics"] == semantics)]
        colors = iter(["tab:orange", "tab:red", "tab:purple", "tab:brown", "tab:green"])
        for _, row in rows.iterrows():
            ax.axvline(-row["var"], color=next(colors, "k"), linestyle="--",
                       label=f"-VaR$_{{{row['beta']:g}}}$ = {-row['var']:.3f}")
        ax.axvline(0.0, color="k", linewidth=0.8)
        ax.set_ylabel("count")
        ax.set_title(f"{name}", fontsize=9)
        ax.legend(fontsize=7, loc="upper left")
    column = "smooth robustness" if semantics == "smooth" else "robustness"
    axes[-1, 0].set_xlabel(f"{column} (loss Z = -rho; violation at rho <= 0)")
    fig.tight_layout()
    temporary = path.with_suffix(".tmp.png")
    fig.savefig(temporary, dpi=120)
    plt.close(fig)
    temporary.replace(path)


__all__ = ["format_table", "plot_histogram", "register", "run_risk"]


def _level_line(name: str, u) -> str:
    """One uncertainty of a risk level as the printed table's header shows it."""
    return (f"level {name}: {u.frame} position mean {_vec(u.position_mean)} m "
            f"variance {_vec(u.position_variance)} m^2; rpy mean {_vec(u.rpy_mean)} rad "
            f"variance {_vec(u.rpy_variance)} rad^2")
