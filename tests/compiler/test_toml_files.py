"""TOML inputs (disturbance files, runtime configs, vehicle files) are read only when they
are regular files of at most 1 MB: a device or a pipe would never end."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from stlmission.compiler.language.limits import MAX_FILE_BYTES
from stlmission.compiler.vehicles.multirotor import VehicleError, load_vehicle
from stlmission.experiments.cli.main import main
from stlmission.runtime.config import RuntimeConfigError, load_runtime_config
from stlmission.runtime.disturbances import DisturbanceError, load_disturbances


def _fifo(tmp_path: Path) -> Path:
    path = tmp_path / "pipe.toml"
    os.mkfifo(path)  # opening it for reading would block until a writer comes
    return path


@pytest.mark.parametrize(("load", "error", "what"), [
    (load_disturbances, DisturbanceError, "disturbance file"),
    (lambda p: load_runtime_config(p), RuntimeConfigError, "runtime config"),
    (load_vehicle, VehicleError, "vehicle file"),
])
def test_a_device_a_pipe_or_a_huge_file_is_refused_unread(tmp_path, load, error, what):
    huge = tmp_path / "huge.toml"
    huge.write_text("# " + "x" * MAX_FILE_BYTES + "\n")
    for path, why in (("/dev/zero", "not a regular file (a device or a pipe)"),
                      (_fifo(tmp_path), "not a regular file (a device or a pipe)"),
                      (tmp_path, "it is a directory"),
                      (huge, f"{MAX_FILE_BYTES + 3} bytes, over the 1 MB a {what} may have")):
        with pytest.raises(error) as caught:
            load(path)
        assert str(caught.value) == f"{path}: cannot read {what}: {why}"


def test_simulate_names_the_device_given_as_disturbance(specs, tmp_path, capsys):
    plan = tmp_path / "plan.csv"
    plan.write_text((specs / "examples" / "handover_trajectory.csv").read_text())
    assert main(["simulate", str(specs / "handover.stl"), "--plan", str(plan),
                 "--disturbance", "/dev/zero", "--out", str(tmp_path / "f")]) == 2
    assert capsys.readouterr().err == ("stlmission: error: /dev/zero: cannot read "
                                       "disturbance file: not a regular file (a device or "
                                       "a pipe)\n")
