"""Disturbances that can never act on the flight are refused, not flown as if they did: one
that starts at or after the flight's end (the plan's last sample plus the tail), one over
before it starts, a gust or wind shorter than a control period, a file of empty arrays.
A random family's draw that cannot act is a warning: a sweep flies it without it."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest

from stlmission.experiments.cli.main import main
from stlmission.mission import load_mission
from stlmission.runtime.config import load_runtime_config
from stlmission.runtime.disturbance_families import random_gusts
from stlmission.runtime.disturbances import (
    DisturbanceError,
    Disturbances,
    DisturbanceWarning,
    Gust,
    Impulse,
    RotorLoss,
    WorkerMove,
    disturbances_from_table,
)
from stlmission.runtime.simulate import simulate
from tests.support.paths import SPECS

PLAN_CSV = SPECS / "examples" / "handover_trajectory.csv"  # 0..17 s, the mission's grid
ENDS = "the flight ends at 18 s (the plan's last sample 17 s + [simulation] tail 1 s)"


@pytest.fixture(scope="module")
def mission():
    return load_mission(SPECS / "handover.stl").compiled


@pytest.fixture(scope="module")
def config():
    return load_runtime_config()


def _plan(start: float = 0.0, end: float = 17.0) -> pd.DataFrame:
    return pd.DataFrame({"t": np.round(np.arange(start, end + 0.05, 0.1), 9)})


def _check(table: dict, mission, config, plan: pd.DataFrame | None = None) -> None:
    disturbances = disturbances_from_table(table, "d.toml")
    disturbances.check_against(list(mission.frames), mission.vehicle,
                               _plan() if plan is None else plan, config)


GUST = {"force": [10.0, 0.0, 0.0], "duration": 1.0}


@pytest.mark.parametrize(("table", "message"), [
    ({"gust": [{**GUST, "start": 50.0}]},
     f"d.toml: gust[0].start: the gust starts at 50 s, but {ENDS}: it never acts"),
    ({"gust": [{**GUST, "start": 18.0}]},  # at the end itself: nothing is flown after it
     f"d.toml: gust[0].start: the gust starts at 18 s, but {ENDS}: it never acts"),
    ({"impulse": [{"impulse": [1.0, 0.0, 0.0], "time": 1e300}]},
     f"d.toml: impulse[0].time: the impulse comes at 1e+300 s, but {ENDS}: it never acts"),
    ({"rotor_loss": [{"rotor": 2, "efficiency": 0.5, "start": 19.0}]},
     f"d.toml: rotor_loss[0].start: the rotor loss starts at 19 s, but {ENDS}: it never acts"),
    ({"worker": [{"start": 30.0, "offset": [0.5, 0.0, 0.0]}]},
     f"d.toml: worker[0].start: the worker starts at 30 s, but {ENDS}: it never acts"),
    ({"wind": [{"velocity": [1.0, 0.0, 0.0], "drag": 0.5, "start": 20.0}]},
     f"d.toml: wind[0].start: the wind starts at 20 s, but {ENDS}: it never acts"),
    ({"gust": [{**GUST, "start": 1.0, "duration": 1e-300}]},
     "d.toml: gust[0].duration: the gust lasts 1e-300 s, less than one control period "
     "(0.005 s, at which the flight reads disturbances): it would be missed or stretched "
     "to a whole period; a short push is an [[impulse]]"),
    ({"gust": [{**GUST, "start": 1.0, "duration": 0.004}]},
     "d.toml: gust[0].duration: the gust lasts 0.004 s, less than one control period"),
    ({"gust": [{**GUST, "start": 2.0}, {**GUST, "start": 40.0}]},  # the second one
     "d.toml: gust[1].start: the gust starts at 40 s"),
])
def test_a_disturbance_that_never_acts_is_refused(table, message, mission, config):
    with pytest.raises(DisturbanceError) as caught:
        _check(table, mission, config)
    assert str(caught.value).startswith(message)


def test_a_disturbance_over_before_the_plan_starts_is_refused(mission, config):
    with pytest.raises(DisturbanceError, match=r"^d\.toml: gust\[0\]\.start: the gust is "
                       r"over at 3 s, before the flight starts at 5 s: it never acts$"):
        _check({"gust": [{**GUST, "start": 1.0, "duration": 2.0}]}, mission, config,
               _plan(5.0, 22.0))
    with pytest.raises(DisturbanceError, match=r"impulse\[0\]\.time: the impulse is over at "
                       r"4\.9 s, before the flight starts at 5 s"):
        _check({"impulse": [{"impulse": [1.0, 0.0, 0.0], "time": 4.9}]}, mission, config,
               _plan(5.0, 22.0))


def test_disturbances_within_the_flight_are_accepted(mission, config):
    _check({"gust": [{**GUST, "start": 17.9, "duration": 0.005}],
            "impulse": [{"impulse": [1.0, 0.0, 0.0], "time": 0.0}],
            "rotor_loss": [{"rotor": 1, "efficiency": 0.5, "start": 0.0}],
            "worker": [{"start": 17.5, "offset": [0.5, 0.0, 0.0]}]}, mission, config)
    # the tail counts: a gust at 20 s acts when the flight holds the plan 5 s past its end
    longer = config.replace(simulation={"tail": 5.0})
    _check({"gust": [{**GUST, "start": 20.0}]}, mission, longer)
    # without the plan and the config only the values are checked (as before)
    disturbances_from_table({"gust": [{**GUST, "start": 50.0}]}, "d.toml").check_against(
        list(mission.frames), mission.vehicle)


@pytest.mark.parametrize("table", [{"gust": []}, {"gust": [], "impulse": []}, {}])
def test_a_file_of_empty_arrays_describes_no_disturbance(table):
    with pytest.raises(DisturbanceError, match=r"^d\.toml: the file describes no "
                       r"disturbance; add e\.g\. a \[\[gust\]\] table$"):
        disturbances_from_table(table, "d.toml")


def test_an_empty_array_beside_a_disturbance_is_harmless():
    disturbances = disturbances_from_table({"gust": [], "impulse": [
        {"impulse": [1.0, 0.0, 0.0], "time": 1.0}]}, "d.toml")
    assert disturbances.impulses and not disturbances.gusts


def test_a_random_draw_that_never_acts_is_a_warning_and_is_flown(mission, config):
    late = {**config.random["gusts"], "start_min": 40.0, "start_max": 50.0}
    draw = random_gusts(3, 2, late)
    with pytest.warns(DisturbanceWarning, match=r"^random_gusts\(seed=3, count=2\): "
                      r"gust\[0\]\.start: the gust starts at 4\d\.\d+ s, but the flight ends "
                      r"at 18 s .*: it never acts; this draw is flown without it$"):
        draw.check_against(list(mission.frames), mission.vehicle, _plan(), config)
    # a draw within the flight is silent
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        random_gusts(3, 2, config.random["gusts"]).check_against(
            list(mission.frames), mission.vehicle, _plan(), config)


def test_a_file_beside_a_random_draw_is_still_refused(mission, config):
    late = {**config.random["gusts"], "start_min": 40.0, "start_max": 50.0}
    drawn = random_gusts(0, 1, late)
    filed = disturbances_from_table({"gust": [{**GUST, "start": 30.0}]}, "d.toml")
    # the draw's own late gust warns first, then the file's is refused
    with (pytest.warns(DisturbanceWarning),
          pytest.raises(DisturbanceError, match=r"gust\[1\]\.start: the gust starts at 30 s")):
        (drawn + filed).check_against(list(mission.frames), mission.vehicle, _plan(), config)
    # entries built in Python are checked as a file's
    built = Disturbances(impulses=[Impulse((1.0, 0.0, 0.0), 25.0)],
                         rotor_losses=[RotorLoss(1, 0.5, 1.0)], gusts=[Gust((1.0, 0, 0), 1, 1)],
                         workers=[WorkerMove("operator", 1.0, (0.1, 0.0, 0.0))],
                         sources=["test"])
    with pytest.raises(DisturbanceError, match=r"^test: impulse\[0\]\.time: the impulse comes "
                       r"at 25 s"):
        built.check_against(list(mission.frames), mission.vehicle, _plan(), config)


def test_simulate_refuses_a_late_disturbance_before_flying(mission, config):
    late = Disturbances(gusts=[Gust((10.0, 0.0, 0.0), 50.0, 1.0)], sources=["late.toml"])
    with pytest.raises(DisturbanceError, match=r"^late\.toml: gust\[0\]\.start: the gust "
                       r"starts at 50 s, but the flight ends at 18 s"):
        simulate(mission, pd.read_csv(PLAN_CSV), late, 0, config)


@pytest.mark.parametrize(("text", "sentence"), [
    ("[[gust]]\nforce = [10.0, 0.0, 0.0]\nstart = 50.0\nduration = 1.0\n",
     f"gust[0].start: the gust starts at 50 s, but {ENDS}: it never acts"),
    ("[[impulse]]\nimpulse = [1.0, 0, 0]\ntime = 1e300\n",
     f"impulse[0].time: the impulse comes at 1e+300 s, but {ENDS}: it never acts"),
    ("[[gust]]\nforce = [10.0, 0.0, 0.0]\nstart = 1.0\nduration = 1e-300\n",
     "gust[0].duration: the gust lasts 1e-300 s, less than one control period"),
    ("gust = []\n", "the file describes no disturbance; add e.g. a [[gust]] table"),
])
def test_the_cli_refuses_it_with_one_line_and_exit_2(text, sentence, tmp_path, capsys):
    path = tmp_path / "d.toml"
    path.write_text(text)
    code = main(["simulate", str(SPECS / "handover.stl"), "--plan", str(PLAN_CSV),
                 "--disturbance", str(path), "--out", str(tmp_path / "o"), "--no-figures"])
    captured = capsys.readouterr()
    assert code == 2
    assert captured.err.startswith(f"stlmission: error: {path}: {sentence}")
    assert len(captured.err.splitlines()) == 1 and "flew" not in captured.out
    assert not (tmp_path / "o").exists()
