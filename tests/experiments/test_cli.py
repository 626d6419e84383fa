"""The command line: check and robustness, as a user runs them."""

import pandas as pd
import pytest

from stlmission.experiments.cli.main import main

FLIGHT = "examples/handover_trajectory.csv"


def test_check_prints_normal_form_horizon_predicates_and_critical(specs, capsys):
    assert main(["check", str(specs / "handover.stl"), "--set", "approach=front"]) == 0
    out = capsys.readouterr().out
    assert "formula horizon: 170 steps (17 s)" in out
    assert "always[0 steps, 170 steps]" in out
    assert "vis := " in out and "ho := position in handover" in out
    assert "critical: ws and obs and beh" in out
    assert "approach=front" in out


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
