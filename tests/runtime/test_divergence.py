"""A flight whose state leaves the physical envelope ends as diverged; disturbances beyond
the physical range are refused with the figure; summary.json is strict JSON."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from stlmission.compiler.vehicles.dynamics import hover_state
from stlmission.runtime.config import load_runtime_config
from stlmission.runtime.disturbances import DisturbanceError, Disturbances, Gust, Impulse, Wind
from stlmission.runtime.envelope import Envelope
from stlmission.runtime.simulate import simulate, summary_json


@pytest.fixture(scope="module")
def envelope(mission, reference):
    config = load_runtime_config()
    return Envelope.around(mission.compiled, reference[["p_x", "p_y", "p_z"]].to_numpy(),
                           mission.compiled.vehicle, config.envelope)


def test_an_upward_gust_of_nine_weights_diverges_the_flight(mission, reference):
    weight = mission.compiled.vehicle.mass * mission.compiled.vehicle.gravity
    gust = Disturbances(gusts=[Gust((0.0, 0.0, 9.0 * weight), 1.0, 5.0)], sources=["test"])
    flight = simulate(mission.compiled, reference, gust, 0, replan=False)
    summary = flight.summary
    assert summary["status"] == "diverged"
    # 9 g up from t = 1 s: 20 m/s after about 0.23 s
    assert 1.0 < summary["diverged_at"] < 1.5
    assert "speed" in summary["reason"]
    assert flight.table["t"].max() < summary["diverged_at"]
    assert np.isfinite(flight.table.drop(columns="segment").to_numpy(float)).all()


def test_an_undisturbed_flight_completes(mission, reference):
    summary = simulate(mission.compiled, reference, None, 0, replan=False).summary
    assert (summary["status"], summary["reason"]) == ("completed", "")
    assert math.isnan(summary["diverged_at"])


@pytest.mark.parametrize(("disturbance", "sentence"), [
    (Disturbances(gusts=[Gust((1e6, 0.0, 0.0), 1.0, 1.0)]),
     r"gust\[0\].force: 1e\+06 N is beyond the physical range of this flight, 220.7 N"),
    (Disturbances(impulses=[Impulse((1e9, 0.0, 0.0), 1.0)]),
     r"impulse\[0\].impulse: 1e\+09 N s is beyond .* 45 N s \(a change of speed of 20 m/s\)"),
    (Disturbances(winds=[Wind((1e5, 0.0, 0.0), 0.5)]),
     r"wind\[0\].velocity: 1e\+05 m/s is beyond .* 100 m/s"),
    (Disturbances(gusts=[Gust((math.nan, 0.0, 0.0), 1.0, 1.0)]),
     r"gust\[0\].force: expected finite numbers"),
])
def test_disturbances_beyond_the_physical_range_are_refused(mission, reference, disturbance,
                                                            sentence):
    with pytest.raises(DisturbanceError, match=sentence):
        simulate(mission.compiled, reference, disturbance, 0, replan=False)


def test_envelope_names_what_left_it(envelope, mission):
    vehicle = mission.compiled.vehicle
    x = hover_state(vehicle, np.array([0.0, 0.0, 1.0]))
    assert envelope.violation(x) is None
    bad = x.copy()
    bad[7] = math.nan
    assert envelope.violation(bad) == ("the state is no longer finite (the velocity is "
                                       "(0, nan, 0))")
    far = x.copy()
    far[0] = 1e4
    assert "position (1e+04, 0, 1) m left the envelope" in envelope.violation(far)
    flipped = x.copy()
    flipped[3] = 2.0
    assert envelope.violation(flipped) == "the tilt 115 deg exceeds the envelope's 90 deg"


def test_summary_json_is_strict_json():
    text = summary_json({"status": "completed", "diverged_at": math.nan,
                         "solve_time_max_ms": math.inf, "triggers": np.int64(2)})

    def refuse(constant: str) -> None:
        raise ValueError(f"not JSON: {constant}")

    assert json.loads(text, parse_constant=refuse) == {
        "status": "completed", "diverged_at": None, "solve_time_max_ms": None, "triggers": 2}
