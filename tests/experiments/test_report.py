"""The sweep report's findings against the records: hand-made record tables for
`findings.compute_findings` (fast), and the real quick sweep once per module for the HTML
and a headless Chromium rendering of it (slow)."""

from __future__ import annotations

import math
import re
import shutil
import subprocess
from pathlib import Path

import pandas as pd
import pytest

from stlmission.experiments.cli.main import main
from stlmission.experiments.sweep.findings import compute_findings
from stlmission.experiments.sweep.records import read_records
from stlmission.experiments.sweep.report import write_report
from tests.support.paths import SPECS


def _plans(**overrides) -> pd.DataFrame:
    """Two plans of approach=left at w = 0 and w = 0.5 (hand-picked figures)."""
    table = pd.DataFrame({
        "run_id": ["r0", "r5"], "mission": "handover", "param_approach": "left",
        "energy_weight": [0.0, 0.5], "seed": 0, "plan_key": ["k0", "k5"],
        "status": "Solve_Succeeded", "success": True, "robustness": [0.6, 0.55],
        "solve_time": [3.0, 4.0], "cached": False, "total_time": [3.5, 4.5],
        "energy_normalised": [1.0020, 1.0016], "peak_rotor_speed": [60.5, 60.4],
        "peak_speed": [1.30, 1.25], "path_length": [7.30, 7.26],
        "margin_ho": [0.6, 0.55], "margin_obs": [1.5, 1.4],
    })
    return table.assign(**overrides)


def _risk(cvars: dict[str, list[float]]) -> pd.DataFrame:
    """Risk rows per plan label key (run id) at levels low (0.125) and high (0.75),
    beta 0.9 only; VaR = CVaR - 0.5."""
    rows = []
    for run, values in cvars.items():
        for level, variance, cvar, p in zip(("low", "high"), (0.125, 0.75), values,
                                             (0.25, 0.5), strict=True):
            rows.append({"run_id": run, "mission": "handover", "param_approach": run,
                         "energy_weight": 0.5, "seed": 0, "level": level, "K": 1000,
                         "semantics": "exact", "beta": 0.9,
                         "operator_position_variance_x": variance, "var": cvar - 0.5,
                         "var_lower": cvar - 0.6, "var_upper": cvar - 0.4, "cvar": cvar,
                         "cvar_lower": cvar - 0.1, "cvar_upper": math.inf,
                         "violation_probability": p, "violation_lower": p - 0.02,
                         "violation_upper": p + 0.02})
    return pd.DataFrame(rows)


def _flights() -> tuple[pd.DataFrame, pd.DataFrame]:
    """Two flights of one plan: f1 dips below zero twice (two entries), f2 never;
    f1 has three events: monitor only, a recovery (40 ms), a fallback (60 ms)."""
    common = {"run_id": "r5", "mission": "handover", "param_approach": "left",
              "energy_weight": 0.5, "seed": 0, "plan_key": "k5"}
    flights = pd.DataFrame([
        {**common, "flight": "f1", "t": t, "rho_hat": rho}
        for t, rho in enumerate([0.5, -0.1, 0.2, -0.2, 0.3])] + [
        {**common, "flight": "f2", "t": t, "rho_hat": rho}
        for t, rho in enumerate([0.4, 0.3, 0.35])])
    replans = pd.DataFrame([
        {**common, "flight": "f1", "status": "monitor only", "fallback": False,
         "solve_time": 0.0},
        {**common, "flight": "f1", "status": "Solve_Succeeded", "fallback": False,
         "solve_time": 0.040},
        {**common, "flight": "f1", "status": "Maximum_CpuTime_Exceeded", "fallback": True,
         "solve_time": 0.060},
    ])
    return flights, replans


