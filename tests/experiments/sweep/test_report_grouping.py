"""The report keeps apart plans that differ only in the planner method, the mission or a
plan option: one row per plan, each plan's own risk and its own growth with the
covariance. Real sweeps in this process with the stand-in planner and simulator of
``report_standins.py`` (``method = "smooth"`` makes a plan of its own); the risk analysis,
the records and the report are real."""

from __future__ import annotations

import html
import re
from pathlib import Path

import numpy as np
import pandas as pd

from stlmission.experiments.cli.main import main
from stlmission.experiments.sweep.records import read_records
from tests.support.paths import ROOT

HANDOVER = ROOT / "specs" / "handover.stl"
VEHICLE = ROOT / "specs" / "vehicles" / "tilted_hexarotor.toml"
STANDINS = Path(__file__).with_name("report_standins.py")

RISK = """
[risk]
samples = 300
betas = [0.9]
position_variances = [0.125, 0.75]
"""


def _sweep(tmp_path: Path, plan: str, *, missions: str = f'"{HANDOVER}"',
           params: str = 'approach = "left"', rest: str = RISK) -> Path:
    """Run a config in this process (``--workers 0``) with the report; its output."""
    config = tmp_path / "grouping.toml"
    config.write_text(f"""[sweep]
name = "grouping"
missions = [{missions}]
output = "out"
stages = "{STANDINS}:MethodStages"

[params]
{params}

[plan]
{plan}
{rest}""")
    assert main(["sweep", str(config), "--workers", "0", "--no-progress"]) == 0
    return tmp_path / "out"


def _summary(out: Path) -> str:
    text = (out / "report.html").read_text()
    assert "could not draw" not in text, re.findall(r"could not draw: [^<]*", text)
    return text[text.index('<section id="summary">'):text.index("</section>")]


def _sentences(summary: str) -> list[str]:
    found = re.search(r'<ul class="findings">(.*?)</ul>', summary, re.S)
    assert found is not None
    return [html.unescape(s) for s in re.findall(r"<li>(.*?)</li>", found.group(1), re.S)]


def _table_after(summary: str, heading: str) -> list[list[str]]:
    """The rows (cells as text) of the first table after ``heading``."""
    start = summary.index(heading)
    table = summary[start:summary.index("</table>", start)]
    return [[html.unescape(re.sub(r"<[^>]+>", "", cell)) for cell in
             re.findall(r"<t[dh][^>]*>(.*?)</t[dh]>", row, re.S)]
            for row in re.findall(r"<tr[^>]*>(.*?)</tr>", table, re.S)]


def _risk_layout(summary: str) -> dict[str, tuple[str, list[list[str]]]]:
    """The risk in the paper's layout: run id -> (its heading's label, its rows)."""
    plans = {}
    for label, run, table in re.findall(
            r"<h4>([^<]*) \(run <a href=\"#run-([0-9a-f]+)\">[0-9a-f]+</a>\)</h4>"
            r"(<table.*?</table>)", summary, re.S):
        rows = [[html.unescape(re.sub(r"<[^>]+>", "", cell)) for cell in
                 re.findall(r"<t[dh][^>]*>(.*?)</t[dh]>", row, re.S)]
                for row in re.findall(r"<tr[^>]*>(.*?)</tr>", table, re.S)]
        assert run not in plans
        plans[run] = (html.unescape(label), rows[1:])
    return plans


def _grows(risk: pd.DataFrame) -> dict[str, bool]:
    """Per cell: whether VaR and CVaR never fall from the lower level to the higher."""
    exact = risk[risk["semantics"] == "exact"] if "semantics" in risk else risk
    result = {}
    for run, part in exact.groupby("run_id"):
        part = part.sort_values("operator_position_variance_x")
        result[run] = all(bool(np.all(np.diff(rows[m].to_numpy()) >= 0))
                          for _, rows in part.groupby("beta") for m in ("var", "cvar"))
    return result


def _growth_sentence(sentences: list[str]) -> str:
    (sentence,) = [s for s in sentences if s.startswith("Risk ")]
    return sentence


