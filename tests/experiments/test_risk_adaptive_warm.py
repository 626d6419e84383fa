"""The warm start of a closed-loop risk analysis's re-plans: a level whose mean attitude
tilts the worker frame (the handover's: roll and pitch 0.07 rad) re-plans once for the
mean pose, so that each pose drawn with the attitude at its mean differs from the warm
plan by a translation only and takes the windowed re-plan."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from stlmission.compiler.semantics.geometry import FramePose, rotation_matrix
from stlmission.compiler.semantics.trajectory import mission_robustness
from stlmission.experiments.cli.main import main
from stlmission.experiments.risk.warm_plan import PoseReplanner, ReplanRequest
from tests.support.handover_plan import HANDOVER

MEAN_RPY = (0.07, 0.07, 0.09)  # [rad] the handover's `uncertainty operator rpy mean`


@pytest.fixture(scope="module")
def nominal(tmp_path_factory):
    folder = tmp_path_factory.mktemp("nominal") / "plan"
    assert main(["plan", str(HANDOVER), "--out", str(folder), "--no-figure"]) == 0
    return pd.read_parquet(folder / "trajectory.parquet"), \
        pd.read_parquet(folder / "plan.parquet").iloc[0]


def _replanner(nominal, mission, mean: FramePose | None) -> PoseReplanner:
    trajectory, summary = nominal
    return PoseReplanner(ReplanRequest(HANDOVER, {}, trajectory, summary, "operator", 0.0,
                                       mean=mean), mission.compiled)


def _at_mean(x: float, y: float) -> FramePose:
    return FramePose(np.array([x, y, 0.0]), rotation_matrix(*MEAN_RPY))


@pytest.mark.slow
def test_a_tilted_mean_warm_starts_from_its_plan_and_poses_take_the_window(nominal, mission):
    replanner = _replanner(nominal, mission, _at_mean(0.0, 0.0))
    # the warm plan is the re-plan for the mean pose, verified there
    assert replanner.warm.frames["operator"][3:] == pytest.approx(MEAN_RPY)
    assert replanner.warm.success and replanner.warm.robustness >= 0.2
    pose = _at_mean(0.3, -0.2)
    plan = replanner.solve(pose)
    assert plan.success and "held after" in plan.guess
    assert mission_robustness(mission.compiled, plan.trajectory,
                              frames={"operator": pose}) == pytest.approx(plan.robustness)
    assert plan.robustness >= 0.2


@pytest.mark.slow
def test_from_the_nominal_plan_a_tilted_pose_takes_the_full_replan(nominal, mission):
    """What the mean's warm plan is for: carried from the untilted nominal plan, the same
    pose tilts the frame by the mean's 0.07 rad roll and pitch, which the window refuses."""
    replanner = _replanner(nominal, mission, None)
    assert replanner.warm.robustness == pytest.approx(float(nominal[1]["robustness"]))
    plan = replanner.solve(_at_mean(0.3, -0.2))
    assert plan.success and "held after" not in plan.guess


def test_an_untilted_mean_keeps_the_nominal_plan(nominal, mission):
    """A mean that only translates the frame needs no plan of its own: the nominal one,
    carried, is as good a warm start, and nothing is solved."""
    mean = FramePose(np.array([0.2, 0.1, 0.0]), rotation_matrix(0.0, 0.0, 0.3))
    replanner = _replanner(nominal, mission, mean)
    assert replanner.warm.robustness == pytest.approx(float(nominal[1]["robustness"]))
    assert not replanner.warm.frames


@pytest.mark.slow
def test_the_analysis_records_which_replan_ran(nominal, mission):
    """`analyse_adaptive_risk` at the handover's own level with the attitude at its mean
    (as `--rpy-cov 0,0,0`): its poses are re-planned warm from the mean pose's plan, so
    each takes the window, and samples.parquet says so in `guess`."""
    from dataclasses import replace

    from stlmission.experiments.risk.adaptive import analyse_adaptive_risk
    from stlmission.experiments.risk.sampling import RiskLevel

    u = replace(mission.compiled.uncertainties[0], rpy_variance=(0.0, 0.0, 0.0))
    trajectory, summary = nominal
    result, _ = analyse_adaptive_risk(mission, trajectory, summary,
                                      [RiskLevel("p1_attitude_mean", (u,))], 3, seed=0,
                                      workers=1)
    samples = result.samples
    assert samples["success"].all()
    assert samples["guess"].str.contains("held after").all()
