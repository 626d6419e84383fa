"""A trajectory for a mission is checked against its grid t_k = k * step, k = 0..N."""

import numpy as np
import pandas as pd
import pytest

from stlmission.compiler.semantics.signals import TrajectoryError
from stlmission.experiments.cli.main import main
from stlmission.experiments.trajectory_grid import on_mission_grid
from stlmission.mission import load_mission
from tests.support.paths import SPECS

HANDOVER = SPECS / "handover.stl"
FLIGHT = SPECS / "examples" / "handover_trajectory.csv"


@pytest.fixture(scope="module")
def mission():
    return load_mission(HANDOVER).compiled


@pytest.fixture(scope="module")
def flight() -> pd.DataFrame:
    return pd.read_csv(FLIGHT)


def refusal(table: pd.DataFrame, mission) -> str:
    with pytest.raises(TrajectoryError) as error:
        on_mission_grid(table, mission, "f.csv")
    return str(error.value)


def test_the_shipped_trajectory_is_on_the_grid_and_taken_as_it_is(mission, flight):
    table, note = on_mission_grid(flight, mission, "f.csv")
    assert note is None
    assert np.array_equal(table["t"], np.arange(171) * 0.1)
    assert np.array_equal(table["p_x"], flight["p_x"])


def test_shuffled_rows_are_refused_at_the_first_row_out_of_order(mission, flight):
    shuffled = flight.iloc[[0, 1, 3, 2, *range(4, 171)]]
    assert refusal(shuffled, mission) == (
        "f.csv: row 4: t = 0.2 s comes before the previous row's t = 0.3 s; "
        "the rows must be sorted by t, without repeats")


def test_a_doubled_t_is_a_coarser_grid_and_refused(mission, flight):
    message = refusal(flight.assign(t=flight["t"] * 2), mission)
    assert message.startswith("f.csv: row 2: t jumps from 0 s to 0.2 s, more than the "
                              "mission's step 0.1 s")


def test_a_constant_t_is_refused(mission, flight):
    assert refusal(flight.assign(t=3.0), mission).startswith("f.csv: t is 3 s in every row")


def test_a_duplicated_row_is_refused_naming_it(mission, flight):
    duplicated = pd.concat([flight.iloc[:6], flight.iloc[5:]])
    assert refusal(duplicated, mission).startswith(
        "f.csv: row 7: t = 0.5 s repeats the previous row's t = 0.5 s")


def test_100_of_171_rows_is_too_short_naming_the_last_t_and_the_horizon(mission, flight):
    assert refusal(flight.iloc[:100], mission) == (
        "f.csv: too short: the last row (100) is at t = 9.9 s, before the mission's "
        "horizon 17 s (171 samples every 0.1 s)")


def test_a_single_row_is_refused(mission, flight):
    assert refusal(flight.iloc[:1], mission).startswith(
        "f.csv: the trajectory has a single row (t = 0 s)")


def test_a_gap_is_refused_at_the_row_after_it(mission, flight):
    gapped = flight.drop(index=[50, 51])
    assert refusal(gapped, mission).startswith(
        "f.csv: row 51: t jumps from 4.9 s to 5.2 s")


def test_a_trajectory_starting_late_is_refused(mission, flight):
    assert refusal(flight.assign(t=flight["t"] + 0.05), mission).startswith(
        "f.csv: row 1: the trajectory starts at t = 0.05 s")


def test_a_missing_t_column_is_refused(mission, flight):
    assert refusal(flight.drop(columns=["t"]), mission).startswith(
        "f.csv: the trajectory has no column 't'")


@pytest.mark.parametrize(("value", "shown"), [(np.nan, "empty or NaN"), (np.inf, "inf"),
                                              (-np.inf, "-inf")])
def test_non_finite_samples_are_errors_with_row_and_column(mission, flight, value, shown):
    bad = flight.copy()
    bad.loc[7, "p_y"] = value
    assert refusal(bad, mission) == (
        f"f.csv: row 8 (t = 0.7 s): column 'p_y' is {shown}; a trajectory's values must "
        "be finite numbers")


def test_a_non_finite_t_is_an_error_at_its_row(mission, flight):
    bad = flight.copy()
    bad.loc[3, "t"] = np.nan
    assert refusal(bad, mission).startswith("f.csv: row 4: column 't' is empty or NaN")