def test_w_comparison_says_what_changed_and_by_how_much() -> None:
    findings = compute_findings({"plans": _plans()})
    comparison = next(c for c in findings.comparisons if c.axis == "w")
    (sentence,) = comparison.sentences
    assert sentence.startswith("w = 0.5 vs 0:")
    assert "lowers the energy by 0.04 % of hovering (100.20 -> 100.16)" in sentence
    assert "lowers the peak rotor speed by 0.1 Hz (60.5 -> 60.4)" in sentence
    assert "lowers the path length by 0.04 m" in sentence
    assert "lowers the robustness by 0.050 m" in sentence
    assert comparison.overall in findings.sentences  # the energy finding is in the summary
    assert comparison.overall.startswith("w = 0.5 vs 0: lowers the robustness by 0.050 m, "
                                         "lowers the energy by 0.04 % of hovering, lowers "
                                         "the peak rotor speed by 0.1 Hz")
    energy = comparison.table.set_index("figure").loc["energy [% of hovering]"]
    assert energy["w=0"] == pytest.approx(100.20) and energy["w=0.5"] == pytest.approx(100.16)


def test_w_over_several_approaches_is_one_sentence_with_the_range() -> None:
    front = _plans(run_id=["f0", "f5"], plan_key=["g0", "g5"], param_approach="front",
                   peak_rotor_speed=[60.0, 60.3], path_length=[7.0, 7.1])
    findings = compute_findings({"plans": pd.concat([_plans(), front])})
    comparison = next(c for c in findings.comparisons if c.axis == "w")
    assert len(comparison.sentences) == 2  # one per approach, in the comparisons
    assert comparison.overall.startswith("w = 0.5 vs 0 (in all 2 settings of the other "
                                         "axes): lowers the robustness by 0.050 m, lowers "
                                         "the energy by 0.04 % of hovering, changes the "
                                         "peak rotor speed by -0.1 to +0.3 Hz")
    assert "changes the path length by -0.04 to +0.10 m" in comparison.overall


def test_plans_table_has_verified_robustness_and_least_margin() -> None:
    plans = compute_findings({"plans": _plans(success=[True, False])}).plans
    assert plans["verified"].tolist() == [True, False]
    assert plans["least_margin"].tolist() == [0.6, 0.55]
    assert plans["least_margin_predicate"].tolist() == ["ho", "ho"]


def test_risk_growth_in_every_plan_and_the_exception_named() -> None:
    growing = compute_findings({"risk": _risk({"left": [1.0, 1.4], "front": [2.0, 2.1]})})
    assert any(s.startswith("Risk grows with the covariance in every plan (2)")
               and "rises by 0.100 to 0.400 m from low to high" in s
               and "P(violation) from 25.0 % to 50.0 %" in s for s in growing.sentences)
    falling = compute_findings({"risk": _risk({"left": [1.0, 1.4], "front": [2.0, 1.9]})})
    assert any(s.startswith("Risk does not grow with the covariance in 1 of 2 plans "
                            "(approach=front w=0.5)") for s in falling.sentences)
    # a CVaR that falls in one plan and rises in another is not said to rise by -0.1 m
    assert any("CVaR at beta = 0.9 changes by -0.100 to 0.400 m from low to high" in s
               for s in falling.sentences)
    lower = compute_findings({"risk": _risk({"left": [1.4, 1.0], "front": [2.0, 1.9]})})
    assert any("CVaR at beta = 0.9 falls by 0.100 to 0.400 m from low to high" in s
               for s in lower.sentences)


def test_risk_levels_are_ordered_by_variance_not_by_record_order() -> None:
    risk = _risk({"left": [1.0, 1.4]}).iloc[::-1]
    table = compute_findings({"risk": risk}).risk
    assert table["level"].tolist() == ["low", "high"]


def test_flight_outcome_counts_against_hand_made_records() -> None:
    flights, replans = _flights()
    findings = compute_findings({"flights": flights, "replans": replans})
    row = findings.flights.iloc[0]
    assert (row["flights"], row["triggered"], row["triggers"]) == (2, 1, 3)
    assert (row["recoveries"], row["fallbacks"], row["collisions"]) == (1, 1, 2)
    assert row["least_rho_hat"] == pytest.approx(-0.2)
    assert row["solve_time_median_ms"] == pytest.approx(50.0)
    assert row["solve_time_max_ms"] == pytest.approx(60.0)
    assert ("2 flights: 1 triggered a recovery (1 recoveries, 1 fallbacks); 2 entries into "
            "a forbidden region or out of the workspace (rho_hat < 0); least critical "
            "margin rho_hat -0.200 m; recovery solve time median 50.0 ms, max 60.0 ms."
            ) in findings.sentences
    assert any("no mission_robustness, mission_satisfied, mission_replans" in m
               for m in findings.missing)


