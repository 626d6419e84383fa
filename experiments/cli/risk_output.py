"""What `stlmission risk` prints and plots: the risk table (open/closed loop and the
paper's quantity side by side), the histogram of the robustness and the loops figure."""

from __future__ import annotations

from pathlib import Path

from stlmission.experiments.risk.analysis import RiskResult
from stlmission.experiments.risk.causes import CAUSES
from stlmission.mission import Mission

__all__ = ["format_loops", "format_table", "plot_histogram", "plot_loops"]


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



def _level_line(name: str, u) -> str:
    """One uncertainty of a risk level as the printed table's header shows it."""
    return (f"level {name}: {u.frame} position mean {_vec(u.position_mean)} m "
            f"variance {_vec(u.position_variance)} m^2; rpy mean {_vec(u.rpy_mean)} rad "
            f"variance {_vec(u.rpy_variance)} rad^2")
