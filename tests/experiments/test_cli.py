"""The command line: check and robustness, as a user runs them."""

import pandas as pd
import pytest

from stlmission.experiments.cli.main import main
from tests.support.paths import ROOT

FLIGHT = "examples/handover_trajectory.csv"


def test_check_prints_normal_form_horizon_predicates_and_critical(specs, capsys):
    assert main(["check", str(specs / "handover.stl"), "--set", "approach=front"]) == 0
    out = capsys.readouterr().out
    assert "formula horizon: 170 steps (17 s)" in out
    assert "always[0 steps, 170 steps]" in out
    assert "vis := " in out and "ho := position in handover" in out
    assert "critical: ws and obs and beh" in out
    assert "\n  approach=front  (choice of left, front, above)\n" in out


def test_check_lists_the_params_with_units_and_the_vehicle(specs, capsys):
    assert main(["check", str(specs / "handover.stl"), "--set", "v_max=0.3 m/s"]) == 0
    lines = capsys.readouterr().out.splitlines()
    start = lines.index("params (override with --set NAME=VALUE):")
    params = dict(line.strip().split("=", 1) for line in lines[start + 1:start + 14])
    assert params["v_max"] == "0.3 m/s"  # not 0.30000000000000004
    assert params["gamma"] == "30 deg"
    assert params["w"] == "0.5"
    assert params["sigma2_xy"] == "0.125 m^2"
    assert params["approach"] == "left  (choice of left, front, above)"
    vehicle = next(line for line in lines if line.startswith("vehicle: "))
    assert vehicle.endswith("6 rotors, mass 2.25 kg, rotor force 0.29..11.5 N, allocation "
                            "rank 6, hover 3.915..3.915 N per rotor")