def test_flights_without_rho_hat_do_not_claim_no_collision() -> None:
    flights, _ = _flights()
    findings = compute_findings({"flights": flights.drop(columns=["rho_hat"])})
    (sentence,) = findings.sentences
    assert "is not recorded (no rho_hat)" in sentence and "none left" not in sentence


def test_mission_columns_are_counted_when_the_flights_carry_them() -> None:
    flights, replans = _flights()
    flights = flights.assign(mission_satisfied=flights["flight"] == "f2",
                             mission_robustness=flights["flight"].map({"f1": -0.1,
                                                                       "f2": 0.3}))
    findings = compute_findings({"flights": flights, "replans": replans})
    row = findings.flights.iloc[0]
    assert row["mission_satisfied"] == 1
    assert row["least_mission_robustness"] == pytest.approx(-0.1)
    assert any("1 of 2 satisfied the mission" in s for s in findings.sentences)


def test_wall_time_by_stage_from_the_runs_records() -> None:
    runs = pd.DataFrame({
        "run_id": ["a", "b", "c"], "status": ["ok", "ok", "error"],
        "part": ["plan", "flight:gust000", "flight:gust001"],
        "wall_time": [10.0, 4.0, 6.0],
        "started_at": ["2026-01-01T00:00:00+00:00", "2026-01-01T00:00:10+00:00",
                       "2026-01-01T00:00:12+00:00"]})
    findings = compute_findings({"runs": runs, "plans": _plans().head(1)})
    stages = findings.stages.set_index("stage")
    assert stages.loc["plan + risk", "total_s"] == 10.0
    assert stages.loc["flights", "total_s"] == 10.0 and stages.loc["flights", "cells"] == 2
    assert stages.loc["of which planning (solver)", "total_s"] == 3.5
    assert findings.sweep_wall_time == 18.0  # 00:00:00 to 00:00:12 + 6 s
    assert any(s.startswith("The sweep ran 3 cells (1 failed) in 18 s wall time")
               for s in findings.sentences)


def test_the_missing_failing_predicate_is_said_not_hidden() -> None:
    findings = compute_findings({"plans": _plans()})
    assert findings.failing_predicates is None
    assert any("no margin_<predicate> columns" in m for m in findings.missing)


def test_failing_predicates_counted_in_the_violating_realisations_only() -> None:
    samples = pd.DataFrame({
        "run_id": "r5", "mission": "handover", "param_approach": "left",
        "energy_weight": 0.5, "seed": 0, "level": "low",
        "robustness": [0.2, -0.1, -0.3, -0.05],
        "margin_ho": [0.3, -0.1, -0.3, 0.1],   # fails in 2 of the 3 violating
        "margin_vis": [-0.5, 0.2, -0.2, 0.3],  # fails in 1 (its failure at 0.2 is not one)
    })
    findings = compute_findings({"samples": samples})
    table = findings.failing_predicates
    assert table[["predicate", "violating", "failing"]].to_dict("records") == [
        {"predicate": "ho", "violating": 3, "failing": 2},
        {"predicate": "vis", "violating": 3, "failing": 1}]
    assert ("In the 3 violating realisations (all plans and levels) the predicates failing "
            "most often are ho (67 %), vis (33 %)") in findings.sentences[0]


def test_flights_without_events_say_none_triggered() -> None:
    flights, _ = _flights()
    (sentence,) = compute_findings({"flights": flights}).sentences
    assert sentence.startswith("2 flights: none triggered a recovery; 2 entries into")


# ------------------------------------------------------------- the real quick sweep


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("quick") / "out"
    assert main(["sweep", str(SPECS / "sweeps" / "quick.toml"), "--workers", "2",
                 "--out", str(out), "--no-progress"]) == 0
    return out


