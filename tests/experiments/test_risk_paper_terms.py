"""Risk in the paper's terms (issue 15 parts 1-3): the attitude readings, the smooth
robustness as the scored one, and the paper's VaR of the robustness itself."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from stlmission.compiler.language.frontend import compile_text
from stlmission.experiments.cli.main import main
from stlmission.experiments.risk.analysis import (
    RiskLevel,
    analyse_risk,
    frame_uncertainty,
    paper_levels,
)
from stlmission.experiments.risk.attitude import attitude_levels
from stlmission.experiments.risk.measures import dkw_epsilon, value_at_risk
from stlmission.experiments.risk.paper_quantile import (
    robustness_quantile,
    robustness_quantile_bounds,
)
from tests.support.handover_plan import HANDOVER

DECLARED_RPY = "rpy mean (0.07, 0.07, 0.09) rad variance (0.09, 0.09, 0.52) rad^2"


def _mission_with_rpy(rpy: str):
    text = HANDOVER.read_text()
    assert DECLARED_RPY in text
    return compile_text(text.replace(DECLARED_RPY, rpy), str(HANDOVER))


@pytest.mark.parametrize("attitude, rpy", [
    ("mean", "rpy mean (0.07, 0.07, 0.09) rad variance (0, 0, 0) rad^2"),
    ("zero", "rpy mean (0, 0, 0) rad variance (0, 0, 0) rad^2"),
])
def test_held_attitude_equals_a_mission_declaring_it(mission, trajectory, attitude, rpy):
    declared = [RiskLevel("declared", tuple(mission.compiled.uncertainties))]
    held = analyse_risk(mission.compiled, trajectory, samples=300, seed=5,
                        levels=attitude_levels(declared, attitude))
    written = analyse_risk(_mission_with_rpy(rpy), trajectory, samples=300, seed=5)
    # identical draws (two missions' texts: their run ids and hashes differ)
    provenance = ["run_id", "mission_hash"]
    pd.testing.assert_frame_equal(held.samples.drop(columns=provenance),
                                  written.samples.drop(columns=provenance))
    risk_columns = ["beta", "var", "var_upper", "cvar", "violation_probability",
                    "paper_var_rho", "paper_var_rho_lower", "paper_var_rho_upper"]
    pd.testing.assert_frame_equal(held.table[risk_columns], written.table[risk_columns])


def test_held_attitude_keeps_the_positions_of_the_sampled_one(mission, trajectory):
    levels = list(paper_levels(frame_uncertainty(mission.ir, "operator")))[:1]
    sampled = analyse_risk(mission.compiled, trajectory, samples=200, seed=1, levels=levels)
    held = analyse_risk(mission.compiled, trajectory, samples=200, seed=1,
                        levels=attitude_levels(levels, "mean"))
    for axis in "xyz":
        np.testing.assert_array_equal(sampled.samples[f"operator_{axis}"],
                                      held.samples[f"operator_{axis}"])
    np.testing.assert_allclose(held.samples["operator_yaw"], 0.09)


def test_cli_says_which_attitude_and_robustness_ran(tmp_path, trajectory, capsys):
    path = tmp_path / "trajectory.parquet"
    trajectory.to_parquet(path)
    out = tmp_path / "out"
    assert main(["risk", str(HANDOVER), "--trajectory", str(path), "--samples", "200",
                 "--levels", "paper", "--attitude", "zero", "--robustness", "smooth",
                 "--out", str(out), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "attitude: held at zero" in printed
    assert "paper q_b" in printed
    table = pd.read_parquet(out / "risk.parquet")
    assert set(table["attitude"]) == {"zero"}
    assert set(table["semantics"]) == {"smooth"}
    assert (table["operator_rpy_variance_yaw"] == 0.0).all()
    assert (table["operator_rpy_mean_yaw"] == 0.0).all()


@pytest.mark.parametrize("extra, sentence", [
    (["--attitude", "mean", "--rpy-cov", "0,0,0"], "--attitude mean and --rpy-cov exclude"),
    (["--robustness", "smooth", "--smooth"], "give one of them"),
])
def test_conflicting_options_are_usage_errors(tmp_path, trajectory, capsys, extra, sentence):
    path = tmp_path / "trajectory.parquet"
    trajectory.to_parquet(path)
    assert main(["risk", str(HANDOVER), "--trajectory", str(path), "--samples", "20",
                 "--out", str(tmp_path / "out"), *extra]) == 2
    assert sentence in capsys.readouterr().err


# -- the paper's VaR of rho ---------------------------------------------------------------

RHO = [0.1, 0.4, 0.2, 0.3, 0.5]


def test_paper_quantile_by_hand():
    # beta K = 3.5: F_hat(0.3) = 0.6 < 0.7 <= F_hat(0.4) = 0.8
    assert robustness_quantile(RHO, 0.7) == 0.4
    # and our VaR of Z at 1 - beta: Z sorted (-0.5, -0.4, ...), k = ceil(1.5) = 2
    assert -value_at_risk(-np.array(RHO), 0.3) == 0.4
    # beta K = 3 an integer: the paper's lower quantile 0.3, ours the next order statistic
    assert robustness_quantile(RHO, 0.6) == 0.3
    assert -value_at_risk(-np.array(RHO), 0.4) == 0.4
    # DKW at delta = 0.5: eps = sqrt(ln 4 / 10) = 0.3723; levels 0.3277 -> k = 2, 1.07 > 1
    assert math.isclose(dkw_epsilon(5, 0.5), math.sqrt(math.log(4) / 10))
    assert robustness_quantile_bounds(RHO, 0.7, 0.5) == (0.2, math.inf)


@given(rho=st.lists(st.floats(-5, 5), min_size=1, max_size=60),
       beta=st.floats(0.01, 0.99))
def test_paper_quantile_is_minus_our_var_at_one_minus_beta(rho, beta):
    K = len(rho)
    assume(abs(beta * K - round(beta * K)) > 1e-6)
    values = np.array(rho)
    paper = robustness_quantile(values, beta)
    # the formula inf{a : F_hat(a) >= beta}: reaches beta, and nothing below it does
    assert np.mean(values <= paper) >= beta
    assert np.mean(values < paper) < beta
    assert paper == -value_at_risk(-values, 1.0 - beta)


@given(rho=st.lists(st.floats(-5, 5), min_size=2, max_size=60, unique=True),
       beta=st.floats(0.01, 0.99), delta=st.floats(0.01, 0.5))
def test_paper_bounds_bracket_the_quantile(rho, beta, delta):
    lower, upper = robustness_quantile_bounds(rho, beta, delta)
    assert lower <= robustness_quantile(rho, beta) <= upper


def test_risk_table_carries_the_paper_columns(mission, trajectory):
    table = analyse_risk(mission.compiled, trajectory, samples=400, seed=2).table
    assert (table["paper_var_rho_lower"] <= table["paper_var_rho"]).all()
    assert (table["paper_var_rho"] <= table["paper_var_rho_upper"]).all()
    # the paper's quantity grows with beta, ours (of Z) reads the other tail
    assert table["paper_var_rho"].is_monotonic_increasing
    assert (table["paper_var_rho"] >= table["robustness_at_least"]).all()
