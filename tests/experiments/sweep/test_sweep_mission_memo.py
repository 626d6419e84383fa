"""A worker compiles each mission once (`stages.loaded_mission`) and compiles it again
when its file or its vehicle file changes; a mission with includes is compiled every
time."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from stlmission.experiments.sweep.stages import Stages, loaded_mission
from tests.support.paths import ROOT

SPECS = ROOT / "specs"


@pytest.fixture()
def mission_file(tmp_path: Path) -> Path:
    shutil.copytree(SPECS / "vehicles", tmp_path / "vehicles")
    target = tmp_path / "handover.stl"
    shutil.copy(SPECS / "handover.stl", target)
    return target


def test_the_same_mission_is_compiled_once(mission_file: Path) -> None:
    first = loaded_mission(str(mission_file), {"approach": "left"})
    assert Stages().load(str(mission_file), {"approach": "left"}) is first
    other = loaded_mission(str(mission_file), {"approach": "front"})
    assert other is not first and other.content_hash != first.content_hash


def test_an_edited_mission_or_vehicle_is_compiled_again(mission_file: Path) -> None:
    first = loaded_mission(str(mission_file), {})
    mission_file.write_text(mission_file.read_text().replace("horizon 17 s", "horizon 18 s"))
    edited = loaded_mission(str(mission_file), {})
    assert edited is not first and edited.ir.steps > first.ir.steps
    vehicle = Path(edited.vehicle_path)
    vehicle.write_text(vehicle.read_text() + "\n# edited\n")
    assert loaded_mission(str(mission_file), {}) is not edited


def test_a_mission_with_includes_is_compiled_every_time(tmp_path: Path,
                                                        mission_file: Path) -> None:
    lines = mission_file.read_text().splitlines(keepends=True)
    at = next(i for i, line in enumerate(lines) if line.startswith("region workspace"))
    (tmp_path / "parts.stl").write_text(lines[at])
    lines[at] = 'include "parts.stl"\n'
    includer = tmp_path / "includer.stl"
    includer.write_text("".join(lines))
    first = loaded_mission(str(includer), {})
    assert "workspace" in first.compiled.regions
    assert loaded_mission(str(includer), {}) is not first


def test_an_edited_urdf_is_compiled_again(tmp_path: Path) -> None:
    # the URDF is the vehicle's mass and inertia: a long-lived worker must not keep the old
    shutil.copytree(SPECS / "vehicles", tmp_path / "vehicles")
    target = tmp_path / "handover_tool.stl"
    shutil.copy(SPECS / "handover_tool.stl", target)
    first = loaded_mission(str(target), {})
    assert loaded_mission(str(target), {}) is first
    urdf = tmp_path / "vehicles" / "tilted_hexarotor_tool.urdf"
    text = urdf.read_text()
    heavier = text.replace('<mass value="0.1"/>', '<mass value="0.12"/>')  # the stick
    assert heavier != text
    urdf.write_text(heavier)
    edited = loaded_mission(str(target), {})
    assert edited is not first and edited.content_hash != first.content_hash
