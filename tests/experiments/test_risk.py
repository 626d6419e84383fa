"""Uncertainty-aware risk analysis (experiments/risk.py, `stlmission risk`)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import stlmission
from stlmission.compiler import ir
from stlmission.compiler.semantics.geometry import FramePose, rotation_matrices, rotation_matrix
from stlmission.compiler.semantics.robustness import SmoothSemantics
from stlmission.experiments.cli.main import main
from stlmission.experiments.risk.analysis import (
    analyse_risk,
    batch_robustness,
    cvar_lower_bound,
    frame_uncertainty,
    paper_levels,
    robustness_support,
    sample_frame_poses,
)
from stlmission.experiments.risk.measures import conditional_value_at_risk_bounds, dkw_epsilon
from stlmission.experiments.risk.rows import cvar_upper_bound, risk_rows
from stlmission.experiments.sweep.cells import LevelSpec, RiskSettings
from stlmission.experiments.sweep.stages import risk_levels
from stlmission.mission import load_mission
from tests.support.handover_plan import HANDOVER
from tests.support.paths import ROOT

BOX_MISSION = """\
mission box_in_frame
horizon 1 s
step 0.1 s
frame person at (1, 2, 0) m rpy (0, 0, 90) deg
uncertainty person position mean (1, 2, 0) m variance (0.01 m^2, 0.01 m^2, 0 m^2)
region target = box x [0.5, 1.5] y [-0.2, 0.2] z [0, 2] m in person
spec := always[0 s, 1 s] position in target
"""


@pytest.fixture(scope="module")
def box_mission(tmp_path_factory):
    path = tmp_path_factory.mktemp("box") / "box.stl"
    path.write_text(BOX_MISSION)
    return load_mission(path)


def _still(point, n=11) -> dict[str, np.ndarray]:
    p = np.asarray(point, float)
    columns = {f"p_{a}": np.full(n, p[i]) for i, a in enumerate("xyz")}
    columns.update({c: np.zeros(n) for c in ("roll", "pitch", "yaw", "v_x", "v_y", "v_z")})
    return columns


def test_rotated_translated_region_hand_placed_points(box_mission):
    """person at (1, 2, 0) yawed 90 deg: frame x is world +y, frame y is world -x. The
    target box spans frame x in [0.5, 1.5], y in [-0.2, 0.2], i.e. world x in [0.8, 1.2],
    y in [2.5, 3.5]."""
    centre = (1.0, 3.0, 1.0)
    # distance to the nearest face: 0.2 (world x sides)
    assert box_mission.robustness(_still(centre)) == pytest.approx(0.2)
    # 0.3 beyond the far face in world y (frame x = 1.8): -0.3
    assert box_mission.robustness(_still((1.0, 3.8, 1.0))) == pytest.approx(-0.3)
    # batched poses: the nominal pose, and one shifted by +0.1 m in world x
    R = rotation_matrix(0.0, 0.0, np.pi / 2)
    poses = {"person": FramePose(np.array([[1.0, 2.0, 0.0], [1.1, 2.0, 0.0]]),
                                 np.stack([R, R]))}
    rho = batch_robustness(box_mission.compiled, _still(centre), poses)
    assert rho == pytest.approx([0.2, 0.1])
    # a pose rotated back to yaw 0 at (0, 0, 0): the box is world x [0.5, 1.5], y +-0.2
    poses = {"person": FramePose(np.zeros((1, 3)), np.eye(3)[None])}
    rho = batch_robustness(box_mission.compiled, _still((1.0, 0.1, 1.0)), poses)
    assert rho == pytest.approx([0.1])


def test_batch_equals_pose_by_pose(mission, trajectory):
    poses = sample_frame_poses(mission.ir.uncertainties[0], 64, np.random.default_rng(3))
    rho = batch_robustness(mission.compiled, trajectory, {"operator": poses}, chunk=16)
    smooth = batch_robustness(mission.compiled, trajectory, {"operator": poses},
                              semantics=SmoothSemantics(10.0))
    for i in range(0, 64, 7):
        one = {"operator": FramePose(poses.position[i], poses.rotation[i])}
        assert rho[i] == pytest.approx(mission.robustness(trajectory, frames=one), abs=1e-12)
        assert smooth[i] == pytest.approx(
            mission.robustness(trajectory, frames=one, semantics=SmoothSemantics(10.0)),
            abs=1e-12)
    assert np.all(smooth <= rho + 1e-12)


def test_sampling_statistics(mission):
    u = ir.FrameUncertainty("operator", (0.5, -1.0, 0.0), (0.25, 0.125, 0.0),
                            (0.07, 0.07, 0.09), (0.09, 0.09, 0.52))
    K = 40000
    pose = sample_frame_poses(u, K, np.random.default_rng(11))
    pos = pose.position
    np.testing.assert_allclose(pos.mean(axis=0), u.position_mean, atol=4 * 0.5 / np.sqrt(K))
    np.testing.assert_allclose(pos.var(axis=0), u.position_variance, rtol=0.05, atol=1e-12)
    assert np.all(pos[:, 2] == 0.0)
    # the rotations are exactly Rz Ry Rx of Gaussian angles: recompute from the same stream
    rng = np.random.default_rng(11)
    rng.standard_normal((K, 3))
    rpy = np.asarray(u.rpy_mean) + rng.standard_normal((K, 3)) * np.sqrt(u.rpy_variance)
    np.testing.assert_allclose(pose.rotation, rotation_matrices(rpy))
    np.testing.assert_allclose(rpy.mean(axis=0), u.rpy_mean, atol=4 * 0.73 / np.sqrt(K))
    np.testing.assert_allclose(rpy.var(axis=0), u.rpy_variance, rtol=0.05)
    with pytest.raises(ValueError):
        sample_frame_poses(u, 0, np.random.default_rng(0))


def test_support_is_sound(mission, trajectory):
    rho_min, rho_max = robustness_support(mission.compiled, trajectory, ["operator"])
    assert rho_min == -np.inf  # the plan must be inside regions that move without bound
    # rho <= always ws = min over the trajectory of the workspace margin, and <= ho's 0.6
    assert rho_max <= 0.6 + 1e-12
    widest = paper_levels(frame_uncertainty(mission.ir, "operator"))[3]
    poses = sample_frame_poses(widest.uncertainties[0], 3000, np.random.default_rng(5))
    rho = batch_robustness(mission.compiled, trajectory, {"operator": poses})
    assert rho.max() <= rho_max
    # with no uncertain frame the support collapses to the nominal robustness
    nominal = mission.robustness(trajectory)
    assert robustness_support(mission.compiled, trajectory, []) == pytest.approx((nominal, nominal))


def test_cvar_lower_bound_matches_risk_measures():
    rng = np.random.default_rng(2)
    for K in (7, 100, 2000):
        z = rng.normal(size=K)
        for beta in (0.2, 0.7, 0.9):
            ours = cvar_lower_bound(z, beta, dkw_epsilon(K, 0.01), -5.0)
            theirs = conditional_value_at_risk_bounds(z, beta, 0.01, (-5.0, 5.0))[0]
            assert ours == pytest.approx(theirs, abs=1e-10)


@settings(max_examples=200, deadline=None)
@given(z=st.lists(st.floats(-3.0, 3.0), min_size=1, max_size=60),
       beta=st.floats(0.01, 0.99), delta=st.floats(0.001, 0.5))
def test_cvar_upper_bound_needs_only_the_upper_end_of_the_support(z, beta, delta):
    # the bound of a support (z_min, z_max) whatever z_min is: a loss with no lower bound
    # (robustness unbounded above) still gets a finite upper bound of its CVaR
    losses = np.array(z)
    ours = cvar_upper_bound(losses, beta, dkw_epsilon(losses.size, delta), 3.0)
    for z_min in (-3.0, -1e6):
        theirs = conditional_value_at_risk_bounds(losses, beta, delta, (z_min, 3.0))[1]
        assert ours == pytest.approx(theirs, abs=1e-9)
    with pytest.raises(ValueError, match="above the declared support"):
        cvar_upper_bound(losses, beta, 0.1, float(losses.max()) - 1.0)


def test_a_support_bounded_below_only_still_bounds_the_tail_mean():
    # `always not (position in body)`: rho >= -0.3 m (the body's half-width), no upper end
    rho = np.random.default_rng(4).uniform(-0.3, 2.0, 400)
    [row] = risk_rows("exact", rho, -0.3, np.inf, [0.8], 0.05, 0.8, {})
    expected = cvar_upper_bound(-rho, 0.8, dkw_epsilon(400, 0.05), 0.3)
    assert row["cvar_upper"] == expected and row["robustness_tail_mean_lower"] == -expected
    assert row["cvar"] <= expected <= 0.3 and row["cvar_lower"] == -np.inf


def test_same_seed_same_table_other_seed_same_verdict(mission, trajectory):
    a = analyse_risk(mission.compiled, trajectory, samples=15000, seed=1)
    b = analyse_risk(mission.compiled, trajectory, samples=15000, seed=1)
    c = analyse_risk(mission.compiled, trajectory, samples=15000, seed=2)
    pd.testing.assert_frame_equal(a.table, b.table)
    pd.testing.assert_frame_equal(a.samples, b.samples)
    assert not np.array_equal(a.samples["robustness"], c.samples["robustness"])
    assert list(a.table["certified"]) == list(c.table["certified"])
    row = a.table.iloc[0]
    assert row["K"] == 15000 and row["seed"] == 1 and row["mission_hash"] == mission.content_hash
    assert row["operator_position_variance_x"] == 0.125
    assert np.isinf(row["cvar_upper"]) and np.isfinite(row["cvar_lower"])
    assert row["cvar_lower"] <= row["cvar"]
    assert row["var_lower"] <= row["var"] <= row["var_upper"]
    assert row["robustness_at_least"] == -row["var"]


def test_levels_smooth_and_margins(mission, trajectory):
    levels = paper_levels(frame_uncertainty(mission.ir, "operator"))
    result = analyse_risk(mission.compiled, trajectory, samples=500, levels=levels,
                          smooth=True, margins=True, betas=(0.8,))
    table = result.table
    assert list(table["level"].unique()) == ["p1_hum", "p2_hum", "p3_hum", "p4_hum"]
    assert set(table["semantics"]) == {"exact", "smooth"}
    assert list(table.loc[table["semantics"] == "exact", "operator_position_variance_y"]) == [
        0.125, 0.25, 0.5, 0.75]
    samples = result.samples
    assert len(samples) == 4 * 500
    assert {"smooth_robustness", "margin_ho", "margin_beh", "operator_x"} <= set(samples)
    # margins are taken at the times the nominal plan needs each predicate: world-fixed
    # predicates keep their nominal margin, moving ones vary with the pose
    nominal = mission.margins(trajectory)
    assert np.allclose(samples["margin_ws"], nominal["ws"])
    assert np.allclose(samples["margin_obs"], nominal["obs"])
    assert samples["margin_ho"].std() > 0


def test_cli_writes_files_and_prints_table(tmp_path, trajectory, capsys):
    path = tmp_path / "trajectory.parquet"
    trajectory.to_parquet(path)
    out = tmp_path / "out"
    code = main(["risk", str(HANDOVER), "--trajectory", str(path), "--samples", "400",
                 "--seed", "3", "--cov", "0.25,0.25,0", "--out", str(out)])
    assert code == 0
    printed = capsys.readouterr().out
    assert "VaR" in printed and "loss Z = -rho" in printed and "certified" in printed
    for name in ("risk.parquet", "samples.parquet", "risk_histogram.png"):
        assert (out / name).stat().st_size > 0
    table = pd.read_parquet(out / "risk.parquet")
    assert len(table) == 3 and set(table["operator_position_variance_x"]) == {0.25}
    assert len(pd.read_parquet(out / "samples.parquet")) == 400
    # a plan directory with a plan id
    plan_dir = tmp_path / "plan"
    plan_dir.mkdir()
    trajectory.to_parquet(plan_dir / "trajectory.parquet")
    pd.DataFrame({"plan_id": ["abc123"]}).to_parquet(plan_dir / "plan.parquet")
    assert main(["risk", str(HANDOVER), "--plan", str(plan_dir), "--samples", "200",
                 "--levels", "paper", "--out", str(out)]) == 0
    table = pd.read_parquet(out / "risk.parquet")
    assert set(table["plan_id"]) == {"abc123"} and table["level"].nunique() == 4


def test_the_paper_levels_keep_the_missions_mean_pose(box_mission, tmp_path):
    # the person stands at (1, 2, 0) m facing +y: the paper's variances go about that pose,
    # not about the paper's worker at the origin facing +x
    levels = paper_levels(frame_uncertainty(box_mission.ir, "person"))
    assert [u.position_variance for level in levels for u in level.uncertainties] == [
        (v, v, 0.0) for v in (0.125, 0.25, 0.5, 0.75)]
    for level in levels:
        [u] = level.uncertainties
        assert u.position_mean == (1.0, 2.0, 0.0) and u.rpy_variance == (0.09, 0.09, 0.52)
        assert u.rpy_mean == pytest.approx((0.0, 0.0, np.pi / 2))
    path = tmp_path / "still.parquet"
    pd.DataFrame({"t": np.arange(11) * 0.1, **_still((1.0, 3.0, 1.0))}).to_parquet(path)
    out = tmp_path / "out"
    assert main(["risk", str(box_mission.path), "--trajectory", str(path), "--levels",
                 "paper", "--samples", "400", "--seed", "0", "--out", str(out)]) == 0
    first = pd.read_parquet(out / "samples.parquet").query("level == 'p1_hum'")
    sd = np.sqrt(0.125 / len(first))
    assert abs(first["person_x"].mean() - 1.0) < 4 * sd
    assert abs(first["person_y"].mean() - 2.0) < 4 * sd
    assert abs(first["person_yaw"].mean() - np.pi / 2) < 4 * np.sqrt(0.52 / len(first))


def test_a_predicate_needed_negated_has_its_slack_as_margin(tmp_path):
    # `not inside`: 1.2 m beside the box the margin is how far outside it is, not minus it
    path = tmp_path / "avoid.stl"
    path.write_text(BOX_MISSION.replace("spec := always[0 s, 1 s] position in target",
                                        "inside := position in target\n"
                                        "spec := always[0 s, 1 s] (not inside)"))
    mission = load_mission(path)
    beside = {"t": np.arange(11) * 0.1, **_still((2.2, 3.0, 1.0))}  # 1.2 m along world +x
    result = analyse_risk(mission.compiled, beside, samples=50, seed=0, margins=True)
    samples = result.samples
    assert (samples["robustness"] > 0.5).all()
    np.testing.assert_allclose(samples["margin_inside"], samples["robustness"], atol=1e-12)


def test_a_frame_without_declared_uncertainty_is_its_nominal_pose(tmp_path):
    path = tmp_path / "box.stl"
    path.write_text(BOX_MISSION.replace("uncertainty person", "# uncertainty person"))
    mission = load_mission(path)
    u = frame_uncertainty(mission.ir, "person")
    assert u.position_mean == (1.0, 2.0, 0.0) and u.position_variance == (0.0, 0.0, 0.0)
    assert u.rpy_mean == pytest.approx((0.0, 0.0, np.pi / 2)) and u.rpy_variance == (0, 0, 0)
    with pytest.raises(ValueError, match=r"the mission has no frame 'persn' \(its frames: "
                       r"person\)"):
        frame_uncertainty(mission.ir, "persn")
    # a sweep's level fills in what it leaves out from there, not from the origin
    [level] = risk_levels(mission, RiskSettings(levels=(
        LevelSpec("wide", "person", position_variance=(0.5, 0.5, 0.0)),)))
    [u] = level.uncertainties
    assert u.position_mean == (1.0, 2.0, 0.0) and u.position_variance == (0.5, 0.5, 0.0)
    assert u.rpy_mean == pytest.approx((0.0, 0.0, np.pi / 2))


def test_every_risk_row_says_which_run_mission_and_release_it_is(tmp_path, trajectory):
    path = tmp_path / "trajectory.parquet"
    trajectory.to_parquet(path)

    def run(out, *extra):
        assert main(["risk", str(HANDOVER), "--trajectory", str(path), "--samples", "60",
                     "--out", str(out), *extra]) == 0
        return pd.read_parquet(out / "risk.parquet"), pd.read_parquet(out / "samples.parquet")

    table, samples = run(tmp_path / "a")
    mission = load_mission(HANDOVER)
    [run_id] = set(table["run_id"])
    assert set(samples["run_id"]) == {run_id} and len(run_id) == 16
    assert set(table["mission_hash"]) == set(samples["mission_hash"]) == {
        mission.content_hash}
    assert set(table["plan_id"]) == set(samples["plan_id"]) and len(set(table["plan_id"])) == 1
    assert set(table["package_version"]) == {stlmission.__version__}
    assert json.loads(table["params"].iloc[0]) == json.loads(json.dumps(mission.params))
    # the same inputs are the same run; another seed is another
    assert set(run(tmp_path / "b")[0]["run_id"]) == {run_id}
    assert set(run(tmp_path / "c", "--seed", "1")[0]["run_id"]) != {run_id}


@pytest.mark.parametrize(("rpy_cov", "reading", "printed"), [
    ("0,0,0", "mean", "attitude: held at its mean (rpy variance 0)"),
    ("0.01,0,0", "sampled", "attitude: sampled (roll, pitch, yaw drawn"),
])
def test_the_attitude_column_says_what_was_drawn(tmp_path, trajectory, capsys, rpy_cov,
                                                 reading, printed):
    # --rpy-cov 0,0,0 draws exactly the poses of --attitude mean: it must not say "sampled"
    path = tmp_path / "trajectory.parquet"
    trajectory.to_parquet(path)
    out = tmp_path / "out"
    assert main(["risk", str(HANDOVER), "--trajectory", str(path), "--samples", "50",
                 "--rpy-cov", rpy_cov, "--out", str(out)]) == 0
    assert printed in capsys.readouterr().out
    assert set(pd.read_parquet(out / "risk.parquet")["attitude"]) == {reading}


@pytest.mark.parametrize("extra", [
    ["--samples", "-5"],
    ["--samples", "0"],
    ["--cov", "nobody:0.1,0.1,0"],
    ["--cov", "0.1,0.1"],
    ["--cov", "0.1,-0.1,0"],
    ["--delta", "1.5"],
    ["--beta", "1.2"],
    ["--levels", "paper", "--cov", "0.1,0.1,0"],
])
def test_bad_input_is_a_usage_error(tmp_path, trajectory, capsys, extra):
    path = tmp_path / "trajectory.parquet"
    trajectory.to_parquet(path)
    code = main(["risk", str(HANDOVER), "--trajectory", str(path), "--out",
                 str(tmp_path / "out"), *extra])
    assert code == 2
    assert "error" in capsys.readouterr().err


def test_missing_trajectory_is_a_usage_error(tmp_path, capsys):
    assert main(["risk", str(HANDOVER), "--trajectory", str(tmp_path / "none.parquet")]) == 2
    assert "cannot read trajectory" in capsys.readouterr().err


def test_cov_on_frame_without_uncertainty(tmp_path, trajectory, capsys):
    text = HANDOVER.read_text().replace("uncertainty operator", "# uncertainty operator")
    mission_path = tmp_path / "handover.stl"
    mission_path.write_text(text)
    (tmp_path / "vehicles").symlink_to(ROOT / "specs" / "vehicles")
    path = tmp_path / "trajectory.parquet"
    trajectory.to_parquet(path)
    out = str(tmp_path / "out")
    # no uncertainty declared and no --cov: nothing to sample
    assert main(["risk", str(mission_path), "--trajectory", str(path), "--out", out]) == 2
    # --cov without a frame name needs a declared uncertainty
    assert main(["risk", str(mission_path), "--trajectory", str(path), "--out", out,
                 "--cov", "0.1,0.1,0"]) == 2
    # naming an existing frame works
    assert main(["risk", str(mission_path), "--trajectory", str(path), "--out", out,
                 "--samples", "100", "--cov", "operator:0.1,0.1,0"]) == 0
    capsys.readouterr()
