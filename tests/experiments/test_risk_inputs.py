"""`stlmission risk` refuses bad input with one sentence (exit 2) and bounds its memory:
the plan's grid and mission, every number of the command line, chunked sampling that
gives the same numbers as one chunk, the request beyond the machine's means, the file
modes and the output folder (issue 16)."""

from __future__ import annotations

import contextlib
import io
import re
import stat
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stlmission.compiler import ir
from stlmission.compiler.semantics.geometry import FramePose, rotation_matrices
from stlmission.experiments.cli.main import main
from stlmission.experiments.risk.analysis import (
    analyse_risk,
    frame_uncertainty,
    paper_levels,
    sample_frame_poses,
)
from stlmission.experiments.risk.memory import RiskRequestError, check_means, risk_cost
from stlmission.experiments.risk.sampling import pose_chunks
from tests.support.handover_plan import HANDOVER


def _plan_folder(path, trajectory, mission) -> None:
    """A plan folder as `stlmission plan` writes it: the trajectory and a summary with the
    mission hash and the params."""
    path.mkdir(parents=True, exist_ok=True)
    trajectory.to_parquet(path / "trajectory.parquet")
    summary = {"plan_id": "hand-made", "mission_hash": mission.content_hash,
               **{f"param_{k}": str(v) for k, v in mission.params.items()}}
    pd.DataFrame([summary]).to_parquet(path / "plan.parquet")


def _error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.startswith("stlmission: error: ") and "\n" not in err and "Traceback" not in err
    return err


# -- chunks ------------------------------------------------------------------------------

def test_pose_chunks_equal_one_draw_for_two_frames():
    """Two uncertain frames: the stream is frame a's positions, its angles, then frame
    b's; 7 poses at a time give exactly the poses of one draw."""
    a = ir.FrameUncertainty("a", (1.0, 0.0, 0.0), (0.1, 0.2, 0.3), (0.0, 0.1, 0.0),
                            (0.01, 0.02, 0.03))
    b = ir.FrameUncertainty("b", (0.0, 2.0, 0.0), (0.5, 0.5, 0.0), (0.0, 0.0, 1.0),
                            (0.0, 0.0, 0.2))
    rng = np.random.default_rng(11)
    whole = {u.frame: sample_frame_poses(u, 30, rng) for u in (a, b)}
    parts = list(pose_chunks((a, b), 30, np.random.default_rng(11), 7))
    assert [start for start, _ in parts] == [0, 7, 14, 21, 28]
    for frame in ("a", "b"):
        position = np.concatenate([poses[frame].position for _, poses in parts])
        rotation = np.concatenate([poses[frame].rotation for _, poses in parts])
        assert np.array_equal(position, whole[frame].position)
        assert np.array_equal(rotation, whole[frame].rotation)


def test_tiny_chunks_give_the_numbers_of_one_chunk(mission, trajectory):
    levels = paper_levels(frame_uncertainty(mission.ir, "operator"))[:2]
    kwargs = {"samples": 45, "seed": 4, "levels": levels, "smooth": True, "margins": True}
    one = analyse_risk(mission.compiled, trajectory, chunk=1000, **kwargs)
    tiny = analyse_risk(mission.compiled, trajectory, chunk=4, **kwargs)
    pd.testing.assert_frame_equal(one.table, tiny.table)
    pd.testing.assert_frame_equal(one.samples, tiny.samples)


def test_sink_receives_every_row_and_the_table_is_unchanged(mission, trajectory):
    tables: list[pd.DataFrame] = []
    streamed = analyse_risk(mission.compiled, trajectory, samples=30, seed=2, chunk=8,
                            sink=tables.append)
    kept = analyse_risk(mission.compiled, trajectory, samples=30, seed=2)
    assert streamed.samples is None and len(tables) == 4
    pd.testing.assert_frame_equal(pd.concat(tables, ignore_index=True), kept.samples)
    pd.testing.assert_frame_equal(streamed.table, kept.table)


def test_chunk_fits_the_budget():
    cost = risk_cost(10**8, 4, 1, 1, 0, 171, budget=2**20)
    assert cost.chunk * 2 * 8 * (18 + 9) <= 2**20 < (cost.chunk + 1) * 2 * 8 * (18 + 9)
    assert cost.memory == cost.chunk * 2 * 8 * 27 + 4 * 8 * 10**8


