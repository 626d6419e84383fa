"""A sweep's risk settings in the paper's terms: ``attitude``, ``adaptive`` and
``observe_at`` (issue 14 part 4, issue 15 part 1)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from stlmission.experiments.cli.main import main
from stlmission.experiments.sweep import records
from stlmission.experiments.sweep.config import (
    SweepConfigError,
    expand_cells,
    load_sweep_config,
)
from stlmission.experiments.sweep.executors import SerialExecutor
from stlmission.experiments.sweep.run import run_sweep
from tests.support.paths import ROOT

MISSION = ROOT / "specs" / "handover.stl"


def _config(tmp_path: Path, risk: str) -> Path:
    path = tmp_path / "adaptive.toml"
    path.write_text(f'[sweep]\nname = "adaptive"\nmissions = ["{MISSION}"]\noutput = "out"\n'
                    f'seeds = [0]\n\n[params]\napproach = ["left"]\n\n[risk]\n{risk}\n')
    return path


def test_risk_settings_parse(tmp_path):
    config = load_sweep_config(_config(
        tmp_path, 'samples = 4\nadaptive = true\nobserve_at = 2.5\nattitude = "mean"'))
    assert (config.risk.adaptive, config.risk.observe_at, config.risk.attitude) == (
        True, 2.5, "mean")
    default = load_sweep_config(_config(tmp_path, "samples = 4")).risk
    assert (default.adaptive, default.observe_at, default.attitude) == (False, 0.0, "sampled")


@pytest.mark.parametrize("line, key, words", [
    ("adaptive = \"yes\"", "risk.adaptive", "must be true or false"),
    ("observe_at = -1.0", "risk.observe_at", "must be a time >= 0 s"),
    ("observe_at = \"2 s\"", "risk.observe_at", "must be a time >= 0 s"),
    ("attitude = \"tilted\"", "risk.attitude", "must be one of sampled, mean, zero"),
])
def test_bad_risk_settings_name_their_line_and_key(tmp_path, line, key, words):
    path = _config(tmp_path, f"samples = 4\n{line}")
    with pytest.raises(SweepConfigError) as caught:
        load_sweep_config(path)
    error = caught.value
    assert error.span is not None and error.span.line == 12, str(error)  # the key's line
    assert key in error.message and words in error.message


@pytest.mark.slow
def test_sweep_closed_loop_equals_the_command(tmp_path, capsys):
    """K = 4 poses, one level, the real planner: the sweep's risk records (open and
    closed loop) equal `stlmission risk --adaptive` on the same plan and seed."""
    config = load_sweep_config(_config(
        tmp_path, 'samples = 4\nadaptive = true\nattitude = "mean"'))
    out = tmp_path / "out"
    run_sweep(expand_cells(config), out, SerialExecutor(), progress=False)
    swept = records.read_records(out, "risk")
    assert set(swept["loop"]) == {"open", "closed"}
    assert set(swept["attitude"]) == {"mean"}
    key = swept["plan_key"].iloc[0]
    plan = out / "plan_cache" / key
    assert main(["risk", str(MISSION), "--plan", str(plan), "--samples", "4", "--seed", "0",
                 "--adaptive", "--attitude", "mean", "--workers", "1", "--no-progress",
                 "--out", str(tmp_path / "command")]) in (0, 1)
    command = pd.read_parquet(tmp_path / "command" / "risk.parquet")
    columns = ["level", "loop", "beta", "mean", "var", "var_lower", "var_upper", "cvar",
               "violation_probability", "paper_var_rho", "attitude"]
    order = ["loop", "beta"]
    left = swept[columns].sort_values(order).reset_index(drop=True)
    right = command[columns].sort_values(order).reset_index(drop=True)
    pd.testing.assert_frame_equal(left, right)
    assert np.isfinite(left["mean"]).all()