def _summary(text: str) -> str:
    return text[text.index('<section id="summary">'):text.index("</section>")]


@pytest.mark.slow
def test_quick_report_summary_numbers_are_the_records(quick: Path) -> None:
    text = (quick / "report.html").read_text()
    summary = _summary(text)
    assert text.index('<section id="summary">') < text.index('<section id="records">')
    risk = read_records(quick, "risk")
    exact = risk[risk["semantics"] == "exact"]
    for row in exact.itertuples():  # every VaR with its bounds, as the records hold it
        assert f"{row.var:.3f} [{row.var_lower:.3f}, {row.var_upper:.3f}]" in summary
        assert (f"{100 * row.violation_probability:.1f} [{100 * row.violation_lower:.1f}, "
                f"{100 * row.violation_upper:.1f}]") in summary
    flights = read_records(quick, "flights")
    count = flights.groupby(["run_id", "flight"]).ngroups
    assert f"{count} flights: " in summary
    assert f"least critical margin rho_hat {flights['rho_hat'].min():.3f} m" in summary
    plans = read_records(quick, "plans")
    assert f"{plans['robustness'].iloc[0]:.3f}" in summary
    samples = read_records(quick, "samples")
    violating = samples[samples["robustness"] <= 0]
    margins = [c for c in samples.columns if c.startswith("margin_")]
    assert margins, "the risk stage records each predicate's margin per sample"
    share = (violating[margins] <= 0).mean().sort_values(ascending=False)
    first = share.index[0].removeprefix("margin_")
    assert (f"In the {len(violating)} violating realisations (all plans and levels) the "
            f"predicates failing most often are {first} ({100 * share.iloc[0]:.0f} %)"
            ) in summary
    runs = read_records(quick, "runs")
    assert f"The sweep ran {len(runs)} cells (0 failed)" in summary
    for run_id in plans["run_id"]:  # the summary's run ids link to the runs table's rows
        assert f'href="#run-{run_id}"' in summary and f'id="run-{run_id}"' in text


def _chromium() -> str | None:
    return next((shutil.which(name) for name in ("chromium", "chromium-browser",
                                                 "google-chrome") if shutil.which(name)),
                None)


@pytest.mark.slow
def test_quick_report_renders_in_headless_chromium(quick: Path, tmp_path: Path) -> None:
    browser = _chromium()
    if browser is None:
        pytest.skip("no chromium, chromium-browser or google-chrome on PATH "
                    "(apt-get install -y chromium)")
    text = (quick / "report.html").read_text()
    # mark every image with its decoded width, so the dumped DOM shows what was drawn
    probe = ("<script>window.addEventListener('load',()=>{for(const i of "
             "document.images){i.setAttribute('data-decoded',i.naturalWidth);"
             "i.setAttribute('data-shown',i.width)}"
             "document.body.setAttribute('data-loaded','yes')})</script>")
    page = tmp_path / "report.html"
    page.write_text(text.replace("</body>", probe + "</body>"))
    result = subprocess.run(
        [browser, "--headless", "--no-sandbox", "--disable-gpu", "--window-size=1400,1000",
         "--virtual-time-budget=10000", "--dump-dom", page.as_uri()],
        capture_output=True, text=True, timeout=120)
    dom = result.stdout
    assert 'data-loaded="yes"' in dom, result.stderr[-2000:]
    assert '<section id="summary">' in dom and "Risk grows with the covariance" in dom
    figures = text.count("data:image/png;base64,")
    decoded = [int(w) for w in re.findall(r'data-decoded="(\d+)"', dom)]
    assert figures >= 4 and len(decoded) == figures
    shown = [int(w) for w in re.findall(r'data-shown="(\d+)"', dom)]
    assert all(width >= 900 for width in decoded)  # drawn, at least at the shown size
    assert shown == [900] * figures  # large enough to read


@pytest.mark.slow
def test_report_written_twice_is_the_same_summary(quick: Path, tmp_path: Path) -> None:
    again = write_report(quick, tmp_path / "again.html").read_text()
    assert _summary(again) == _summary((quick / "report.html").read_text())

