"""A cell's id is a hash of everything its results depend on, so ``--resume`` skips a
finished cell only while its inputs are unchanged: the bytes of every scenario file it
flies, of its runtime config file (the packaged default when the config names none), of
a ``.py`` stages file, the vehicle file a choice param selects, and the package version
(a new release runs every cell again). Unchanged inputs keep their ids.

The configs are real files in ``tmp_path``, expanded by the real loader; the sweeps that
run use the stand-in planner and simulator of ``tests/support/sweep_standins.py``.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd
import pytest

import stlmission
from stlmission.experiments.sweep.config import expand_cells, load_sweep_config
from stlmission.experiments.sweep.executors import SerialExecutor
from stlmission.experiments.sweep.run import run_sweep, select_cells
from stlmission.runtime import config as runtime_config
from tests.support.paths import ROOT, SPECS

MISSION = SPECS / "handover.stl"
STANDINS = ROOT / "tests" / "support" / "sweep_standins.py"
GUST = "[[gust]]\nforce = [0.0, -14.0, 0.0]\nstart = 2.0\nduration = 1.5\n"


def _config(folder: Path, flights: str | None = None, *, stages: Path = STANDINS,
            granularity: str = "plan", missions: str = f'["{MISSION}"]',
            params: str = 'approach = "left"') -> Path:
    text = (f'[sweep]\nname = "ident"\nmissions = {missions}\noutput = "out"\n'
            f'granularity = "{granularity}"\nstages = "{stages}:StandInStages"\n'
            f'[params]\n{params}\n[plan]\nenergy_weight = 0.5\n')
    if flights is not None:
        text += f"[flights]\n{flights}\n"
    path = folder / "ident.toml"
    path.write_text(text)
    return path


def _ids(path: Path) -> list[str]:
    return [cell.cell_id for cell in expand_cells(load_sweep_config(path))]


def test_an_edited_scenario_file_runs_its_cell_again_on_resume(tmp_path: Path) -> None:
    (tmp_path / "gust.toml").write_text(GUST)
    path = _config(tmp_path, 'scenarios = ["gust.toml"]')
    cells = expand_cells(load_sweep_config(path))
    out = Path(cells[0].output)
    run_sweep(cells, out, SerialExecutor(), progress=False)
    again = expand_cells(load_sweep_config(path))
    assert [c.cell_id for c in again] == [c.cell_id for c in cells]  # nothing changed
    assert select_cells(again, out, resume=True).skipped == 1

    (tmp_path / "gust.toml").write_text(GUST.replace("-14.0", "-30.0"))  # 14 N -> 30 N
    edited = expand_cells(load_sweep_config(path))
    assert edited[0].cell_id != cells[0].cell_id
    result = run_sweep(edited, out, SerialExecutor(), resume=True, progress=False)
    assert (len(result.rows), result.skipped) == (1, 0)
    flown = pd.read_parquet(out / "runs")
    assert edited[0].cell_id in set(flown["run_id"])


def test_with_task_granularity_only_the_edited_scenarios_flight_cell_changes(
        tmp_path: Path) -> None:
    for name in ("a", "b"):
        (tmp_path / f"{name}.toml").write_text(GUST)
    path = _config(tmp_path, 'scenarios = ["a.toml", "b.toml"]', granularity="task")
    before = {c.part: c.cell_id for c in expand_cells(load_sweep_config(path))}
    assert list(before) == ["plan", "flight:a", "flight:b"]
    assert {c.part: c.cell_id for c in expand_cells(load_sweep_config(path))} == before
    (tmp_path / "b.toml").write_text(GUST.replace("start = 2.0", "start = 3.0"))
    after = {c.part: c.cell_id for c in expand_cells(load_sweep_config(path))}
    assert after["plan"] == before["plan"] and after["flight:a"] == before["flight:a"]
    assert after["flight:b"] != before["flight:b"]


def test_an_edited_runtime_config_changes_the_flying_cells(tmp_path: Path) -> None:
    runtime = tmp_path / "runtime.toml"
    shipped = runtime_config.DEFAULT_CONFIG_PATH.read_text()
    runtime.write_text(shipped)
    path = _config(tmp_path, 'families = [{kind = "gust", runs = 2}]\n'
                             'runtime_config = "runtime.toml"', granularity="task")
    before = _ids(path)
    assert _ids(path) == before
    runtime.write_text(shipped.replace("\nt_c = 0.4 ", "\nt_c = 0.3 ", 1))
    assert runtime.read_text() != shipped
    after = _ids(path)
    assert after[0] == before[0]  # the plan + risk cell does not fly
    assert not set(after[1:]) & set(before[1:])


def test_the_packaged_default_runtime_config_is_part_of_the_identity(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # no runtime_config in the config: the flights read the packaged default, whose edits
    # (a checkout's, between releases) count as well
    default = tmp_path / "default_runtime.toml"
    shipped = runtime_config.DEFAULT_CONFIG_PATH.read_text()
    default.write_text(shipped)
    monkeypatch.setattr(runtime_config, "DEFAULT_CONFIG_PATH", default)
    path = _config(tmp_path, 'families = [{kind = "gust", runs = 1}]')
    before = _ids(path)
    assert _ids(path) == before
    default.write_text(shipped.replace("\nt_c = 0.4 ", "\nt_c = 0.3 ", 1))
    assert _ids(path) != before


def test_an_edited_stages_file_changes_every_cell_id(tmp_path: Path) -> None:
    stages = tmp_path / "my_stages.py"
    shutil.copy(STANDINS, stages)
    path = _config(tmp_path, stages=stages, params='approach = ["left", "front"]')
    before = _ids(path)
    assert _ids(path) == before and len(set(before)) == 2
    stages.write_text(stages.read_text() + "\n# the planner changed\n")
    assert not set(_ids(path)) & set(before)


def test_a_new_release_runs_every_finished_cell_again(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    path = _config(tmp_path, params='approach = ["left", "front"]')
    cells = expand_cells(load_sweep_config(path))
    out = Path(cells[0].output)
    run_sweep(cells, out, SerialExecutor(), progress=False)
    assert select_cells(expand_cells(load_sweep_config(path)), out, resume=True).todo == []
    monkeypatch.setattr(stlmission, "__version__", "9.9.9")
    released = expand_cells(load_sweep_config(path))
    assert not {c.cell_id for c in released} & {c.cell_id for c in cells}
    selection = select_cells(released, out, resume=True)
    assert (len(selection.todo), selection.skipped) == (2, 0)
    assert [c.cell_id for c in expand_cells(load_sweep_config(path))] == [
        c.cell_id for c in released]  # stable within a release


def test_the_vehicle_a_choice_param_selects_is_part_of_the_identity(tmp_path: Path) -> None:
    # `when approach = front { vehicle ... }`: the front cells fly another vehicle file than
    # the mission's default choice; editing it must change those cells, and only those
    (tmp_path / "vehicles").mkdir()
    shipped = (SPECS / "vehicles" / "tilted_hexarotor.toml").read_text()
    for name in ("a", "b"):
        (tmp_path / "vehicles" / f"{name}.toml").write_text(shipped)
    text = MISSION.read_text()
    vehicle_line = next(line for line in text.splitlines() if line.startswith("vehicle "))
    mission = tmp_path / "when.stl"
    mission.write_text(text.replace(vehicle_line, (
        'when approach = left { vehicle "vehicles/a.toml" }\n'
        'when approach = front { vehicle "vehicles/b.toml" }\n'
        'when approach = above { vehicle "vehicles/a.toml" }')))
    path = _config(tmp_path, missions=f'["{mission}"]', params='approach = ["left", "front"]')
    left, front = _ids(path)
    assert _ids(path) == [left, front]
    (tmp_path / "vehicles" / "b.toml").write_text(shipped.replace("mass = 2.25 ", "mass = 2.5 "))
    assert "mass = 2.5 " in (tmp_path / "vehicles" / "b.toml").read_text()
    new_left, new_front = _ids(path)
    assert new_left == left and new_front != front
