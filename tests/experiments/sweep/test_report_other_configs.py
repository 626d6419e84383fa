"""The report is about the last config run into its folder: the records an earlier config
left there stay out of it (and are counted), while every cell of the config is in it,
also those finished in an earlier session. A folder without ``sweep.json`` (written
before it) is read whole, with a warning when its runs come from several configs.
Real sweeps in this process with the stand-ins of ``tests/support/sweep_standins.py``."""

from __future__ import annotations

import html
import json
import re
from pathlib import Path

import numpy as np
import pytest

from stlmission.experiments.cli.main import main
from stlmission.experiments.sweep.config import expand_cells, load_sweep_config
from stlmission.experiments.sweep.records import KINDS, read_records, record_files
from tests.support.paths import ROOT

HANDOVER = ROOT / "specs" / "handover.stl"
STANDINS = ROOT / "tests" / "support" / "sweep_standins.py"


def _config(tmp_path: Path, samples: int, weights: str = "[0.0, 0.5]") -> Path:
    path = tmp_path / "c4.toml"
    path.write_text(f"""[sweep]
name = "c4"
missions = ["{HANDOVER}"]
output = "out"
stages = "{STANDINS}:StandInStages"

[params]
approach = "left"

[plan]
energy_weight = {weights}

[risk]
samples = {samples}
position_variances = [0.125, 0.75]
""")
    return path


def _sweep(path: Path, *extra: str) -> None:
    assert main(["sweep", str(path), "--workers", "0", "--no-progress", *extra]) == 0


def _sweep_manifest(out: Path) -> dict:
    """``out/sweep.json``: the sweep, its config hash, cells and sessions."""
    path = out / "sweep.json"
    assert path.is_file(), "the sweep writes which cells it runs"
    return json.loads(path.read_text())


def _summary(out: Path) -> str:
    text = (out / "report.html").read_text()
    assert "could not draw" not in text
    return html.unescape(text[text.index('<section id="summary">'):text.index("</section>")])


def _files_not_of(out: Path, cells: set[str]) -> int:
    return sum(1 for kind in KINDS for path in record_files(out, kind) if path.stem not in cells)


def test_records_of_an_earlier_config_in_the_folder_stay_out(tmp_path: Path, capsys) -> None:
    """K = 200, then K = 300 into the same folder: the report is about the 2 cells of the
    second run (it said 4 cells, and that risk does not grow, from rows of both K)."""
    path = _config(tmp_path, 200)
    _sweep(path)
    path.write_text(path.read_text().replace("samples = 200", "samples = 300"))
    capsys.readouterr()
    _sweep(path)
    captured = capsys.readouterr()
    assert "2 cells run" in captured.out
    out = tmp_path / "out"
    cells = {cell.cell_id for cell in expand_cells(load_sweep_config(path))}
    stale = _files_not_of(out, cells)
    assert stale == 2 * 5  # runs, plans, trajectories, risk, samples of 2 cells
    assert f"{stale} record files of other configs ignored" in captured.err
    text = (out / "report.html").read_text()
    assert f"{stale} record files of other configs ignored" in html.unescape(text)
    summary = _summary(out)
    assert "The sweep ran 2 cells (0 failed)" in summary
    for row in re.findall(r"<tr><th>(var[0-9.]+)</th><td>(\d+)</td>", summary):
        assert row[1] == "300", row
    risk = read_records(out, "risk")
    risk = risk[risk["run_id"].isin(cells)]
    assert set(risk["K"]) == {300} and risk["run_id"].nunique() == 2
    exact = risk[risk["semantics"] == "exact"]
    grows = all(
        bool(np.all(np.diff(part.sort_values("operator_position_variance_x")[m]) >= 0))
        for _, runs in exact.groupby("run_id") for _, part in runs.groupby("beta")
        for m in ("var", "cvar"))
    expected = ("Risk grows with the covariance in every plan (2)" if grows
                else "Risk does not grow with the covariance in ")
    assert expected in summary
    assert set(_sweep_manifest(out)["cells"]) == cells


def test_a_resumed_config_reports_the_cells_of_every_session(tmp_path: Path,
                                                             capsys) -> None:
    """One cell, then a config with a second cell, --resume: both cells are the sweep's
    (the first finished in the earlier session), none is "of another config"; sweep.json
    names both cells and both sessions."""
    path = _config(tmp_path, 200, "[0.0]")
    _sweep(path)
    path.write_text(path.read_text().replace("[0.0]", "[0.0, 0.5]"))
    capsys.readouterr()
    _sweep(path, "--resume")
    captured = capsys.readouterr()
    assert "1 cells run, 0 failed, 1 skipped as finished" in captured.out
    assert "of other configs" not in captured.err
    out = tmp_path / "out"
    manifest = _sweep_manifest(out)
    assert set(manifest["cells"]) == {
        cell.cell_id for cell in expand_cells(load_sweep_config(path))}
    assert len(manifest["sessions"]) == 2
    summary = _summary(out)
    assert "The sweep ran 2 cells (0 failed) in 2 sessions (resumed)" in summary
    assert summary.count("plans verified") == 1 and "2 of 2 plans verified" in summary


@pytest.mark.parametrize("manifest", ["missing", "unreadable"])
def test_a_folder_without_a_sweep_manifest_is_read_whole_and_says_it_mixes(
        tmp_path: Path, capsys, manifest: str) -> None:
    """A folder written before sweep.json (or with a broken one) holding two configs:
    every record is read, and the report says the records come from 2 configs."""
    path = _config(tmp_path, 200, "[0.0]")
    _sweep(path)
    path.write_text(path.read_text().replace("samples = 200", "samples = 300"))
    _sweep(path)
    out = tmp_path / "out"
    if manifest == "missing":
        (out / "sweep.json").unlink(missing_ok=True)
    else:
        (out / "sweep.json").write_text("{not json")
    capsys.readouterr()
    assert main(["report", str(out)]) == 0
    err = capsys.readouterr().err
    hashes = sorted(set(read_records(out, "runs")["config_hash"]))
    assert len(hashes) == 2
    assert f"come from 2 configs (config hashes {', '.join(hashes)})" in err
    assert "The sweep ran 2 cells" in _summary(out)
    assert "come from 2 configs" in html.unescape((out / "report.html").read_text())
    if manifest == "unreadable":
        assert "the sweep manifest" in err and "cannot be read" in err
