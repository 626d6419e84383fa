"""The report's figures (`report`), each a PNG embedded as base64 at 900 px wide, with a
title saying what it shows and axes in units: VaR/CVaR per level and beta, robustness
histograms per level, planned 3-D paths per approach, recovery solve times per plan."""

from __future__ import annotations

import base64
import html
import io
from collections.abc import Callable, Mapping

import numpy as np
import pandas as pd
from PIL import Image

from stlmission.experiments.sweep.findings import Comparison, Findings, plan_labels

__all__ = ["comparison_figure", "figures_section", "stages_figure"]

_FIGURE_WIDTH_PX = 900


def _figure_html(figure, title: str) -> str:
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    width = Image.open(io.BytesIO(buffer.getvalue())).width
    if width < _FIGURE_WIDTH_PX:  # drawn again finer: never blown up blurred when shown
        buffer = io.BytesIO()
        figure.savefig(buffer, format="png", dpi=110 * 1.05 * _FIGURE_WIDTH_PX / width,
                       bbox_inches="tight")
    plt.close(figure)
    data = base64.b64encode(buffer.getvalue()).decode()
    return (f'<figure class="figure"><img alt="{html.escape(title)}" '
            f'width="{_FIGURE_WIDTH_PX}" src="data:image/png;base64,{data}">'
            f"<figcaption>{html.escape(title)}</figcaption></figure>")


