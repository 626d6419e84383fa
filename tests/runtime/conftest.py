"""The runtime tests' shared fixtures: the handover mission, the default runtime config,
a flyable stand-in for a plan and the mission's own plan."""

import numpy as np
import pandas as pd
import pytest
from scipy.ndimage import gaussian_filter1d

from stlmission.mission import load_mission
from stlmission.runtime.config import load_runtime_config
from stlmission.runtime.simulate import record_reference
from tests.support.paths import SPECS


@pytest.fixture(scope="module")
def mission():
    return load_mission(SPECS / "handover.stl")


@pytest.fixture(scope="module")
def config():
    return load_runtime_config()


@pytest.fixture(scope="module")
def reference(mission, config):
    """A dynamically consistent stand-in for a plan: the example path (yaw smoothed)
    flown by the controller on the plant and recorded."""
    table = pd.read_csv(SPECS / "examples" / "handover_trajectory.csv")
    table["yaw"] = gaussian_filter1d(np.unwrap(table["yaw"]), 5, mode="nearest")
    return record_reference(mission.compiled, table, config)


@pytest.fixture(scope="module")
def planned(mission):
    """The mission's plan (robustness 0.6), as a trajectory table."""
    plan = mission.plan()
    assert plan.success
    return plan.trajectory