# -- beyond the machine's means -------------------------------------------------------------

def test_more_than_a_billion_is_refused_with_the_figures():
    with pytest.raises(RiskRequestError, match=r"more than 1e\+09 .* 3\.2e\+03 GB of memory"):
        check_means(10**11, risk_cost(10**11, 1, 1, 1, 0, 171), None)


def test_more_than_the_memory_is_refused_with_the_figures():
    cost = risk_cost(10**8, 1, 1, 1, 0, 171)
    with pytest.raises(RiskRequestError, match=r"needs about 3\.2\d*e\+09 GB .* use at most"):
        check_means(10**8, replace(cost, memory=cost.memory * 10**9), None)


def test_cli_refuses_an_impossible_sample_count(tmp_path, trajectory, mission, capsys):
    _plan_folder(tmp_path / "plan", trajectory, mission)
    assert main(["risk", str(HANDOVER), "--plan", str(tmp_path / "plan"),
                 "--samples", str(10**10)]) == 2
    assert "GB" in _error(capsys)
    assert not (tmp_path / "plan" / "risk").exists()


# -- the plan: its grid and its mission --------------------------------------------------------

@pytest.mark.parametrize(("change", "message"), [
    (lambda t: t.head(50), r"4\.9 s.*17 s"),
    (lambda t: t.iloc[::-1].reset_index(drop=True), r"row 2"),
    (lambda t: t.assign(t=t["t"] * 2), r"0\.2 s"),
    (lambda t: t.assign(p_x=t["p_x"].where(t.index != 9)), r"'p_x'.*row 10|row 10.*'p_x'"),
    (lambda t: t.drop(columns="t"), r"'t'"),
])
def test_trajectory_off_the_grid_is_refused(tmp_path, trajectory, mission, capsys, change,
                                            message):
    _plan_folder(tmp_path / "plan", change(trajectory), mission)
    assert main(["risk", str(HANDOVER), "--plan", str(tmp_path / "plan"),
                 "--samples", "10"]) == 2
    assert re.search(message, _error(capsys))


def test_plan_for_other_params_is_refused_naming_them(tmp_path, trajectory, mission, capsys):
    _plan_folder(tmp_path / "plan", trajectory, mission)
    argv = ["risk", str(HANDOVER), "--plan", str(tmp_path / "plan"), "--samples", "10",
            "--set", "approach=front", "--set", "v_max=0.5 m/s"]
    assert main(argv) == 2
    error = _error(capsys)
    assert "approach = left in the plan, front here" in error
    assert "v_max = 0.4 m/s in the plan, 0.5 m/s here" in error and "--allow-mismatch" in error
    assert main([*argv, "--allow-mismatch"]) == 0
    captured = capsys.readouterr()
    assert "note: the plan was made for other params" in captured.err
    assert (tmp_path / "plan" / "risk" / "risk.parquet").exists()


def test_plan_for_the_same_params_runs(tmp_path, trajectory, mission, capsys):
    _plan_folder(tmp_path / "plan", trajectory, mission)
    assert main(["risk", str(HANDOVER), "--plan", str(tmp_path / "plan"), "--samples", "10",
                 "--set", "approach=left"]) == 0
    assert "note" not in capsys.readouterr().err


# -- numbers of the command line ---------------------------------------------------------------

@pytest.mark.parametrize(("extra", "flag"), [
    (["--samples", "0"], "--samples"),
    (["--seed", "-1"], "--seed"),
    (["--cov", "0.1,inf,0"], "--cov"),
    (["--cov", "nan,0.1,0"], "--cov"),
    (["--cov", "0.1,-0.01,0"], "--cov"),
    (["--beta", "nan"], "--beta"),
    (["--delta", "nan"], "--delta"),
    (["--delta", "0"], "--delta"),
    (["--target", "nan"], "--target"),
])
def test_bad_number_names_its_flag(tmp_path, trajectory, capsys, extra, flag):
    path = tmp_path / "trajectory.parquet"
    trajectory.to_parquet(path)
    assert main(["risk", str(HANDOVER), "--trajectory", str(path), "--out",
                 str(tmp_path / "out"), *extra]) == 2
    assert flag in _error(capsys)


