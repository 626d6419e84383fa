"""The recorded handover plan and a short gust flight of it, flown once per test session
(about 4 s) for the viewer and figure tests."""

from __future__ import annotations

from functools import cache

import numpy as np
import pandas as pd
from scipy.ndimage import gaussian_filter1d

from stlmission.mission import Mission, load_mission
from stlmission.runtime.config import load_runtime_config
from stlmission.runtime.disturbances import load_disturbances
from stlmission.runtime.simulate import Flight, record_reference, simulate
from tests.support.paths import SPECS


@cache
def handover() -> Mission:
    return load_mission(SPECS / "handover.stl")


@cache
def handover_plan() -> pd.DataFrame:
    """specs/examples/handover_trajectory.csv as a flyable plan (its yaw smoothed, the
    forces' inputs recorded), on the mission's grid: 171 samples, 0.1 s apart."""
    table = pd.read_csv(SPECS / "examples" / "handover_trajectory.csv")
    table["yaw"] = gaussian_filter1d(np.unwrap(table["yaw"]), 5, mode="nearest")
    return record_reference(handover().compiled, table)


@cache
def gust_flight() -> Flight:
    """The plan flown through specs/disturbances/gust_toward_obstacle.toml with the
    monitor only: the gust pushes the vehicle off its reference and triggers, nothing is
    re-planned (a recovery is adopted only when its solve beats the wall-clock budget
    t_c, which a loaded machine decides; this flight is the same on every machine)."""
    disturbances = load_disturbances(SPECS / "disturbances" / "gust_toward_obstacle.toml")
    return simulate(handover().compiled, handover_plan(), disturbances, 0, replan=False)


@cache
def planned_handover() -> pd.DataFrame:
    """The handover mission's own plan (the planner, a few seconds): the recorded plan is
    hand-made, and no re-plan from its prefix reaches kappa once the worker moved."""
    return handover().plan().trajectory


@cache
def worker_flight() -> Flight:
    """`planned_handover` flown while the worker steps 0.6 m aside and turns 0.35 rad at
    t = 2 s (specs/disturbances/worker_steps_aside.toml): the mission is re-planned for
    where they are, IPOPT's wall-clock limit raised so that a loaded machine adopts the
    same re-plan (about 10 s)."""
    disturbances = load_disturbances(SPECS / "disturbances" / "worker_steps_aside.toml")
    config = load_runtime_config(None, {"worker.planner_max_wall_time": "600"})
    return simulate(handover().compiled, planned_handover(), disturbances, 0, config)
