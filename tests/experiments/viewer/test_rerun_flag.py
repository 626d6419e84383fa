"""`--rerun FILE.rrd` of `stlmission plan` and `stlmission simulate`: the recording is
written beside the usual outputs; a missing extra or a bad file name is one sentence and
exit 2, said before any solve or flight."""

from __future__ import annotations

import sys

import pytest

from stlmission.experiments.cli.main import main
from tests.experiments.viewer.flights import handover_plan
from tests.experiments.viewer.recordings import read_recording
from tests.support.paths import SPECS

HANDOVER = str(SPECS / "handover.stl")
INSTALL = "install it with pip install 'stlmission[viewer]'"


@pytest.fixture
def plan_folder(tmp_path):
    folder = tmp_path / "plan"
    folder.mkdir()
    handover_plan().to_parquet(folder / "trajectory.parquet")
    return folder


def test_plan_without_the_extra_says_how_to_install_it_before_planning(tmp_path, capsys,
                                                                       monkeypatch):
    monkeypatch.setitem(sys.modules, "rerun", None)  # as if rerun-sdk were not installed
    out = tmp_path / "plan"
    code = main(["plan", HANDOVER, "--out", str(out), "--rerun", str(tmp_path / "p.rrd")])
    assert code == 2
    err = capsys.readouterr().err
    assert err.strip() == ("stlmission: error: --rerun: the 3-D viewer export needs the "
                           f"Rerun SDK; {INSTALL}")
    assert not out.exists()  # refused before the solve


def test_simulate_without_the_extra_says_how_to_install_it_before_flying(plan_folder, tmp_path,
                                                                         capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "rerun", None)
    out = tmp_path / "flight"
    code = main(["simulate", HANDOVER, "--plan", str(plan_folder), "--out", str(out),
                 "--rerun", str(tmp_path / "f.rrd")])
    assert code == 2
    assert INSTALL in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize(("name", "sentence"), [
    ("plan.txt", "a Rerun recording is a .rrd file"),
    ("folder.rrd", "is a folder; give a .rrd file"),
])
def test_a_bad_recording_name_is_refused(tmp_path, capsys, name, sentence):
    pytest.importorskip("rerun")
    (tmp_path / "folder.rrd").mkdir()
    code = main(["plan", HANDOVER, "--out", str(tmp_path / "plan"), "--rerun",
                 str(tmp_path / name)])
    assert code == 2
    assert sentence in capsys.readouterr().err


def test_simulate_writes_the_flight_recording(plan_folder, tmp_path, capsys):
    pytest.importorskip("rerun")
    recording = tmp_path / "viewer" / "flight.rrd"
    code = main(["simulate", HANDOVER, "--plan", str(plan_folder), "--out",
                 str(tmp_path / "flight"), "--no-figures", "--no-replan",
                 "--gust", "0,-14,0,2,1.5", "--rerun", str(recording)])
    assert code == 0
    assert str(recording) in capsys.readouterr().out
    entities = read_recording(recording)
    assert len(entities["world/vehicle"].timed) == 1801  # t = 0, 0.01, ..., 18 s (end + tail)
    assert "world/frames/operator/regions/behind" in entities


@pytest.mark.slow
def test_plan_writes_the_plan_recording(tmp_path, capsys):
    pytest.importorskip("rerun")
    recording = tmp_path / "plan.rrd"
    code = main(["plan", HANDOVER, "--out", str(tmp_path / "plan"), "--no-figure",
                 "--rerun", str(recording)])
    assert code == 0
    assert str(recording) in capsys.readouterr().out
    entities = read_recording(recording)
    assert len(entities["world/vehicle"].timed) == 171
    assert len(entities["series/margins/ho"].timed) == 171
