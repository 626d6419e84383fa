"""Risk with the loop closed (`stlmission risk --adaptive`, issue 14 part 4): re-plans per
sampled pose scored exactly against it, open and closed rows with the same measures on
the same samples, violations classified by cause, results independent of the workers."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from stlmission.compiler.planning.options import PlannerOptions
from stlmission.compiler.semantics.geometry import FramePose, rotation_matrices, rotation_matrix
from stlmission.compiler.semantics.trajectory import mission_robustness
from stlmission.experiments.cli.main import main
from stlmission.experiments.risk.adaptive import analyse_adaptive_risk, cause_split
from stlmission.experiments.risk.analysis import analyse_risk
from stlmission.experiments.risk.causes import diagnose
from stlmission.experiments.risk.measures import value_at_risk
from stlmission.experiments.risk.sampling import RiskLevel
from stlmission.experiments.risk.warm_plan import observation_steps
from tests.support.handover_plan import HANDOVER


def _pose(x: float, y: float, yaw: float = 0.0) -> FramePose:
    return FramePose(np.array([x, y, 0.0]), rotation_matrix(0.0, 0.0, yaw))


def test_start_inside_behind_is_start_violates(mission, trajectory):
    """The worker 0.4 m in front of the start: the start (-1.8, 0, 1.0) m is at operator
    x = -0.4 m, inside `behind` (x in [-1.1, 0.3]); `always beh` fails at k = 0 whatever
    follows."""
    diagnosis = diagnose(mission.compiled, -0.3, {"operator": _pose(-1.4, 0.0)},
                         trajectory.iloc[:1], PlannerOptions())
    assert diagnosis.cause == "start_violates" and diagnosis.prefix_bound <= 0.0
    assert math.isnan(diagnosis.milp_margin)


def test_nominal_pose_does_not_decide_and_a_satisfied_pose_has_no_cause(mission, trajectory):
    nominal = {"operator": _pose(0.0, 0.0)}
    satisfied = diagnose(mission.compiled, 0.4, nominal, trajectory.iloc[:1],
                         PlannerOptions())
    assert satisfied.cause == "" and satisfied.prefix_bound > 0.0


def test_cause_split_is_a_fraction_of_all_poses():
    split = cause_split(["", "start_violates", "", "fell_short", "start_violates"])
    assert split == {"cause_start_violates": 0.4, "cause_proven_unsatisfiable": 0.0,
                     "cause_fell_short": 0.2}


@pytest.mark.parametrize(("observe_at", "steps"), [(0.0, 0), (0.05, 1), (0.1, 1), (5.0, 50),
                                                   (5.03, 51)])
def test_observation_steps(observe_at, steps):
    assert observation_steps(observe_at, 0.1) == steps


@pytest.mark.parametrize("extra", [
    ["--observe-at", "2"],
    ["--workers", "2"],
    ["--keep-verified"],
    ["--adaptive", "--observe-at", "17"],
    ["--adaptive", "--observe-at", "-1"],
    ["--adaptive", "--observe-at", "nan"],
    ["--adaptive", "--workers", "0"],
    ["--adaptive", "--rpy-cov", "0,-1,0"],
])
def test_bad_adaptive_flags_are_refused(tmp_path, mission, trajectory, capsys, extra):
    folder = tmp_path / "plan"
    folder.mkdir()
    trajectory.to_parquet(folder / "trajectory.parquet")
    summary = {"plan_id": "p", "mission_hash": mission.content_hash, "kappa": 0.2,
               "energy_weight": 0.5, **{f"param_{k}": str(v) for k, v in mission.params.items()}}
    pd.DataFrame([summary]).to_parquet(folder / "plan.parquet")
    assert main(["risk", str(HANDOVER), "--plan", str(folder), "--samples", "2",
                 *extra]) == 2
    assert capsys.readouterr().err.startswith("stlmission: error: ")


def test_adaptive_needs_a_plan_folder(tmp_path, trajectory, capsys):
    path = tmp_path / "trajectory.parquet"
    trajectory.to_parquet(path)
    assert main(["risk", str(HANDOVER), "--trajectory", str(path), "--adaptive",
                 "--samples", "2", "--out", str(tmp_path / "out")]) == 2
    assert "--plan DIR" in capsys.readouterr().err


# -- end to end (re-plans: slow) ------------------------------------------------------------

@pytest.fixture(scope="module")
def nominal(tmp_path_factory):
    """A plan folder made by `stlmission plan`."""
    folder = tmp_path_factory.mktemp("nominal") / "plan"
    assert main(["plan", str(HANDOVER), "--out", str(folder), "--no-figure"]) == 0
    return folder


def _level(mission) -> RiskLevel:
    from dataclasses import replace

    u = mission.compiled.uncertainties[0]
    return RiskLevel("p1_attitude_mean", (replace(u, rpy_variance=(0.0, 0.0, 0.0)),))


@pytest.mark.slow
def test_closed_loop_end_to_end(nominal, mission):
    """K = 4 poses: each closed-loop robustness is the exact robustness of its saved
    re-plan against its pose; the open-loop rows are `analyse_risk`'s on the same poses;
    the closed-loop rows carry the same measures of the closed-loop values; 1 and 2
    workers give the same samples."""
    trajectory = pd.read_parquet(nominal / "trajectory.parquet")
    summary = pd.read_parquet(nominal / "plan.parquet").iloc[0]
    level = _level(mission)
    kwargs = {"levels": [level], "samples": 4, "seed": 7, "plan_id": "nominal"}
    one, replans = analyse_adaptive_risk(mission, trajectory, summary, workers=1, **kwargs)
    two, _ = analyse_adaptive_risk(mission, trajectory, summary, workers=2, **kwargs)
    # every value but the solve and CPU times, which are measurements
    measured = ["replan_time", "replan_cpu_time"]
    pd.testing.assert_frame_equal(one.samples.drop(columns=measured),
                                  two.samples.drop(columns=measured))
    pd.testing.assert_frame_equal(one.table, two.table)

    samples = one.samples
    for _, row in samples.iterrows():
        pose = FramePose(np.array([row[f"operator_{a}"] for a in "xyz"]), rotation_matrices(
            np.array([[row[f"operator_{a}"] for a in ("roll", "pitch", "yaw")]]))[0])
        replanned = replans[replans["sample"] == row["sample"]]
        assert len(replanned) == mission.compiled.steps + 1
        assert mission_robustness(mission.compiled, replanned,
                                  frames={"operator": pose}) == pytest.approx(
            row["closed_robustness"], abs=1e-9)
        assert (row["cause"] == "") == (row["closed_robustness"] > 0)

    open_rows = one.table[one.table["loop"] == "open"].reset_index(drop=True)
    reference = analyse_risk(mission.compiled, trajectory, samples=4, seed=7, levels=[level],
                             plan_id="nominal").table
    for column in ("var", "var_lower", "var_upper", "cvar", "violation_probability",
                   "violation_lower", "violation_upper", "success_lower_bound"):
        assert open_rows[column].tolist() == pytest.approx(reference[column].tolist())
    closed_rows = one.table[one.table["loop"] == "closed"]
    closed = samples["closed_robustness"].to_numpy()
    for _, row in closed_rows.iterrows():
        assert row["var"] == value_at_risk(-closed, row["beta"])
        assert row["violation_probability"] == np.mean(closed <= 0)
        assert row["observe_at"] == 0.0


@pytest.mark.slow
def test_cli_adaptive_writes_both_loops(nominal, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["risk", str(HANDOVER), "--plan", str(nominal), "--adaptive", "--samples",
                 "2", "--rpy-cov", "0,0,0", "--workers", "1", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "closed VaR" in printed and "start_violates" in printed
    table = pd.read_parquet(out / "risk.parquet")
    assert set(table["loop"]) == {"open", "closed"}
    samples = pd.read_parquet(out / "samples.parquet")
    assert {"robustness", "closed_robustness", "success", "cause", "message"} <= set(
        samples.columns)
    assert len(pd.read_parquet(out / "replans.parquet")) == 2 * 171


@pytest.mark.slow
def test_replan_for_a_pose_with_the_start_behind_the_worker(nominal, mission):
    """The worker 0.4 m in front of the start: no re-plan can satisfy the mission; the
    best one is kept, scored exactly (<= 0) and classified start_violates."""
    from stlmission.experiments.risk.replans import replan_poses
    from stlmission.experiments.risk.warm_plan import ReplanRequest

    trajectory = pd.read_parquet(nominal / "trajectory.parquet")
    summary = pd.read_parquet(nominal / "plan.parquet").iloc[0]
    request = ReplanRequest(HANDOVER, {}, trajectory, summary, "operator", 0.0)
    pose = _pose(-1.4, 0.0)
    batch = FramePose(pose.position[None], pose.rotation[None])
    (replan,) = replan_poses(request, batch, workers=1, mission=mission.compiled)
    assert replan.robustness <= 0.0 and not replan.success
    assert replan.diagnosis.cause == "start_violates"
    assert mission_robustness(mission.compiled, replan.trajectory,
                              frames={"operator": pose}) == pytest.approx(replan.robustness)
    assert "not reached" in replan.message


@pytest.mark.slow
def test_keep_verified_keeps_the_plan_where_it_reaches_kappa(nominal, mission):
    """Seed 7, K = 4: the plan reaches kappa in one pose only. That pose keeps the plan
    (its closed-loop robustness is its open-loop one, nothing solved, its saved trajectory
    is the plan's); the other poses are re-planned and scored like any other."""
    from stlmission.experiments.risk.replans import KEPT_MESSAGE

    trajectory = pd.read_parquet(nominal / "trajectory.parquet")
    summary = pd.read_parquet(nominal / "plan.parquet").iloc[0]
    result, replans = analyse_adaptive_risk(mission, trajectory, summary, [_level(mission)],
                                            4, seed=7, workers=1, keep_verified=True)
    samples = result.samples
    kept = (samples["robustness"] >= summary["kappa"]).to_numpy()
    assert kept.sum() == 1  # the case this test is about: one kept, three re-planned
    (row,) = [row for _, row in samples[kept].iterrows()]
    assert row["closed_robustness"] == row["robustness"]
    assert row["success"] and row["cause"] == "" and row["replan_time"] == 0.0
    assert row["message"] == KEPT_MESSAGE
    saved = replans[replans["sample"] == row["sample"]].drop(columns=["level", "sample"])
    pd.testing.assert_frame_equal(saved.reset_index(drop=True), trajectory)
    assert (samples.loc[~kept, "message"] != KEPT_MESSAGE).all()
    assert (samples.loc[~kept, "replan_time"] > 0.0).all()
    assert set(result.table["keep_verified"]) == {True}


def test_a_kept_plan_is_verified_or_hopeless(trajectory):
    """--keep-verified keeps the plan where it reaches kappa (no cause) or where no
    continuation can satisfy the mission (start_violates); any other pose is re-planned."""
    from stlmission.experiments.risk.replans import KEPT_MESSAGE, kept_plan

    verified = kept_plan(3, 0.25, 0.6, 0.2, trajectory)
    assert (verified.success, verified.diagnosis.cause, verified.message) == (
        True, "", KEPT_MESSAGE)
    assert verified.robustness == 0.25 and verified.solve_time == 0.0
    hopeless = kept_plan(4, -0.3, -0.1, 0.2, trajectory)
    assert (hopeless.success, hopeless.diagnosis.cause) == (False, "start_violates")
    assert hopeless.robustness == -0.3 and hopeless.diagnosis.prefix_bound == -0.1
    with pytest.raises(ValueError, match="sample 5: a plan below kappa"):
        kept_plan(5, 0.1, 0.4, 0.2, trajectory)
    # at kappa 0 the tolerance must not turn a violation (-5e-7) into a verified plan
    assert kept_plan(6, 1e-3, 0.3, 0.0, trajectory).success
    with pytest.raises(ValueError, match="sample 7: a plan below kappa"):
        kept_plan(7, -5e-7, 0.3, 0.0, trajectory)
    assert (kept_plan(8, 0.0, 0.0, 0.0, trajectory).diagnosis.cause == "start_violates")
