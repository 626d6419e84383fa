"""specs/disturbances/paper_trigger_gust.toml: a gust the paper's own trigger sees (the
measured rho_hat_crit below kappa_crit with lookahead = 0), where the shipped
gust_toward_obstacle.toml triggers only the predicted margin."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from stlmission.compiler.vehicles.dynamics import hover_state
from stlmission.runtime.config import load_runtime_config
from stlmission.runtime.disturbances import Gust, load_disturbances
from stlmission.runtime.reference import trajectory_table
from stlmission.runtime.simulate import simulate
from tests.support.paths import ROOT

SPECS = ROOT / "specs"
PAPER_GUST = SPECS / "disturbances" / "paper_trigger_gust.toml"
START = np.array([-1.8, 0.0, 1.0])  # [m] the handover's start, behind the worker


@pytest.fixture(scope="module")
def waiting(mission) -> pd.DataFrame:
    """A short stand-in for the plan's first seconds: hovering at the start for 2 s (the
    plan itself moves only 0.1 m in its first 0.5 s), 0.7 m from the region behind the
    worker."""
    vehicle = mission.compiled.vehicle
    times = np.arange(0.0, 2.0 + 1e-9, mission.compiled.step)
    states = np.tile(hover_state(vehicle, START, 0.0), (times.size, 1))
    return trajectory_table(times, states, np.zeros((times.size, vehicle.n_rotors)),
                            vehicle.c_f)


def first_trigger(mission, plan: pd.DataFrame, disturbance_file, lookahead: float | None):
    """The first trigger of a monitored flight (no recovery solved: the trigger does not
    depend on solve times), or None."""
    config = load_runtime_config()
    if lookahead is not None:
        config = config.replace(monitor={"lookahead": lookahead})
    flight = simulate(mission.compiled, plan, load_disturbances(disturbance_file), 0, config,
                      replan=False)
    return flight.events[0] if flight.events else None, config


def test_the_file_is_one_32_newton_gust_toward_the_worker_s_back():
    gusts = load_disturbances(PAPER_GUST).gusts
    assert gusts == [Gust((32.0, 0.0, 0.0), 0.3, 3.0)]


def test_the_paper_s_trigger_fires_on_the_measured_margin(mission, waiting):
    event, config = first_trigger(mission, waiting, PAPER_GUST, lookahead=0.0)
    assert event is not None
    assert event.reason == "robustness"
    assert event.time == pytest.approx(1.0)  # the second check: the push peaks ~0.6 s in
    assert event.rho_hat_before < config.monitor.kappa_crit
    assert event.deviation < config.monitor.zeta  # the margin fires, not the deviation


def test_ours_fires_a_check_earlier_on_the_predicted_margin(mission, waiting):
    event, config = first_trigger(mission, waiting, PAPER_GUST, lookahead=None)
    assert config.monitor.lookahead > 0.0
    assert event.reason == "predicted"
    assert event.time == pytest.approx(0.5)
    assert event.rho_hat_before >= config.monitor.kappa_crit


def test_the_weaker_shipped_gust_is_invisible_to_the_paper_s_trigger(mission, waiting):
    event, _ = first_trigger(mission, waiting, SPECS / "disturbances" /
                             "gust_toward_obstacle.toml", lookahead=0.0)
    assert event is None