def _expected_growth_start(risk: pd.DataFrame) -> str:
    grows = _grows(risk)
    if all(grows.values()):
        return f"Risk grows with the covariance in every plan ({len(grows)}):"
    return (f"Risk does not grow with the covariance in "
            f"{sum(not g for g in grows.values())} of {len(grows)} plans")


def test_method_and_energy_weight_are_four_plans_each_with_its_own_risk(
        tmp_path: Path) -> None:
    """The paper config's shape (method x w): the summary is drawn (it was lost to
    ``float(Series)``), four plan rows, and each plan's risk is its own (the CVaR table
    showed the mean of exact and smooth, the growth sentence merged them)."""
    out = _sweep(tmp_path, 'energy_weight = [0.0, 0.5]\nmethod = ["exact", "smooth"]',
                 rest=RISK + '\n[flights]\nfamilies = [{kind = "gust", runs = 2}]\n')
    summary = _summary(out)
    plans = read_records(out, "plans")
    rows = _table_after(summary, "<h3>Plans</h3>")
    labels = {row[0]: row[1] for row in rows[1:]}  # label -> run id
    assert sorted(labels) == ["approach=left method=exact w=0", "approach=left method=exact w=0.5",
                              "approach=left method=smooth w=0",
                              "approach=left method=smooth w=0.5"]
    by_run = plans.set_index("run_id")
    for label, run in labels.items():
        method, weight = label.split()[1:]
        assert by_run.loc[run, "plan_method"] == method.removeprefix("method=")
        assert f"w={by_run.loc[run, 'energy_weight']:g}" == weight
    sentences = _sentences(summary)
    assert sentences[0].startswith("4 of 4 plans verified")
    risk = read_records(out, "risk")
    assert _growth_sentence(sentences).startswith(_expected_growth_start(risk))
    layout = _risk_layout(summary)
    assert set(layout) == set(labels.values())  # one block per plan
    exact = risk[risk["semantics"] == "exact"]
    for run, (label, level_rows) in layout.items():
        assert labels[label] == run
        mine = exact[exact["run_id"] == run].sort_values("operator_position_variance_x")
        assert [r[0] for r in level_rows] == list(mine["level"])
        for shown, record in zip(level_rows, mine.itertuples(), strict=True):
            assert shown[2].startswith(f"{record.var:.3f} [")
            assert shown[3].startswith(f"{record.cvar:.3f} [")
    # the level comparison: one row per plan, its own CVaR at each level
    text = (out / "report.html").read_text()
    comparisons = text[text.index('<section id="comparisons">'):]
    level = _table_after(comparisons, "<h3>Level vs level</h3>")
    assert len(level) == 1 + 4
    top = exact[exact["beta"] == 0.9].set_index(["run_id", "level"])["cvar"]
    for row in level[1:]:
        run = labels[row[0]]
        assert row[1] == run
        assert [float(v) for v in row[2:]] == [
            float(f"{top[(run, lv)]:.5g}") for lv in ("var0.125", "var0.75")]
    # the flights: one row per plan, two flights each
    flights = _table_after(summary, "<h3>Flights</h3>")
    assert sorted((row[0], row[1]) for row in flights[1:]) == [
        (label, "2") for label in sorted(labels)]
    assert "method = smooth vs exact (w=0): " in comparisons
    assert "w = 0.5 vs 0 (method=exact): " in comparisons


def test_method_alone_is_two_plans_in_every_table_and_figure(tmp_path: Path) -> None:
    """``method = ["exact", "smooth"]`` alone: two plans, not one plan of 4 flights under
    one label, and no figure fails on duplicate labels."""
    out = _sweep(tmp_path, 'energy_weight = 0.5\nmethod = ["exact", "smooth"]',
                 rest=RISK + '\n[flights]\nfamilies = [{kind = "gust", runs = 2}]\n')
    summary = _summary(out)
    sentences = _sentences(summary)
    assert sentences[0].startswith("2 of 2 plans verified")
    assert _growth_sentence(sentences).startswith(
        _expected_growth_start(read_records(out, "risk")))
    flights = _table_after(summary, "<h3>Flights</h3>")
    assert sorted((row[0], row[1]) for row in flights[1:]) == [
        ("approach=left method=exact w=0.5", "2"), ("approach=left method=smooth w=0.5", "2")]
    layout = _risk_layout(summary)
    assert sorted(label for label, _ in layout.values()) == [
        "approach=left method=exact w=0.5", "approach=left method=smooth w=0.5"]
    for _, rows in layout.values():  # numbers, not a pandas Series printed
        assert all(re.fullmatch(r"-?\d+\.\d{3} \[.*\]", row[2]) for row in rows)


