"""`stlmission report FOLDER`: one self-contained HTML file from a sweep's Parquet files.

The report reads only the datasets under the folder (`records`), never a mission or a
plan, and of them only the cells that ``sweep.json`` names (the last config run into the
folder, every session of it; `manifests.SweepManifest`); the records other configs left
there are counted and left out. It opens with the findings (`findings.compute_findings`):
a few sentences, then per plan (one row each: `plan_labels` names the mission, params,
method, plan options and w that tell it apart) its verified robustness and margins, the
risk in the paper's layout (levels x beta: VaR and CVaR with their DKW bounds,
P(violation) with its Clopper-Pearson interval), the flights' outcome and the wall time by
stage; then the comparisons along what the sweep varies (w, the method, each param and
plan option, the level) with the change in words; then the figures (900 px wide): risk
per level, robustness histograms, planned paths, replanning times; last the raw tables,
folded (`<details>`), the runs table with one anchor per run id (``#run-<run_id>``) that
the summary's run ids link to.

Figures are PNG embedded as base64, so the HTML file is all one needs to share.
"""

from __future__ import annotations

import html
import json
import math
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from stlmission.experiments.sweep.atomic_write import write_atomically
from stlmission.experiments.sweep.findings import Findings, compute_findings, plan_labels
from stlmission.experiments.sweep.manifests import (
    SWEEP_MANIFEST,
    ManifestError,
    SweepManifest,
    read_sweep_manifest,
)
from stlmission.experiments.sweep.plan_labels import OPTION_PREFIX
from stlmission.experiments.sweep.records import other_files, read_records
from stlmission.experiments.sweep.report_figures import (
    comparison_figure,
    figures_section,
    stages_figure,
)

__all__ = ["plan_labels", "write_report"]

# display formats of the summary's columns (name -> (header, format))
_COLUMNS: dict[str, tuple[str, str]] = {
    "robustness": ("robustness [m]", ".3f"),
    "least_margin": ("least margin [m]", ".3f"),
    "least_margin_predicate": ("at predicate", ""),
    "energy_normalised": ("energy [x hovering]", ".4f"),
    "energy": ("energy [J]", ".5g"),
    "peak_rotor_speed": ("peak rotor speed [Hz]", ".1f"),
    "peak_speed": ("peak speed [m/s]", ".2f"),
    "path_length": ("path length [m]", ".2f"),
    "rotor_rate_rms": ("RMS rotor-speed rate [Hz/s]", ".1f"),
    "acceleration_peak": ("peak acceleration [m/s^2]", ".2f"),
    "least_rho_hat": ("least critical margin rho_hat [m]", ".3f"),
    "solve_time_median_ms": ("recovery solve median [ms]", ".1f"),
    "solve_time_max_ms": ("recovery solve max [ms]", ".1f"),
    "least_mission_robustness": ("least mission robustness [m]", ".3f"),
    "total_s": ("total [s]", ".1f"),
    "max_s": ("longest cell [s]", ".1f"),
    "cpu_s": ("CPU [s]", ".1f"),
}


def _cell(value: object, spec: str = "") -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (float, np.floating)):
        if math.isinf(value):
            return "&infin;" if value > 0 else "-&infin;"
        return format(float(value), spec or ".4g")
    return html.escape(str(value))


def _table_html(frame: pd.DataFrame, link_runs: bool = False,
                anchor_runs: bool = False, float_spec: str = "") -> str:
    """An HTML table; ``link_runs`` makes run ids links to ``#run-ID``, ``anchor_runs``
    gives the first row of each run id the anchor ``run-ID``; ``float_spec`` formats the
    numbers of columns without their own format (default 4 significant digits)."""
    headers = "".join(f"<th>{html.escape(_COLUMNS.get(c, (c, ''))[0])}</th>"
                      for c in frame.columns)
    rows, anchored = [], set()
    for record in frame.itertuples(index=False):
        cells = []
        attributes = ""
        for column, value in zip(frame.columns, record, strict=True):
            text = _cell(value, _COLUMNS.get(column, ("", float_spec))[1])
            if column == "run_id" and isinstance(value, str):
                if link_runs:
                    text = f'<a href="#run-{text}">{text}</a>'
                if anchor_runs and value not in anchored:
                    anchored.add(value)
                    attributes = f' id="run-{text}"'
            cells.append(f"<td>{text}</td>")
        rows.append(f"<tr{attributes}>{''.join(cells)}</tr>")
    return (f'<table class="table"><thead><tr>{headers}</tr></thead>'
            f"<tbody>{''.join(rows)}</tbody></table>")