# -- the outputs -----------------------------------------------------------------------------

def test_outputs_are_readable_by_all_and_go_next_to_the_plan(tmp_path, trajectory, mission):
    _plan_folder(tmp_path / "plan", trajectory, mission)
    assert main(["risk", str(HANDOVER), "--plan", str(tmp_path / "plan"),
                 "--samples", "20"]) == 0
    out = tmp_path / "plan" / "risk"
    for name in ("risk.parquet", "samples.parquet", "risk_histogram.png"):
        assert stat.S_IMODE((out / name).stat().st_mode) == 0o644
    assert not list(out.glob("*.tmp"))


def test_out_at_a_file_is_refused(tmp_path, trajectory, mission, capsys):
    _plan_folder(tmp_path / "plan", trajectory, mission)
    (tmp_path / "file").write_text("")
    assert main(["risk", str(HANDOVER), "--plan", str(tmp_path / "plan"), "--samples", "5",
                 "--out", str(tmp_path / "file")]) == 2
    assert "is a file" in _error(capsys)


# -- whatever the input: a sentence or a correct result ---------------------------------------

NUMBER = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32),
                   st.sampled_from(["-0", "1e400", "x", ""]))


def _mutated(trajectory: pd.DataFrame, kind: str, rows: int, seed: int) -> pd.DataFrame:
    rng = np.random.default_rng(abs(seed))
    if kind == "drop":
        return trajectory.drop(index=rng.choice(len(trajectory), rows, replace=False))
    if kind == "shuffle":
        return trajectory.sample(frac=1.0, random_state=abs(seed))
    if kind == "nan":
        # a column the handover's formula reads (a NaN where nothing reads is harmless)
        column = rng.choice(["p_x", "p_y", "p_z", "v_x", "v_y", "v_z", "yaw"])
        return trajectory.assign(**{column: trajectory[column].where(
            trajectory.index != rows % len(trajectory))})
    return trajectory


@settings(max_examples=30, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cov=st.lists(NUMBER, min_size=2, max_size=4), samples=st.integers(-3, 40),
       seed=st.integers(-2, 10), mutation=st.sampled_from(["none", "drop", "shuffle", "nan"]),
       rows=st.integers(1, 170), levels=st.booleans())
def test_any_input_gives_a_sentence_or_a_correct_result(tmp_path_factory, trajectory,
                                                       mission, cov, samples, seed,
                                                       mutation, rows, levels):
    folder = tmp_path_factory.mktemp("plan")
    _plan_folder(folder, _mutated(trajectory, mutation, rows, seed), mission)
    argv = ["risk", str(HANDOVER), "--plan", str(folder), f"--samples={samples}",
            f"--seed={seed}", "--out", str(folder / "out")]
    argv += ["--levels", "paper"] if levels else ["--cov=" + ",".join(map(str, cov))]
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(argv)
    if code == 2:
        assert err.getvalue().startswith("stlmission: error: ")
        return
    # only the plan as written can be scored: a dropped, shuffled or NaN row is refused
    assert code == 0 and mutation == "none"
    table = pd.read_parquet(folder / "out" / "risk.parquet")
    written = pd.read_parquet(folder / "out" / "samples.parquet")
    assert set(table["K"]) == {samples} and len(written) == samples * table["level"].nunique()
    for level, group in written.groupby("level"):
        rows_of = table[table["level"] == level]
        assert rows_of["violation_probability"].iloc[0] == pytest.approx(
            float(np.mean(group["robustness"] <= 0)))
    # the first realisation, scored independently by the mission with its written pose
    first = written.iloc[0]
    pose = FramePose(np.array([[first[f"operator_{a}"] for a in "xyz"]]), rotation_matrices(
        np.array([[first[f"operator_{a}"] for a in ("roll", "pitch", "yaw")]])))
    assert mission.robustness(trajectory, frames={"operator": pose})[0] == pytest.approx(
        first["robustness"], abs=1e-9)
