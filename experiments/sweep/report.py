"""`stlmission report FOLDER`: one self-contained HTML file from a sweep's Parquet files.

The report reads only the datasets under the folder (`records`), never a mission or a
plan, and shows whichever kinds exist:

* runs: status counts and every cell (params, w, seed, status, error, wall time);
* plans: robustness, solver status and planning time per cell; a planning-time figure;
  the energy comparison across energy weights w (e.g. w = 0 vs 0.5) from the planner's
  energy column (any plans column whose name contains "energy" other than the weight);
* risk: VaR and CVaR of the loss Z = -robustness per level and beta with their
  confidence bounds (table and figure);
* samples: robustness histograms per level, one panel per plan;
* flights and replans: per plan the number of flights, the smallest surrogate critical
  robustness rho_hat flown, replanning events and fallbacks; box plots of the
  replanning solve times;
* trajectories: 3-D paths, one panel per approach preference (``param_approach``; one
  panel when the sweep has no such param), one line per plan.

Figures are PNG embedded as base64, so the HTML file is all one needs to share.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from stlmission.experiments.sweep.atomic_write import write_atomically
from stlmission.experiments.sweep.records import read_records

__all__ = ["plan_labels", "write_report"]

_MAX_TABLE_ROWS = 200


def _figure_html(figure, title: str) -> str:
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=90, bbox_inches="tight")
    plt.close(figure)
    data = base64.b64encode(buffer.getvalue()).decode()
    return (f'<figure><img alt="{html.escape(title)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{html.escape(title)}</figcaption></figure>")


def _table_html(frame: pd.DataFrame) -> str:
    shown = frame.head(_MAX_TABLE_ROWS)
    note = (f"<p>first {_MAX_TABLE_ROWS} of {len(frame)} rows</p>"
            if len(frame) > _MAX_TABLE_ROWS else "")
    return shown.to_html(index=False, float_format=lambda v: f"{v:.4g}", na_rep="",
                         border=0, classes="table") + note


def _param_columns(frame: pd.DataFrame) -> list[str]:
    return [c for c in frame.columns if c.startswith("param_")]


def plan_labels(frame: pd.DataFrame) -> pd.Series:
    """A short label per row: the swept params and w (and the seed when the rows have
    several), e.g. ``approach=left w=0.5``."""
    params = _param_columns(frame)
    seeds = "seed" in frame.columns and frame["seed"].nunique() > 1

    def label(row: pd.Series) -> str:
        parts = [f"{c[len('param_'):]}={row[c]}" for c in params if pd.notna(row[c])]
        weight = row.get("energy_weight", math.nan)
        if weight is not None and not pd.isna(weight):
            parts.append(f"w={float(weight):g}")
        if seeds:
            parts.append(f"seed={row['seed']}")
        if not parts:
            parts.append(str(row.get("mission", "")))
        return " ".join(parts)

    return frame.apply(label, axis=1) if len(frame) else pd.Series([], dtype=str)


def _panels(count: int, width: float = 4.5, height: float = 3.2, **kwargs):
    """A figure with ``count`` panels, at most four per row; returns (figure, axes)."""
    import matplotlib.pyplot as plt

    columns = min(count, 4)
    rows = -(-count // columns)
    figure, axes = plt.subplots(rows, columns, figsize=(width * columns, height * rows),
                                squeeze=False, **kwargs)
    flat = list(axes.ravel())
    for axis in flat[count:]:
        axis.set_visible(False)
    return figure, flat[:count]


def _runs_section(runs: pd.DataFrame) -> str:
    counts = runs["status"].value_counts().rename_axis("status").reset_index(name="cells")
    columns = ["run_id", "mission", *_param_columns(runs), "energy_weight", "seed", "status",
               "stage", "error", "wall_time"]
    return ("<h2>Runs</h2>" + _table_html(counts)
            + _table_html(runs[[c for c in columns if c in runs.columns]]))


def _energy_column(plans: pd.DataFrame) -> str | None:
    candidates = [c for c in plans.columns if "energy" in c.lower()
                  and c != "energy_weight" and pd.api.types.is_numeric_dtype(plans[c])]
    preferred = [c for c in candidates if c.lower() in ("energy", "summary_energy")]
    return (preferred or candidates or [None])[0]


def _plans_section(plans: pd.DataFrame) -> str:
    import matplotlib.pyplot as plt

    plans = plans.assign(label=plan_labels(plans))
    columns = ["label", "seed", "plan_key", "status", "success", "robustness", "solve_time",
               "cached"]
    energy = _energy_column(plans)
    if energy:
        columns.append(energy)
    parts = ["<h2>Plans</h2>", _table_html(plans[[c for c in columns if c in plans.columns]])]
    unique = plans.drop_duplicates("plan_key")
    figure, axis = plt.subplots(figsize=(max(4, 0.8 * len(unique) + 2), 3))
    axis.bar(unique["label"], unique["solve_time"])
    axis.set_ylabel("planning time [s]")
    axis.tick_params(axis="x", rotation=45)
    parts.append(_figure_html(figure, "Planning time per plan (solve of the cached plan)"))
    good = unique[unique["success"].fillna(False).astype(bool)] if "success" in unique else unique
    if energy and good["energy_weight"].notna().any():
        others = [c for c in _param_columns(good)]
        group = good.assign(
            group=unique.apply(lambda r: " ".join(f"{c[6:]}={r[c]}" for c in others) or "all",
                               axis=1))
        pivot = group.pivot_table(index="group", columns="energy_weight", values=energy,
                                  aggfunc="mean")
        rob = group.pivot_table(index="group", columns="energy_weight", values="robustness",
                                aggfunc="mean")
        parts.append("<h3>Energy comparison</h3>")
        if len(good) < len(unique):
            parts.append(f"<p>{len(unique) - len(good)} plan(s) that did not succeed are "
                         f"left out.</p>")
        parts.append(_table_html(pivot.add_prefix(f"{energy} w=").join(
            rob.add_prefix("robustness w=")).reset_index()))
        figure, axis = plt.subplots(figsize=(6, 3))
        pivot.plot.bar(ax=axis)
        axis.set_ylabel(energy)
        axis.legend(title="w")
        axis.tick_params(axis="x", rotation=0)
        parts.append(_figure_html(figure, f"Energy ({energy}) by energy weight w"))
    elif not energy:
        parts.append("<p>No energy column in the plans records: no energy comparison.</p>")
    return "".join(parts)


def _finite(values: pd.Series) -> np.ndarray:
    array = values.to_numpy(dtype=float)
    return np.where(np.isfinite(array), array, np.nan)


def _risk_section(risk: pd.DataFrame) -> str:

    risk = risk.assign(label=plan_labels(risk))
    if "semantics" in risk:
        risk = risk[risk["semantics"] == "exact"]
    columns = ["label", "seed", "level", "K", "beta", "var", "var_lower", "var_upper", "cvar",
               "cvar_lower", "cvar_upper", "robustness_at_least_certified",
               "violation_probability", "verdict"]
    parts = ["<h2>Risk (loss Z = -robustness)</h2>",
             "<p>VaR and CVaR of Z at each level and beta; bounds hold with confidence "
             "1 - delta (DKW band). An infinite CVaR upper bound means the robustness has no "
             "finite lower support.</p>",
             _table_html(risk[[c for c in columns if c in risk.columns]])]
    labels = sorted(set(risk["label"]))
    figure, axes = _panels(len(labels))
    for axis, label in zip(axes, labels, strict=True):
        part = risk[risk["label"] == label]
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
                              capsize=3, label=f"{name.upper()} b={beta:g}")
        axis.set_xticks(x, levels)
        axis.set_title(label, fontsize=9)
        axis.set_ylabel("loss Z")
    axes[0].legend(fontsize=7)
    figure.tight_layout()
    parts.append(_figure_html(figure, "VaR and CVaR per level and beta with bounds"))
    return "".join(parts)


def _samples_section(samples: pd.DataFrame) -> str:

    samples = samples.assign(label=plan_labels(samples))
    labels = sorted(set(samples["label"]))
    figure, axes = _panels(len(labels))
    for axis, label in zip(axes, labels, strict=True):
        part = samples[samples["label"] == label]
        for level, rows in part.groupby("level", sort=False):
            axis.hist(rows["robustness"], bins=50, alpha=0.5, label=str(level))
        axis.axvline(0.0, color="k", linewidth=0.8)
        axis.set_title(label, fontsize=9)
        axis.set_xlabel("robustness")
    axes[0].legend(fontsize=7)
    figure.tight_layout()
    return "<h2>Robustness under uncertainty</h2>" + _figure_html(
        figure, "Histograms of the robustness per uncertainty level")


def _replans_section(replans: pd.DataFrame, flights: pd.DataFrame | None) -> str:
    import matplotlib.pyplot as plt

    parts = ["<h2>Flights and replanning</h2>"]
    if flights is not None:
        flights = flights.assign(label=plan_labels(flights))
        table = flights.groupby("label")["flight"].nunique().rename("flights").to_frame()
        if "rho_hat" in flights:  # the surrogate critical robustness along each flight
            per_flight = flights.groupby(["label", "run_id", "flight"])["rho_hat"].min()
            table["min_rho_hat"] = per_flight.groupby("label").min()
            table["median_flight_min_rho_hat"] = per_flight.groupby("label").median()
        if replans is not None and len(replans):
            events = replans.assign(label=plan_labels(replans)).groupby("label")
            table["replanning_events"] = events.size()
            if "fallback" in replans:
                table["fallbacks"] = events["fallback"].sum()
        parts.append(_table_html(table.reset_index()))
    if replans is None or replans.empty or "solve_time" not in replans:
        parts.append("<p>No replanning events.</p>")
        return "".join(parts)
    replans = replans.assign(label=plan_labels(replans))
    summary = replans.groupby("label")["solve_time"].describe(percentiles=[0.5, 0.95])
    parts.append(_table_html(summary.reset_index()))
    labels = list(dict.fromkeys(replans["label"]))
    figure, axis = plt.subplots(figsize=(max(4, 1.2 * len(labels) + 2), 3.2))
    axis.boxplot([replans.loc[replans["label"] == lab, "solve_time"].dropna() for lab in labels])
    axis.set_xticks(range(1, len(labels) + 1), labels)
    axis.set_ylabel("replanning solve time [s]")
    axis.tick_params(axis="x", rotation=30)
    parts.append(_figure_html(figure, "Replanning times"))
    return "".join(parts)


def _trajectories_section(trajectories: pd.DataFrame) -> str:

    names = next((names for names in (("p_x", "p_y", "p_z"), ("x", "y", "z"))
                  if set(names) <= set(trajectories.columns)), None)
    if names is None:
        return "<h2>Trajectories</h2><p>No position columns (p_x, p_y, p_z).</p>"
    first = trajectories.drop_duplicates("plan_key")[["plan_key", "run_id"]]
    trajectories = trajectories.merge(first, on=["plan_key", "run_id"])  # one run per plan
    trajectories = trajectories.assign(
        label=plan_labels(trajectories.drop(columns=["seed"], errors="ignore")))
    group = "param_approach" if "param_approach" in trajectories else None
    panels = sorted(set(trajectories[group])) if group else ["all"]
    figure, axes = _panels(len(panels), 4.5, 4.0, subplot_kw={"projection": "3d"})
    for axis, panel in zip(axes, panels, strict=True):
        part = trajectories[trajectories[group] == panel] if group else trajectories
        for (label, _), rows in part.groupby(["label", "plan_key"]):
            axis.plot(rows[names[0]], rows[names[1]], rows[names[2]], label=label)
        axis.set_title(f"approach {panel}" if group else "trajectories", fontsize=9)
        axis.set_xlabel("x [m]")
        axis.set_ylabel("y [m]")
        axis.set_zlabel("z [m]")
        axis.legend(fontsize=6)
    return "<h2>Trajectories</h2>" + _figure_html(figure, "Planned 3-D paths per approach")


_STYLE = """body{font-family:sans-serif;margin:2em;max-width:1400px}
table{border-collapse:collapse;font-size:12px;margin:0.5em 0}
td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}
figure{margin:1em 0}img{max-width:100%}"""


def _stderr(line: str) -> None:
    print(line, file=sys.stderr)


def write_report(folder: str | Path, output: str | Path | None = None,
                 warn: Callable[[str], None] = _stderr) -> Path:
    """Write ``folder/report.html`` (or ``output``; an existing folder there gets
    ``report.html`` inside it) from the Parquet datasets under ``folder``; returns its
    path. A record file that cannot be read, or no longer matches its content hash, is
    one ``warn`` line naming it and is left out (the report says how many).

    Raises:
        OSError: ``output`` cannot be written (nothing is left behind).
    """
    import matplotlib

    matplotlib.use("Agg")
    folder = Path(folder)
    output = Path(output) if output is not None else folder / "report.html"
    if output.is_dir():
        output = output / "report.html"
    skipped: list[Path] = []

    def skip(path: Path, reason: str) -> None:
        skipped.append(path)
        warn(f"stlmission: warning: skipped record {path}: it {reason}")

    data = {kind: read_records(folder, kind, on_skipped=skip) for kind in
            ("runs", "plans", "trajectories", "risk", "replans")}
    # the big ones: only the columns the report draws
    labels = ("run_id", "mission", "energy_weight", "seed", "plan_key")
    data["samples"] = read_records(folder, "samples", (*labels, "level", "robustness"),
                                   ("param_",), on_skipped=skip)
    data["flights"] = read_records(folder, "flights", (*labels, "flight", "rho_hat"),
                                   ("param_",), on_skipped=skip)
    sections = []
    meta = {}
    runs = data["runs"]
    if runs is not None and len(runs):
        meta = {"sweep": ", ".join(sorted(set(runs["sweep"]))),
                "config hash": ", ".join(sorted(set(runs["config_hash"]))),
                "package version": ", ".join(sorted(set(runs["package_version"]))),
                "cells": len(runs)}
        sections.append(_runs_section(runs))
    builders = (("plans", _plans_section), ("risk", _risk_section),
                ("samples", _samples_section), ("trajectories", _trajectories_section))
    for kind, builder in builders:
        frame = data[kind]
        if frame is not None and len(frame):
            try:
                sections.append(builder(frame))
            except Exception as error:  # one bad section must not lose the report
                sections.append(f"<h2>{kind}</h2><p>could not draw: "
                                f"{html.escape(f'{type(error).__name__}: {error}')}</p>")
    if data["flights"] is not None or data["replans"] is not None:
        try:
            sections.append(_replans_section(data["replans"], data["flights"]))
        except Exception as error:
            sections.append(f"<h2>replans</h2><p>could not draw: {html.escape(str(error))}</p>")
    if not sections:
        sections.append("<p>No records found.</p>")
    if skipped:
        items = "".join(f"<li>{html.escape(str(path))}</li>" for path in skipped)
        sections.insert(0, f"<p><strong>{len(skipped)} record file(s) skipped</strong> "
                           f"(unreadable or changed since the sweep wrote them; "
                           f"<code>stlmission sweep CONFIG --resume</code> recomputes "
                           f"their cells):</p><ul>{items}</ul>")
    header = "".join(f"<li>{html.escape(k)}: {html.escape(str(v))}</li>" for k, v in meta.items())
    text = (f"<!doctype html><html><head><meta charset='utf-8'><title>stlmission report"
            f"</title><style>{_STYLE}</style></head><body><h1>stlmission sweep report</h1>"
            f"<p>{html.escape(str(folder.resolve()))}</p><ul>{header}</ul>"
            + "".join(sections)
            + f"<script type='application/json' id='meta'>{json.dumps(meta)}</script>"
            + "</body></html>")
    return write_atomically(output, lambda temporary: temporary.write_text(text))
