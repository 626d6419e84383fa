"""A flight's summary numbers: read from every control period (not flight.parquet's
record_step), over the whole plan (with no tail too), and per recovery only while it was
followed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stlmission.runtime.config import load_runtime_config
from stlmission.runtime.disturbances import Disturbances, Gust
from stlmission.runtime.simulate import simulate

# a 35 N push toward the obstacle from 0.3 s for 4 s: two triggers, the second 0.5 s
# after the first, and the flight dips below the critical margin once
PUSH = Disturbances(gusts=[Gust((35.0, 0.0, 0.0), 0.3, 4.0)])
FLOWN = ("collisions", "min_rho_hat", "tracking_error_max", "tracking_error_median",
         "mission_robustness", "triggers")


@pytest.fixture(scope="module")
def cpu_config():
    # solves judged on CPU time: whether they fit t_c must not depend on the machine's load
    return load_runtime_config(overrides={"replanner.budget_clock": '"cpu"'})


@pytest.fixture(scope="module")
def monitored(mission, reference, cpu_config):
    """The push flown with monitoring only (no solve whose time could change the flight),
    with every period recorded and with a row every 0.7 s."""
    period = cpu_config.controller.period
    return {step: simulate(mission.compiled, reference, PUSH, 0,
                           cpu_config.replace(simulation={"record_step": step}), replan=False)
            for step in (period, 0.7)}


@pytest.fixture(scope="module")
def recovered(mission, reference, cpu_config):
    """The push flown with recoveries, every period recorded."""
    period = cpu_config.controller.period
    return simulate(mission.compiled, reference, PUSH, 0,
                    cpu_config.replace(simulation={"record_step": period}))


def test_the_summary_does_not_depend_on_the_record_step(monitored, cpu_config):
    fine, coarse = monitored[cpu_config.controller.period], monitored[0.7]
    assert fine.summary["collisions"] == 1
    # the coarse table's rows, 0.7 s apart, miss the deepest point of the dip
    assert coarse.table["rho_hat"].min() > fine.summary["min_rho_hat"] + 0.1
    assert np.diff(coarse.table["t"]).max() == pytest.approx(0.7)
    for key in FLOWN:
        assert coarse.summary[key] == pytest.approx(fine.summary[key], abs=1e-12,
                                                    nan_ok=True), key


def test_the_fine_table_holds_the_summary_minimum(monitored, cpu_config):
    fine = monitored[cpu_config.controller.period]
    assert fine.table["rho_hat"].min() == fine.summary["min_rho_hat"]
    assert fine.table["deviation"].max() == fine.summary["tracking_error_max"]


def test_a_superseded_recovery_has_no_reconnection(recovered):
    """The second trigger's recovery (or, when its solve overran t_c on a loaded machine,
    its fallback) starts before the first recovery reconnects: the first never reconnects,
    so its reconnection error and its margin after the ramp (0.6 s, longer than the 0.5 s
    it was followed) are not measured (the summary's medians read the events')."""
    flight = recovered
    first, second = flight.events[:2]
    assert first.success and not first.fallback
    assert first.t_start < second.t_start < first.t_reconnect
    assert first.t_superseded == second.t_start
    assert math.isnan(first.reconnection_error)
    assert math.isnan(first.rho_hat_flown_recovery)
    assert math.isnan(second.t_superseded)
    assert flight.events_table()["t_superseded"].notna().tolist()[:2] == [True, False]


def test_a_flight_without_a_tail_ends_at_the_plans_end(mission, reference, cpu_config):
    """With no tail the flight still reaches the plan's last sample (the period starting
    there is flown), so the mission is scored, as it is with the tail."""
    end = float(reference["t"].iloc[-1])
    flights = [simulate(mission.compiled, reference, PUSH, 0,
                        cpu_config.replace(simulation={"tail": tail}), replan=False)
               for tail in (0.0, 1.0)]
    assert flights[0].summary["status"] == "completed"
    assert flights[0].table["t"].iloc[-1] == pytest.approx(end, abs=1e-9)
    assert flights[1].table["t"].iloc[-1] == pytest.approx(end + 1.0, abs=1e-9)
    assert math.isfinite(flights[0].summary["mission_robustness"])
    assert flights[0].summary["mission_robustness"] == flights[1].summary["mission_robustness"]