def test_check_gives_an_arms_hover_about_its_centre_of_mass(specs, capsys):
    """The arm's equal forces about its root link would leave a pitch torque about the
    whole vehicle's centre of mass: the hover is that of the arm locked at rest."""
    from stlmission.compiler.vehicles.multirotor import hover_forces
    from stlmission.mission import load_mission

    assert main(["check", str(specs / "handover_arm.stl")]) == 0
    vehicle = next(line for line in capsys.readouterr().out.splitlines()
                   if line.startswith("vehicle: "))
    hover = hover_forces(load_mission(specs / "handover_arm.stl").compiled.vehicle
                         .rest_vehicle())
    assert hover.max() - hover.min() > 1.0  # [N] the arm's weight is off the root's axis
    assert vehicle.endswith(f"hover {hover.min():.4g}..{hover.max():.4g} N per rotor "
                            "(the arm at rest)")


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_robustness_of_a_trajectory_file(specs, tmp_path, capsys, suffix):
    flight = pd.read_csv(specs / FLIGHT)
    path = tmp_path / f"flight{suffix}"
    flight.to_parquet(path) if suffix == ".parquet" else flight.to_csv(path, index=False)
    assert main(["robustness", str(specs / "handover.stl"), "--trajectory", str(path)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("robustness 0.2691  (satisfied)")
    assert "beh       0.2691" in out


def test_a_violating_trajectory_exits_1_and_names_the_failing_predicates(specs, tmp_path,
                                                                          capsys):
    flight = pd.read_csv(specs / FLIGHT)
    flight["p_y"] = 0.0  # straight through the region behind the operator
    path = tmp_path / "bad.csv"
    flight.to_csv(path, index=False)
    assert main(["robustness", str(specs / "handover.stl"), "--trajectory", str(path)]) == 1
    out = capsys.readouterr().out
    assert "VIOLATED" in out
    assert any(line.strip().startswith("beh") and "<- fails" in line for line in out.splitlines())


def test_missing_column_is_a_plain_error(specs, tmp_path, capsys):
    flight = pd.read_csv(specs / FLIGHT).drop(columns=["p_z"])
    path = tmp_path / "short.csv"
    flight.to_csv(path, index=False)
    assert main(["robustness", str(specs / "handover.stl"), "--trajectory", str(path)]) == 2
    err = capsys.readouterr().err
    assert "the trajectory has no column 'p_z'" in err and "Traceback" not in err


def test_unreadable_trajectory(specs, tmp_path, capsys):
    missing = tmp_path / "nothing.parquet"
    assert main(["robustness", str(specs / "handover.stl"), "--trajectory", str(missing)]) == 2
    err = capsys.readouterr().err
    assert err == (f"stlmission: error: {missing}: cannot read the trajectory: "
                   "No such file or directory\n")


def test_bad_set_syntax(specs, capsys):
    assert main(["check", str(specs / "handover.stl"), "--set", "v_max"]) == 2
    assert "--set expects name=value" in capsys.readouterr().err


def test_version_prints_the_package_version(capsys):
    # pyproject.toml's version: the one the sweep's records and plan cache keys carry (a
    # constant in the package once drifted from it and kept naming the old release)
    import tomllib

    import stlmission

    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert stlmission.__version__ == declared
    assert main(["--version"]) == 0
    assert capsys.readouterr().out == f"stlmission {declared}\n"


@pytest.mark.parametrize("command", [[], ["check"], ["robustness"], ["plan"], ["risk"],
                                     ["simulate"], ["sweep"], ["report"]])
def test_help_lists_the_exit_codes(capsys, command):
    assert main([*command, "--help"]) == 0
    out = capsys.readouterr().out
    assert "exit status:\n  0  ok:" in out
    assert "\n  1  the trajectory violates the mission" in out
    assert "\n  2  bad input" in out
    assert "\n  3  internal error" in out


class ClosedPipe:
    """stdout after the reader went away (``stlmission check ... | head -1``)."""

    def write(self, text: str) -> int:
        raise BrokenPipeError(32, "Broken pipe")

    def flush(self) -> None:
        raise BrokenPipeError(32, "Broken pipe")


def test_a_closed_pipe_ends_quietly_with_141(specs, monkeypatch, capsys):
    monkeypatch.setattr("sys.stdout", ClosedPipe())
    assert main(["check", str(specs / "handover.stl")]) == 141
    assert capsys.readouterr().err == ""


def test_a_closed_pipe_in_a_real_process_prints_nothing(specs):
    import os
    import subprocess
    import sys

    read, write = os.pipe()
    os.close(read)  # every write into the pipe fails with EPIPE
    try:
        done = subprocess.run(
            [sys.executable, "-m", "stlmission.experiments.cli.main", "check",
             str(specs / "handover.stl")], stdout=write, stderr=subprocess.PIPE, text=True,
            timeout=120)
    finally:
        os.close(write)
    assert (done.returncode, done.stderr) == (141, "")


def test_an_unexpected_exception_is_one_internal_error_line_and_exit_3(specs, monkeypatch,
                                                                       capsys):
    def broken(mission):
        raise ZeroDivisionError("float division by zero")

    monkeypatch.setattr("stlmission.experiments.cli.check.describe", broken)
    monkeypatch.delenv("STLMISSION_DEBUG", raising=False)
    assert main(["check", str(specs / "handover.stl")]) == 3
    assert capsys.readouterr().err == (
        "stlmission: internal error: ZeroDivisionError: float division by zero (please "
        "report; rerun with STLMISSION_DEBUG=1 for the traceback)\n")
    monkeypatch.setenv("STLMISSION_DEBUG", "1")
    with pytest.raises(ZeroDivisionError):
        main(["check", str(specs / "handover.stl")])


@pytest.mark.parametrize(("module", "name"), [
    ("stlmission.runtime.config", "RuntimeConfigError"),
    ("stlmission.runtime.disturbances", "DisturbanceError"),
    ("stlmission.compiler.semantics.expressions", "MonitorError"),
    ("stlmission.compiler.language.units", "UnitError"),
    ("stlmission.compiler.language.errors", "PlanningError"),
    ("stlmission.compiler.vehicles.multirotor", "VehicleError"),
    ("stlmission.compiler.semantics.signals", "TrajectoryError"),
])
def test_every_project_error_is_one_error_line_and_exit_2(specs, monkeypatch, capsys,
                                                          module, name):
    import importlib

    error = getattr(importlib.import_module(module), name)

    def failing(mission):
        raise error("the input is wrong here")

    monkeypatch.setattr("stlmission.experiments.cli.check.describe", failing)
    assert main(["check", str(specs / "handover.stl")]) == 2
    assert capsys.readouterr().err == "stlmission: error: the input is wrong here\n"


def test_check_does_not_load_casadi_or_the_runtime(specs):
    import subprocess
    import sys

    code = ("import sys; from stlmission.experiments.cli.main import main; "
            f"main(['check', {str(specs / 'handover.stl')!r}]); "
            "print(sorted(m for m in ('casadi', 'stlmission.runtime.config', 'dask') "
            "if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert done.stdout.splitlines()[-1] == "[]"


@pytest.mark.parametrize(("flag", "value", "expected"), [
    ("--kappa", "nan", "--kappa: expected a finite number, got nan"),
    ("--kappa", "inf", "--kappa: expected a finite number, got inf"),
    ("--energy-weight", "-0.5", "--energy-weight: expected a finite number >= 0, got -0.5"),
    ("--energy-weight", "1e999", "--energy-weight: expected a finite number >= 0, got inf"),
    ("--smoothing", "0", "--smoothing: expected a number in (0, 1e+06], got 0"),
    ("--smoothing", "-inf", "--smoothing: expected a number in (0, 1e+06], got -inf"),
    ("--smoothing", "1e308", "--smoothing: expected a number in (0, 1e+06], got 1e+308"),
])
def test_plan_refuses_a_non_finite_or_out_of_range_number(specs, tmp_path, capsys, flag, value,
                                                          expected):
    out = tmp_path / "plan"
    assert main(["plan", str(specs / "handover.stl"), f"{flag}={value}", "--out", str(out)]) == 2
    assert capsys.readouterr().err == f"stlmission: error: {expected}\n"
    assert not out.exists()


def test_plan_refuses_an_out_that_is_a_file_before_solving(specs, tmp_path, capsys):
    existing = tmp_path / "notes.txt"
    existing.write_text("mine")
    assert main(["plan", str(specs / "handover.stl"), "--out", str(existing)]) == 2
    assert capsys.readouterr().err == (
        f"stlmission: error: --out: {existing} is a file; give a folder for the plan's "
        "files\n")
    assert existing.read_text() == "mine"
    below = existing / "plan"
    assert main(["plan", str(specs / "handover.stl"), "--out", str(below)]) == 2
    assert capsys.readouterr().err == (
        f"stlmission: error: --out: {below} is under the file {existing}; give a folder "
        "for the plan's files\n")


def test_plan_refuses_an_unwritable_out_before_solving(specs, capsys):
    # /proc takes no new files, even from root
    assert main(["plan", str(specs / "handover.stl"), "--out", "/proc/stlmission/plan"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("stlmission: error: --out: cannot write in /proc: ")
    assert len(err.splitlines()) == 1


def test_parquet_outputs_get_the_mode_of_a_plain_file(tmp_path):
    import os

    from stlmission.experiments.trajectory_io import write_table_atomic

    previous = os.umask(0o022)
    try:
        write_table_atomic(pd.DataFrame({"t": [0.0, 0.1]}), tmp_path / "t.parquet")
        plain = tmp_path / "plain.txt"
        plain.write_text("x")
    finally:
        os.umask(previous)
    assert (tmp_path / "t.parquet").stat().st_mode & 0o777 == 0o644
    assert plain.stat().st_mode & 0o777 == 0o644


def test_a_missing_or_directory_mission_is_bad_input(specs, tmp_path, capsys):
    missing = tmp_path / "none.stl"
    assert main(["check", str(missing)]) == 2
    assert capsys.readouterr().err == (f"stlmission: error: cannot read '{missing}': No such "
                                       "file or directory\n")
    assert main(["check", str(tmp_path)]) == 2
    assert capsys.readouterr().err == (f"stlmission: error: {tmp_path}: is a directory; a "
                                       "mission is a .stl file\n")
    assert main(["check", "/dev/zero"]) == 2  # not read forever
    assert capsys.readouterr().err == ("stlmission: error: /dev/zero: is not a regular file; "
                                       "a mission is a .stl file\n")


def test_a_bad_set_value_is_reported_once(specs, capsys):
    assert main(["check", str(specs / "handover.stl"), "--set", "v_max=abc"]) == 2
    err = capsys.readouterr().err
    assert err.count("--set v_max=abc") == 1


@pytest.mark.slow
def test_plan_prints_the_energy_with_its_unit_and_writes_plain_files(specs, tmp_path, capsys):
    import os

    out = tmp_path / "plan"
    previous = os.umask(0o022)
    try:
        assert main(["plan", str(specs / "handover.stl"), "--out", str(out)]) == 0
    finally:
        os.umask(previous)
    text = capsys.readouterr().out
    energy = next(line for line in text.splitlines() if line.startswith("energy "))
    assert " paper units (sum over samples of c_f Omega^1.5 [N Hz] + kinetic energy [J]; " \
        in energy
    for name in ("trajectory.parquet", "plan.parquet", "plan.png"):
        assert (out / name).stat().st_mode & 0o777 == 0o644, name
    # the plan scores as planned through the trajectory check
    assert main(["robustness", str(specs / "handover.stl"), "--trajectory",
                 str(out / "trajectory.parquet")]) == 0
    assert capsys.readouterr().err == ""


def test_a_control_character_in_a_file_name_is_escaped(specs, tmp_path, capsys):
    path = tmp_path / "flight\x1b[31m.csv"
    assert main(["robustness", str(specs / "handover.stl"), "--trajectory", str(path)]) == 2
    err = capsys.readouterr().err
    assert "\x1b" not in err and "flight\\x1b[31m.csv" in err


def test_two_plans_of_one_mission_method_and_w_have_two_plan_ids(tmp_path):
    # kappa changes the plan (not the mission, method or w): risk keys its runs on plan_id
    mission = str(ROOT / "specs" / "benchmarks" / "reach_avoid.stl")
    ids = []
    for kappa in ("0.01", "0.05"):
        out = tmp_path / kappa
        main(["plan", mission, "-w", "1000", "--kappa", kappa, "--out", str(out),
              "--no-figure"])
        summary = pd.read_parquet(out / "plan.parquet")
        trajectory = pd.read_parquet(out / "trajectory.parquet")
        [plan_id] = set(trajectory["plan_id"]) | set(summary["plan_id"])
        ids.append(plan_id)
    assert ids[0] != ids[1]
    assert ids[0].rsplit("-", 1)[0] == ids[1].rsplit("-", 1)[0]  # the same mission, method, w