def _param_columns(frame: pd.DataFrame) -> list[str]:
    return [c for c in frame.columns if c.startswith("param_")]


# --------------------------------------------------------------------------- summary


def _interval(value: float, low: float, high: float, spec: str, scale: float = 1.0) -> str:
    return (f"{_cell(value * scale, spec)} "
            f"[{_cell(low * scale, spec)}, {_cell(high * scale, spec)}]")


def _risk_layout(risk: pd.DataFrame) -> str:
    """Per plan: one row per level, per beta VaR and CVaR [m] with bounds, then
    P(violation) [%] with its interval (as in the paper's risk table)."""
    parts = []
    betas = sorted(risk["beta"].unique())
    plan = "run_id" if "run_id" in risk else "label"  # a label can name several cells
    for _, part in risk.groupby(plan, sort=False):
        label = part["label"].iloc[0]
        head = "".join(f"<th>VaR b={b:g} [m]</th><th>CVaR b={b:g} [m]</th>" for b in betas)
        rows = []
        for level, rows_of_level in part.groupby("level", sort=False):
            by_beta = rows_of_level.set_index("beta")
            cells = []
            for b in betas:
                if b not in by_beta.index:
                    cells.append("<td></td><td></td>")
                    continue
                r = by_beta.loc[b]
                var = _interval(r["var"], r["var_lower"], r["var_upper"], ".3f")
                cvar = _interval(r["cvar"], r["cvar_lower"], r["cvar_upper"], ".3f")
                cells.append(f"<td>{var}</td><td>{cvar}</td>")
            first = rows_of_level.iloc[0]
            violation = _interval(first["violation_probability"], first["violation_lower"],
                                  first["violation_upper"], ".1f", 100.0)
            rows.append(f"<tr><th>{html.escape(str(level))}</th><td>{int(first['K'])}</td>"
                        f"{''.join(cells)}<td>{violation}</td></tr>")
        run = html.escape(str(part["run_id"].iloc[0]))
        parts.append(f'<h4>{html.escape(str(label))} (run <a href="#run-{run}">{run}</a>)'
                     f'</h4><table class="table"><thead><tr><th>level</th><th>K</th>{head}'
                     f"<th>P(violation) [%]</th></tr></thead><tbody>{''.join(rows)}"
                     f"</tbody></table>")
    return ("<h3>Risk of the loss Z = -robustness, per level and beta</h3><p>value "
            "[lower, upper]: VaR and CVaR bounds hold with confidence 1 - delta (DKW band; "
            "an infinite CVaR upper bound means the robustness has no finite lower "
            "support), P(violation) with its Clopper-Pearson interval.</p>" + "".join(parts))


def _summary_section(findings: Findings) -> str:
    items = "".join(f"<li>{html.escape(s)}</li>" for s in findings.sentences)
    parts = [f'<section id="summary"><h2>Summary</h2><ul class="findings">{items}</ul>']
    if findings.plans is not None:
        plans = findings.plans.drop(columns=["plan_key", "status", "energy_weight", "mission",
                                             "plan_method"],
                                    errors="ignore")  # the label names the swept values
        plans = plans.drop(columns=[*_param_columns(plans),
                                    *(c for c in plans if c.startswith(OPTION_PREFIX))])
        plans = plans.drop(columns=[c for c in plans if c.startswith("margin_")])
        parts += ["<h3>Plans</h3>", _table_html(plans, link_runs=True)]
        margins = findings.plans[["label", *[c for c in findings.plans
                                             if c.startswith("margin_")]]]
        if margins.shape[1] > 1:
            margins = margins.rename(columns=lambda c: c.replace("margin_", "") + " [m]"
                                     if c.startswith("margin_") else c)
            parts += ["<h3>Margins per predicate [m] (verified robustness of each)</h3>",
                      _table_html(margins, float_spec=".3f")]
    if findings.risk is not None:
        parts.append(_risk_layout(findings.risk))
    if findings.failing_predicates is not None and len(findings.failing_predicates):
        top = findings.failing_predicates.groupby(["run_id", "level"], sort=False).head(3)
        parts += ["<h3>Predicates failing most often in the violating realisations</h3>",
                  _table_html(top.assign(share=100 * top["share"]).rename(
                      columns={"share": "share [%]"}), link_runs=True, float_spec=".1f")]
    if findings.flights is not None:
        parts += ["<h3>Flights</h3>", _table_html(findings.flights)]
    if findings.stages is not None:
        parts += ["<h3>Wall time by stage (summed over the cells)</h3>",
                  _table_html(findings.stages.rename(columns={"share": "share [%]"}),
                              float_spec=".1f"), stages_figure(findings.stages)]
    if findings.missing:
        notes = "".join(f"<li>{html.escape(m)}</li>" for m in findings.missing)
        parts.append(f'<h3>Not in the records</h3><ul class="missing">{notes}</ul>')
    return "".join(parts) + "</section>"


