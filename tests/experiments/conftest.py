"""Fixtures of the risk tests: the handover mission and the hand-made plan they score."""

import pandas as pd
import pytest

from stlmission.mission import Mission, load_mission
from tests.support.handover_plan import HANDOVER, handover_trajectory


@pytest.fixture(scope="module")
def mission() -> Mission:
    return load_mission(HANDOVER)


@pytest.fixture(scope="module")
def trajectory() -> pd.DataFrame:
    return handover_trajectory()