def test_two_missions_are_two_plans_and_one_without_predicates_is_fine(
        tmp_path: Path) -> None:
    """Two missions at one w: labelled by mission (both were "w=0.5"), and a mission
    whose plan has no margins does not lose the summary (idxmin over an all-NaN row)."""
    avoid = tmp_path / "avoid.stl"
    avoid.write_text(f"""mission reach_avoid
vehicle "{VEHICLE}"
horizon 17 s
step 0.1 s
start position (0, 0, 1) m

region goal     = box center (3, 0, 1) m size (0.6, 0.6, 0.6) m
region obstacle = box x [1.2, 1.8] y [-0.6, 0.6] z [0, 2.5] m

spec := always[0 s, 17 s] (position outside obstacle)
    and eventually[0 s, 15 s] always[0 s, 2 s] (position in goal)
""")
    out = _sweep(tmp_path, "energy_weight = 0.5", missions=f'"{HANDOVER}", "{avoid}"',
                 params="", rest="")
    summary = _summary(out)
    rows = _table_after(summary, "<h3>Plans</h3>")
    header, body = rows[0], rows[1:]
    at = header.index("at predicate")
    assert sorted((row[0], row[at]) for row in body) == [
        ("handover w=0.5", "ho"), ("reach_avoid w=0.5", "")]
    assert _sentences(summary)[0].startswith("1 of 2 plans verified")


def test_plans_that_differ_in_a_plan_option_are_kept_apart(tmp_path: Path) -> None:
    """A [plan] option other than w and the method (here the stand-in's ``sleep``): two
    plans, two risk blocks, named by the option."""
    out = _sweep(tmp_path, "energy_weight = 0.5\nsleep = [0.0, 0.01]")
    summary = _summary(out)
    rows = _table_after(summary, "<h3>Plans</h3>")
    assert sorted(row[0] for row in rows[1:]) == [
        "approach=left sleep=0 w=0.5", "approach=left sleep=0.01 w=0.5"]
    layout = _risk_layout(summary)
    assert sorted(label for label, _ in layout.values()) == [
        "approach=left sleep=0 w=0.5", "approach=left sleep=0.01 w=0.5"]
    assert _growth_sentence(_sentences(summary)).startswith(
        _expected_growth_start(read_records(out, "risk")))


def test_plans_the_records_cannot_tell_apart_are_named_and_not_compared() -> None:
    """Two plans of the same settings (plan keys differ, e.g. made by two package versions
    in two sessions): each keeps its own row and label, and the w comparison says it
    cannot pair them instead of failing on ``float(Series)``."""
    from stlmission.experiments.sweep.findings import compute_findings

    plans = pd.DataFrame({
        "run_id": ["a", "b", "c"], "mission": "handover", "param_approach": "left",
        "plan_method": "", "energy_weight": [0.0, 0.0, 0.5], "seed": 0,
        "plan_key": ["1111aaaa9", "2222bbbb9", "3333cccc9"], "status": "Solve_Succeeded",
        "success": True, "robustness": [0.6, 0.5, 0.4], "energy": [1.0, 2.0, 3.0]})
    findings = compute_findings({"plans": plans})
    assert sorted(findings.plans["label"]) == [
        "approach=left w=0 plan=1111aaaa", "approach=left w=0 plan=2222bbbb",
        "approach=left w=0.5"]
    (comparison,) = [c for c in findings.comparisons if c.axis == "w"]
    assert comparison.sentences == (
        "w: not compared; the plans approach=left w=0 plan=1111aaaa, approach=left w=0 "
        "plan=2222bbbb have the same settings.",)
    assert comparison.overall == ""