def _comparisons_section(findings: Findings) -> str:
    if not findings.comparisons:
        return ""
    parts = ['<section id="comparisons"><h2>Comparisons</h2>']
    for comparison in findings.comparisons:
        title = {"w": "Energy comparison: energy weight w",
                 "level": "Level vs level"}.get(comparison.axis,
                                                f"{comparison.axis} vs {comparison.axis}")
        sentences = "".join(f"<li>{html.escape(s)}</li>" for s in comparison.sentences)
        parts += [f"<h3>{html.escape(title)}</h3><ul>{sentences}</ul>",
                  _table_html(comparison.table, float_spec=".5g")]
        if comparison.axis != "level":
            parts.append(comparison_figure(comparison))
    return "".join(parts) + "</section>"


# -------------------------------------------------------------------------- raw tables


def _raw_section(data: Mapping[str, pd.DataFrame | None]) -> str:
    parts = ['<section id="records"><h2>Records</h2>']

    def fold(title: str, frame: pd.DataFrame, anchor: bool = False) -> None:
        parts.append(f"<details><summary>{html.escape(title)} ({len(frame)} rows)"
                     f"</summary>{_table_html(frame, anchor_runs=anchor)}</details>")

    runs = data.get("runs")
    if runs is not None and len(runs):
        counts = runs["status"].value_counts().rename_axis("status").reset_index(name="cells")
        parts.append("<h3>Runs</h3>" + _table_html(counts))
        columns = ["run_id", "mission", *_param_columns(runs), "plan_method", "plan_options",
                   "energy_weight", "seed",
                   "part", "status", "stage", "error", "wall_time", "started_at"]
        fold("Runs: every cell", runs[[c for c in columns if c in runs.columns]], True)
    plans = data.get("plans")
    if plans is not None and len(plans):
        columns = ["run_id", "seed", "plan_key", "status", "success", "robustness",
                   "solve_time", "cached", "iterations", "energy", "energy_normalised",
                   "peak_rotor_speed", "peak_speed", "path_length"]
        parts.append("<h3>Plans</h3>")
        fold("Plans: the planner's summary", plans.assign(label=plan_labels(plans))[
            ["label", *[c for c in columns if c in plans.columns]]])
    risk = data.get("risk")
    if risk is not None and len(risk):
        columns = ["run_id", "level", "semantics", "K", "beta", "var", "var_lower",
                   "var_upper", "cvar", "cvar_lower", "cvar_upper",
                   "robustness_at_least_certified", "violation_probability", "verdict"]
        fold("Risk: every level, semantics and beta", risk.assign(
            label=plan_labels(risk))[["label", *[c for c in columns if c in risk]]])
    replans = data.get("replans")
    if replans is not None and len(replans):
        columns = ["run_id", "flight", "time", "reason", "deviation", "rho_hat_before",
                   "rho_hat_after", "solve_time", "iterations", "status", "fallback"]
        fold("Replanning events", replans[[c for c in columns if c in replans]])
    return "".join(parts) + "</section>"


_STYLE = """body{font-family:sans-serif;margin:2em;max-width:1400px;line-height:1.4}
table{border-collapse:collapse;font-size:13px;margin:0.5em 0}
td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}
ul.findings li{margin:0.3em 0;font-size:15px}
figure{margin:1em 0}img{max-width:100%;height:auto}
details{margin:0.5em 0}summary{cursor:pointer;font-weight:bold}
tr:target{background:#ffd}"""


def _stderr(line: str) -> None:
    print(line, file=sys.stderr)


def _sweep_cells(folder: Path, notes: list[str]) -> tuple[SweepManifest | None, set[str] | None]:
    """The sweep manifest of ``folder`` and the cells the report is about (None: every
    record in the folder, for a folder without a readable ``sweep.json``); what the report
    leaves out or cannot tell apart goes to ``notes``."""
    try:
        manifest = read_sweep_manifest(folder)
    except FileNotFoundError:
        return None, None
    except ManifestError as error:
        notes.append(f"{error}: the report reads every record in the folder, whatever "
                     f"config wrote it.")
        return None, None
    others = other_files(folder, manifest.cells)
    if others:
        cells = len({path.stem for path in others})
        notes.append(f"{len(others)} record files of other configs ignored: {cells} "
                     f"cell{'s' if cells != 1 else ''} that an earlier sweep into this "
                     f"folder left, not among the cells of sweep '{manifest.sweep}' "
                     f"(config hash {manifest.config_hash}) that "
                     f"{folder / SWEEP_MANIFEST} names.")
    return manifest, set(manifest.cells)