def test_a_word_in_a_numeric_column_is_an_error_at_its_row(mission, flight):
    bad = flight.astype({"p_z": object})
    bad.loc[12, "p_z"] = "high"
    assert refusal(bad, mission) == "f.csv: row 13: column 'p_z' is 'high', not a number"


def test_an_unused_column_may_hold_anything(mission, flight):
    table, _ = on_mission_grid(flight.assign(omega_x=np.nan), mission, "f.csv")
    assert len(table) == 171


def test_a_finer_grid_of_a_linear_trajectory_is_resampled_exactly(mission):
    t = np.arange(0, 17.0 + 1e-9, 0.025)
    fine = pd.DataFrame({"t": t, "p_x": 0.5 * t - 1.0, "yaw": np.pi - 0.01 + 0.002 * t})
    fine["yaw"] = np.angle(np.exp(1j * fine["yaw"]))  # wraps to -pi once, near t = 5 s
    for column in ("p_y", "p_z", "v_x", "v_y", "v_z", *(f"xi_{i}" for i in range(1, 7))):
        fine[column] = 2.0 * t
    table, note = on_mission_grid(fine, mission, "fine.csv")
    grid = np.arange(171) * 0.1
    assert np.array_equal(table["t"], grid)
    assert np.allclose(table["p_x"], 0.5 * grid - 1.0, atol=1e-12)
    # the angle is interpolated unwrapped: no sample swept back through 0
    assert np.allclose(np.exp(1j * table["yaw"]), np.exp(1j * (np.pi - 0.01 + 0.002 * grid)),
                       atol=1e-12)
    assert note == ("fine.csv: resampled 681 rows (t from 0 to 17 s) at the mission's step "
                    "0.1 s by linear interpolation (171 samples)")


def test_an_offset_grid_covering_the_horizon_is_resampled(mission, flight):
    t = np.arange(-0.05, 17.1, 0.1)
    offset = pd.DataFrame({c: np.interp(t, flight["t"], flight[c]) for c in flight.columns})
    offset["t"] = t
    table, note = on_mission_grid(offset, mission, "f.csv")
    assert note is not None and "resampled" in note
    assert np.array_equal(table["t"], np.arange(171) * 0.1)


def test_rows_after_the_horizon_are_dropped_with_a_note(mission, flight):
    longer = pd.concat([flight, flight.iloc[-3:].assign(t=[17.1, 17.2, 17.3])])
    table, note = on_mission_grid(longer, mission, "f.csv")
    assert len(table) == 171
    assert note.startswith("f.csv: ignored 3 row(s) outside the mission's 171 samples")


def run_robustness(path, capsys) -> tuple[int, str, str]:
    code = main(["robustness", str(HANDOVER), "--trajectory", str(path)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_robustness_refuses_shuffled_rows(flight, tmp_path, capsys):
    path = tmp_path / "shuffled.csv"
    flight.sample(frac=1.0, random_state=0).to_csv(path, index=False)
    code, out, err = run_robustness(path, capsys)
    assert code == 2 and out == ""
    assert err.startswith(f"stlmission: error: {path}: row ")
    assert "the rows must be sorted by t" in err


def test_robustness_of_a_finer_grid_says_it_resampled(flight, tmp_path, capsys):
    t = np.arange(0, 17.0 + 1e-9, 0.05)
    fine = pd.DataFrame({c: np.interp(t, flight["t"], flight[c]) for c in flight.columns})
    path = tmp_path / "fine.csv"
    fine.to_csv(path, index=False)
    code, out, err = run_robustness(path, capsys)
    assert code == 0
    assert out.startswith("robustness 0.2691  (satisfied)")  # the samples k * step are kept
    assert err.startswith(f"stlmission: note: {path}: resampled 341 rows")


def test_robustness_of_nan_samples_is_an_error_not_nan(flight, tmp_path, capsys):
    path = tmp_path / "nan.csv"
    flight.assign(p_x=np.where(flight.index == 20, np.nan, flight["p_x"])).to_csv(
        path, index=False)
    code, out, err = run_robustness(path, capsys)
    assert code == 2 and "nan" not in out
    assert err == (f"stlmission: error: {path}: row 21 (t = 2 s): column 'p_x' is empty or "
                   "NaN; a trajectory's values must be finite numbers\n")
