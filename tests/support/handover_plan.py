"""The hand-made handover plan the risk tests score: around the operator's left to the
stop region (reached at 3.5 s), a slow drift inside it, the approach through the corridors
at ~0.3 m/s and a slow drift inside the handover box; nominal exact robustness 0.45
(limited by `beh`)."""

from __future__ import annotations

import pandas as pd

from stlmission.experiments.risk.analysis import piecewise_linear_trajectory
from tests.support.paths import ROOT

HANDOVER = ROOT / "specs" / "handover.stl"
WAYPOINTS = [(-1.8, 0.0, 1.0), (-1.5, 1.5, 1.2), (2.4, 2.0, 1.3), (1.9, 1.5, 1.2),
             (1.0, 1.0, 1.0), (0.9, 0.9, 1.0)]
TIMES = [0.0, 1.2, 3.5, 10.0, 13.5, 17.0]


def handover_trajectory() -> pd.DataFrame:
    """The plan's trajectory table, sampled every 0.1 s over the 17 s horizon."""
    return piecewise_linear_trajectory(WAYPOINTS, TIMES, 0.1, 17.0)
