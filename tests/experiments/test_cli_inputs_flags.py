"""Flags and errors of the command line: `risk --cov` / `--rpy-cov` variances within the
bounds a pose can be sampled at, and every error without a place in a mission text printed
as one `stlmission: error:` line (docs/cli.md, "Errors")."""

from __future__ import annotations

import warnings

import pytest

from stlmission.experiments.cli.main import main
from tests.support.handover_plan import HANDOVER

# -- variances (item 11) --------------------------------------------------------------------


@pytest.fixture(scope="module")
def trajectory_file(tmp_path_factory, trajectory):
    path = tmp_path_factory.mktemp("risk") / "trajectory.parquet"
    trajectory.to_parquet(path)
    return path


@pytest.mark.parametrize(("flag", "value", "message"), [
    ("--cov", "operator:1e308,1e308,0",
     "--cov: variance 1e+308 m^2 is beyond the largest this analysis takes, 1e+12 m^2 (a "
     "standard deviation of 1e+06 m, the largest coordinate), got '1e308,1e308,0'"),
    ("--cov", "0,1.0001e12,0",
     "--cov: variance 1.0001e+12 m^2 is beyond the largest this analysis takes, 1e+12 m^2 (a "
     "standard deviation of 1e+06 m, the largest coordinate), got '0,1.0001e12,0'"),
    ("--rpy-cov", "1e308,0,0",
     "--rpy-cov: variance 1e+308 rad^2 is beyond the largest this analysis takes, 39.4784 "
     "rad^2 (a standard deviation of a full turn, 2 pi rad), got '1e308,0,0'"),
])
def test_a_huge_variance_is_refused_naming_the_flag_and_the_bound(trajectory_file, tmp_path,
                                                                  capsys, flag, value,
                                                                  message):
    out = tmp_path / "out"
    assert main(["risk", str(HANDOVER), "--trajectory", str(trajectory_file), "--samples",
                 "5", "--out", str(out), flag, value]) == 2
    assert capsys.readouterr().err == f"stlmission: error: {message}\n"
    assert not out.exists()


@pytest.mark.parametrize(("flag", "value"), [("--cov", "operator:1e12,1e12,0"),
                                             ("--rpy-cov", "39,39,39")])
def test_the_largest_variance_gives_finite_numbers_without_warnings(trajectory_file, tmp_path,
                                                                    capsys, flag, value):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a NumPy overflow warning becomes an internal error
        assert main(["risk", str(HANDOVER), "--trajectory", str(trajectory_file),
                     "--samples", "5", "--out", str(tmp_path / "out"), flag, value]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    assert " inf" not in captured.out.split("[exact]")[1].split("\n")[0]  # mean and std


# -- errors without a place in a mission text (item 13) -------------------------------------


def test_a_set_naming_no_param_is_one_stlmission_error_line(capsys):
    assert main(["check", str(HANDOVER), "--set", "nosuch=1"]) == 2
    assert capsys.readouterr().err == (
        "stlmission: error: --set nosuch: the mission has no param 'nosuch'\n")


def test_a_missing_mission_file_is_one_stlmission_error_line(tmp_path, capsys):
    missing = tmp_path / "nonexist.stl"
    assert main(["check", str(missing)]) == 2
    assert capsys.readouterr().err == (
        f"stlmission: error: cannot read '{missing}': No such file or directory\n")


def test_an_error_at_a_place_keeps_its_file_line_column_form(capsys):
    assert main(["check", str(HANDOVER), "--set", "gamma=3"]) == 2
    first, source, caret = capsys.readouterr().err.splitlines()
    assert first.startswith(f"{HANDOVER}:") and ": error: --set gamma=3: 'gamma' is an " \
        "angle, so the value needs a unit such as deg" in first
    assert "param gamma" in source and caret.strip().startswith("^")


def test_a_huge_declared_variance_is_refused_naming_the_frame(trajectory_file, tmp_path,
                                                              capsys):
    # the mission's own uncertainty, through a --set of its param: the same bound
    out = tmp_path / "out"
    assert main(["risk", str(HANDOVER), "--trajectory", str(trajectory_file), "--samples",
                 "5", "--out", str(out), "--set", "sigma2_xy=1e308 m^2"]) == 2
    assert capsys.readouterr().err == (
        "stlmission: error: the position variance of frame 'operator' (declared): 1e+308 m^2 "
        "is beyond the largest this analysis takes, 1e+12 m^2 (a standard deviation of "
        "1e+06 m, the largest coordinate)\n")
    assert not out.exists()


def test_a_warning_is_one_stlmission_line(specs, tmp_path, capsys):
    """A random draw that cannot act warns; the CLI says so in its own one-line form, not
    Python's (file:line: Category: text, then the source line)."""
    code = main(["simulate", str(specs / "handover.stl"), "--plan",
                 str(specs / "examples" / "handover_trajectory.csv"), "--random-gusts", "1",
                 "--runtime", "random_gusts.start_min=40", "--runtime",
                 "random_gusts.start_max=50", "--no-figures", "--no-replan",
                 "--out", str(tmp_path / "flight")])
    assert code == 0
    (line,) = [x for x in capsys.readouterr().err.splitlines() if "never acts" in x]
    assert line.startswith("stlmission: warning: random_gusts(seed=0, count=1): gust[0].start:")
    assert line.endswith("it never acts; this draw is flown without it")