def _panels(count: int, width: float = 6.0, height: float = 4.2, columns: int = 2,
            **kwargs):
    """A figure with ``count`` panels, ``columns`` per row; returns (figure, axes)."""
    import matplotlib.pyplot as plt

    columns = min(count, columns)
    rows = -(-count // columns)
    figure, axes = plt.subplots(rows, columns, figsize=(width * columns, height * rows),
                                squeeze=False, **kwargs)
    flat = list(axes.ravel())
    for axis in flat[count:]:
        axis.set_visible(False)
    return figure, flat[:count]



def _finite(values: pd.Series) -> np.ndarray:
    array = values.to_numpy(dtype=float)
    return np.where(np.isfinite(array), array, np.nan)


def _by_plan(frame: pd.DataFrame) -> list[tuple[str, pd.DataFrame]]:
    """``frame``'s rows per plan (per cell, ``run_id``: a label can name several cells), in
    the order of their labels, each with its label."""
    key = "run_id" if "run_id" in frame else "label"
    parts = [(str(part["label"].iloc[0]), part)
             for _, part in frame.groupby(key, sort=False)]
    return sorted(parts, key=lambda item: item[0])


def _risk_figure(risk: pd.DataFrame) -> str:
    plans = _by_plan(risk)
    figure, axes = _panels(len(plans))
    for axis, (label, part) in zip(axes, plans, strict=True):
        levels = list(dict.fromkeys(part["level"]))
        x = np.arange(len(levels))
        for offset, (beta, rows) in enumerate(part.groupby("beta")):
            rows = rows.set_index("level").reindex(levels)
            shift = (offset - 1) * 0.12
            for name, marker in (("var", "o"), ("cvar", "s")):
                value = _finite(rows[name])
                low = value - _finite(rows[f"{name}_lower"])
                high = _finite(rows[f"{name}_upper"]) - value
                axis.errorbar(x + shift + (0.04 if name == "cvar" else 0), value,
                              yerr=[np.nan_to_num(low), np.nan_to_num(high)], fmt=marker,
                              capsize=3, label=f"{name.upper()} beta={beta:g}")
        axis.set_xticks(x, levels)
        axis.set_xlabel("uncertainty level (operator position variance)")
        axis.set_title(label, fontsize=10)
        axis.set_ylabel("loss Z = -robustness [m]")
        axis.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    figure.suptitle("VaR and CVaR of the loss per level and beta (bars: DKW bounds; "
                    "CVaR upper bounds that are infinite are not drawn)")
    figure.tight_layout()
    return _figure_html(figure, "VaR and CVaR per level and beta with bounds")


def _samples_section(samples: pd.DataFrame) -> str:
    plans = _by_plan(samples.assign(label=plan_labels(samples)))
    figure, axes = _panels(len(plans))
    for axis, (label, part) in zip(axes, plans, strict=True):
        for level, rows in part.groupby("level", sort=False):
            axis.hist(rows["robustness"], bins=50, alpha=0.5, label=str(level))
        axis.axvline(0.0, color="k", linewidth=0.8)
        axis.set_title(label, fontsize=10)
        axis.set_xlabel("robustness of a realisation [m] (< 0: violated)")
        axis.set_ylabel("realisations")
    axes[0].legend(title="level", fontsize=8)
    figure.suptitle("Robustness of the plan under the sampled operator poses")
    figure.tight_layout()
    return "<h3>Robustness under uncertainty</h3>" + _figure_html(
        figure, "Histograms of the robustness per uncertainty level")


def _trajectories_section(trajectories: pd.DataFrame) -> str:
    names = next((names for names in (("p_x", "p_y", "p_z"), ("x", "y", "z"))
                  if set(names) <= set(trajectories.columns)), None)
    if names is None:
        return "<h3>Trajectories</h3><p>No position columns (p_x, p_y, p_z).</p>"
    first = trajectories.drop_duplicates("plan_key")[["plan_key", "run_id"]]
    trajectories = trajectories.merge(first, on=["plan_key", "run_id"])  # one run per plan
    trajectories = trajectories.assign(
        label=plan_labels(trajectories.drop(columns=["seed"], errors="ignore")))
    group = "param_approach" if "param_approach" in trajectories else None
    panels = sorted(set(trajectories[group])) if group else ["all"]
    figure, axes = _panels(len(panels), 6.0, 5.0, subplot_kw={"projection": "3d"})
    for axis, panel in zip(axes, panels, strict=True):
        part = trajectories[trajectories[group] == panel] if group else trajectories
        for (label, _), rows in part.groupby(["label", "plan_key"]):
            axis.plot(rows[names[0]], rows[names[1]], rows[names[2]], label=label)
        axis.set_title(f"approach {panel}" if group else "planned paths", fontsize=10)
        axis.set_xlabel("x [m]")
        axis.set_ylabel("y [m]")
        axis.set_zlabel("z [m]")
        axis.legend(fontsize=8)
    figure.suptitle("Planned 3-D paths, one line per plan")
    return "<h3>Trajectories</h3>" + _figure_html(figure, "Planned 3-D paths per approach")


def _replans_section(replans: pd.DataFrame | None) -> str:
    import matplotlib.pyplot as plt

    if replans is None or replans.empty or "solve_time" not in replans:
        return "<h3>Replanning times</h3><p>No replanning events.</p>"
    replans = replans.assign(label=plan_labels(replans.drop(columns=["seed"],
                                                            errors="ignore")))
    labels = list(dict.fromkeys(replans["label"]))
    times = [1e3 * replans.loc[replans["label"] == lab, "solve_time"].dropna()
             for lab in labels]
    figure, axis = plt.subplots(figsize=(max(6.0, 1.5 * len(labels) + 2), 4.5))
    axis.boxplot(times)
    for i, values in enumerate(times, start=1):  # every solve as a point: n is small
        axis.plot(np.full(len(values), i), values, "o", color="tab:blue", alpha=0.5)
    axis.set_xticks(range(1, len(labels) + 1),
                    [f"{lab}\n(n = {len(v)})" for lab, v in zip(labels, times, strict=True)])
    axis.set_ylabel("recovery solve time [ms]")
    axis.set_title("Solve time of every replanning event, per plan")
    axis.grid(True, axis="y", alpha=0.3)
    return "<h3>Replanning times</h3>" + _figure_html(figure, "Replanning times")


def comparison_figure(comparison: Comparison) -> str:
    """The change of every plan figure from the first value of the axis to each other
    one, in the figure's own unit: one panel per figure, one bar per setting of the other
    axes (so a 0.03 % energy change is as readable as a 1.5 Hz rotor-speed change)."""
    values = [c for c in comparison.table.columns if c not in ("with", "figure")]
    base, others = values[0], values[1:]
    table = comparison.table
    groups = list(dict.fromkeys(table["with"]))
    figures = list(dict.fromkeys(table["figure"]))
    bars = [(group, other) for group in groups for other in others]
    names = [f"{other}" + (f" ({group})" if group != "all" else "") for group, other in bars]
    figure, axes = _panels(len(figures), 4.5, 0.35 * len(bars) + 1.6, columns=3)
    for axis, name in zip(axes, figures, strict=True):
        rows = table[table["figure"] == name].set_index("with")
        change = [float(rows.at[group, other] - rows.at[group, base]) for group, other in bars]
        axis.barh(range(len(bars)), change, color=["tab:blue" if c >= 0 else "tab:orange"
                                                    for c in change])
        axis.set_yticks(range(len(bars)), names, fontsize=8)
        axis.invert_yaxis()
        axis.axvline(0.0, color="k", linewidth=0.8)
        axis.locator_params(axis="x", nbins=4)  # long tick labels must not overlap
        axis.set_xlabel(f"change of the {name}")
        axis.grid(True, axis="x", alpha=0.3)
    figure.suptitle(f"What changes with {comparison.axis}: each plan figure at {', '.join(others)}"
                    f" minus its value at {base}")
    figure.tight_layout()
    return _figure_html(figure, f"Change of the plan figures with {comparison.axis}")


def stages_figure(stages: pd.DataFrame) -> str:
    """Wall time by stage, summed over the cells [s]."""
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(9, 0.6 * len(stages) + 1.5))
    axis.barh(stages["stage"], stages["total_s"], color="tab:gray")
    for y, (total, cells) in enumerate(zip(stages["total_s"], stages["cells"], strict=True)):
        axis.text(total, y, f" {total:.1f} s ({int(cells)} cells)", va="center", fontsize=9)
    axis.invert_yaxis()
    axis.set_xlabel("wall time summed over the cells [s]")
    axis.set_title("Where the sweep's time went, by stage")
    axis.margins(x=0.25)
    return _figure_html(figure, "Wall time by stage")


def figures_section(data: Mapping[str, pd.DataFrame | None], findings: Findings) -> str:
    parts = ['<section id="figures"><h2>Figures</h2>']
    builders: list[tuple[str, Callable[[], str]]] = []
    if findings.risk is not None:
        builders.append(("Risk", lambda: "<h3>Risk (loss Z = -robustness)</h3>"
                         + _risk_figure(findings.risk)))
    if data.get("samples") is not None and len(data["samples"]):
        builders.append(("samples", lambda: _samples_section(data["samples"])))
    if data.get("trajectories") is not None and len(data["trajectories"]):
        builders.append(("trajectories", lambda: _trajectories_section(data["trajectories"])))
    if data.get("flights") is not None or data.get("replans") is not None:
        builders.append(("replans", lambda: _replans_section(data.get("replans"))))
    for kind, builder in builders:
        try:
            parts.append(builder())
        except Exception as error:  # one bad figure must not lose the report
            parts.append(f"<h3>{kind}</h3><p>could not draw: "
                         f"{html.escape(f'{type(error).__name__}: {error}')}</p>")
    return "".join(parts) + "</section>"