def write_report(folder: str | Path, output: str | Path | None = None,
                 warn: Callable[[str], None] = _stderr,
                 note: Callable[[str], None] = _stderr) -> Path:
    """Write ``folder/report.html`` (or ``output``; an existing folder there gets
    ``report.html`` inside it) from the Parquet datasets under ``folder``; returns its
    path. A record file that cannot be read, or no longer matches its content hash, is
    one ``warn`` line naming it and is left out (the report says how many).

    Only the records of the cells that ``folder/sweep.json`` names (the last sweep into
    the folder, all its sessions) are read; the record files of other configs are left
    out and counted in one ``note`` line. A folder without ``sweep.json`` (written before
    it) is read whole, and a ``note`` line says so when its runs come from several configs.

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
    notes: list[str] = []

    def skip(path: Path, reason: str) -> None:
        skipped.append(path)
        warn(f"stlmission: warning: skipped record {path}: it {reason}")

    manifest, cells = _sweep_cells(folder, notes)

    def read(kind: str, *args: Any) -> pd.DataFrame | None:
        return read_records(folder, kind, *args, on_skipped=skip, cells=cells)

    data = {kind: read(kind) for kind in ("runs", "plans", "trajectories", "risk", "replans")}
    # the big ones: only the columns the report draws
    labels = ("run_id", "mission", "plan_method", "plan_options", "energy_weight", "seed",
              "plan_key")
    data["samples"] = read("samples", (*labels, "level", "robustness"),
                           ("param_", "margin_"))
    data["flights"] = read("flights", (*labels, "flight", "t", "rho_hat"),
                           ("param_", "mission_"))
    runs = data["runs"]
    if manifest is None and runs is not None and "config_hash" in runs and \
            runs["config_hash"].nunique() > 1:
        hashes = sorted(set(runs["config_hash"].dropna()))
        notes.append(f"The records in this folder come from {len(hashes)} configs (config "
                     f"hashes {', '.join(hashes)}) and no {SWEEP_MANIFEST} says which cells "
                     f"the last sweep ran (a folder written before it): the report mixes "
                     f"them.")
    for line in notes:
        note(f"stlmission: warning: {line}")
    sections = []
    meta = {}
    runs = data["runs"]
    if runs is not None and len(runs):
        meta = {"sweep": ", ".join(sorted(set(runs["sweep"]))),
                "config hash": ", ".join(sorted(set(runs["config_hash"]))),
                "package version": ", ".join(sorted(set(runs["package_version"]))),
                "cells": len(runs)}
    if manifest is not None:
        meta["cells in the config"] = len(manifest.cells)
    if any(frame is not None and len(frame) for frame in data.values()):
        try:
            findings = compute_findings(data, manifest.sessions if manifest else ())
            sections += [_summary_section(findings), _comparisons_section(findings),
                         figures_section(data, findings)]
        except Exception as error:  # the raw tables must survive a summary that fails
            sections.append(f"<h2>Summary</h2><p>could not draw: "
                            f"{html.escape(f'{type(error).__name__}: {error}')}</p>")
        sections.append(_raw_section(data))
    else:
        sections.append("<p>No records found.</p>")
    if skipped:
        items = "".join(f"<li>{html.escape(str(path))}</li>" for path in skipped)
        sections.insert(0, f"<p><strong>{len(skipped)} record file(s) skipped</strong> "
                           f"(unreadable or changed since the sweep wrote them; "
                           f"<code>stlmission sweep CONFIG --resume</code> recomputes "
                           f"their cells):</p><ul>{items}</ul>")
    if notes:
        items = "".join(f"<li>{html.escape(line)}</li>" for line in notes)
        sections.insert(0, f'<p><strong>Which records this report reads</strong></p>'
                           f'<ul class="notes">{items}</ul>')
    header = "".join(f"<li>{html.escape(k)}: {html.escape(str(v))}</li>" for k, v in meta.items())
    text = (f"<!doctype html><html><head><meta charset='utf-8'><title>stlmission report"
            f"</title><style>{_STYLE}</style></head><body><h1>stlmission sweep report</h1>"
            f"<p>{html.escape(str(folder.resolve()))}</p><ul>{header}</ul>"
            + "".join(sections)
            + f"<script type='application/json' id='meta'>{json.dumps(meta)}</script>"
            + "</body></html>")
    return write_atomically(output, lambda temporary: temporary.write_text(text))
