"""Mutated shipped disturbance files and runtime configs: the loaders answer a project error
with a sentence naming the key, or a valid object; never another exception."""

from __future__ import annotations

import copy
import math
import tomllib
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stlmission.mission import load_mission
from stlmission.runtime.config import (
    RuntimeConfig,
    RuntimeConfigError,
    load_runtime_config,
    runtime_config_from_table,
)
from stlmission.runtime.disturbances import (
    DisturbanceError,
    Disturbances,
    disturbances_from_table,
)
from stlmission.runtime.envelope import EnvelopeConfig
from tests.support.paths import SPECS

DISTURBANCE_FILES = sorted((SPECS / "disturbances").glob("*.toml"))
RUNTIME = tomllib.loads((SPECS / "runtime.toml").read_text())
BAD_VALUES = (math.nan, math.inf, -math.inf, 1e308, -1e308, -1.0, 0.0, 10**30, "text", True,
              [1.0, 2.0], {})


def _leaves(table: Any, path: tuple = ()) -> list[tuple]:
    """Paths to every value of a parsed TOML document (into tables and arrays)."""
    if isinstance(table, dict):
        return [p for key, value in table.items() for p in [(*path, key),
                                                            *_leaves(value, (*path, key))]]
    if isinstance(table, list):
        return [p for i, value in enumerate(table) for p in [(*path, i),
                                                            *_leaves(value, (*path, i))]]
    return []


@st.composite
def mutated(draw: st.DrawFn, document: dict[str, Any]) -> dict[str, Any]:
    """``document`` with 1-3 values replaced by a bad value, dropped or renamed."""
    out = copy.deepcopy(document)
    for _ in range(draw(st.integers(1, 3))):
        paths = _leaves(out)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = out
        for key in path[:-1]:
            parent = parent[key]
        key = path[-1]
        action = draw(st.sampled_from(("replace", "drop", "rename")))
        if action == "replace" or isinstance(parent, list):
            # a copy: the shared list [1.0, 2.0] put in twice could end up inside itself
            parent[key] = copy.deepcopy(draw(st.sampled_from(BAD_VALUES)))
        elif action == "drop":
            del parent[key]
        else:
            parent[f"{key}x"] = parent.pop(key)
    return out


@pytest.fixture(scope="module")
def mission():
    return load_mission(SPECS / "handover.stl").compiled


@pytest.mark.parametrize("path", DISTURBANCE_FILES, ids=lambda p: p.name)
@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_mutated_disturbance_files_load_or_say_why(path, mission, data):
    document = tomllib.loads(path.read_text())
    table = data.draw(mutated(document))
    try:
        disturbances = disturbances_from_table(table, path.name)
        disturbances.check_against(list(mission.frames), mission.vehicle)
    except DisturbanceError as error:
        assert str(error).startswith(f"{path.name}: ") and len(str(error)) > len(path.name) + 8
        return
    assert isinstance(disturbances, Disturbances)


@settings(max_examples=150, deadline=None)
@given(table=mutated(RUNTIME))
def test_mutated_runtime_configs_load_or_say_why(table):
    try:
        config = runtime_config_from_table(table, "runtime.toml")
    except RuntimeConfigError as error:
        assert str(error).startswith("runtime.toml: ") and len(str(error)) > 20
        return
    assert isinstance(config, RuntimeConfig)
    assert isinstance(config.envelope, EnvelopeConfig)
    for section in (config.monitor, config.plant, config.controller, config.simulation,
                    config.envelope):
        assert all(math.isfinite(v) and v >= 0 for v in vars(section).values()
                   if isinstance(v, float))


def test_a_config_without_the_arm_section_takes_its_defaults():
    without = {key: value for key, value in RUNTIME.items() if key != "arm"}
    config = runtime_config_from_table(without, "old.toml")
    assert config.arm == runtime_config_from_table(RUNTIME, "runtime.toml").arm
    assert config.arm.joint_frequency == RUNTIME["arm"]["joint_frequency"]


def test_a_config_without_the_monitor_section_is_refused():
    without = {key: value for key, value in RUNTIME.items() if key != "monitor"}
    with pytest.raises(RuntimeConfigError, match=r"old.toml: monitor: missing section"):
        runtime_config_from_table(without, "old.toml")


# -- bounds a flight needs, and errors that name the `--runtime` item the user typed ------

PLAN_CSV = SPECS / "examples" / "handover_trajectory.csv"


@pytest.mark.parametrize(("override", "message"), [
    ({"simulation.tail": "1e9"}, "--runtime simulation.tail=1e9: must be at most 600 s (ten "
                                 "minutes flown after the plan's end), got 1e+09"),
    ({"plant.step": "1e-9"}, "--runtime plant.step=1e-9: must be at least 1e-05 s (100 "
                             "times finer than the default), got 1e-09"),
    ({"controller.period": "1e-5"}, "--runtime controller.period=1e-5: must be at least "
                                    "0.0001 s (a 10 kHz control loop), got 1e-05"),
    ({"plant.step": "1e-5"}, "--runtime plant.step=1e-5: 500 plant steps per control period "
                             "(controller.period 0.005 s / plant.step 1e-05 s); at most 100"),
])
def test_settings_a_flight_cannot_run_with_are_refused(override, message):
    with pytest.raises(RuntimeConfigError) as caught:
        load_runtime_config(overrides=override)
    assert str(caught.value) == message


def test_the_bounds_hold_for_a_replaced_config_and_a_file_too(tmp_path):
    with pytest.raises(RuntimeConfigError, match=r"\(replaced\): simulation\.tail: must be at "
                       r"most 600 s"):
        load_runtime_config().replace(simulation={"tail": 1e9})
    table = copy.deepcopy(RUNTIME)
    table["plant"]["step"] = 1e-9
    with pytest.raises(RuntimeConfigError, match=r"^runtime\.toml: plant\.step: must be at "
                       r"least 1e-05 s"):
        runtime_config_from_table(table, "runtime.toml")
    # just within the bounds: accepted
    config = load_runtime_config(overrides={"simulation.tail": "600", "plant.step": "5e-5"})
    assert config.simulation.tail == 600.0 and config.plant.step == 5e-5


def test_a_cross_key_error_names_the_override_not_the_packaged_file():
    with pytest.raises(RuntimeConfigError) as caught:
        load_runtime_config(overrides={"monitor.T_e": "0.1"})
    assert str(caught.value) == ("--runtime monitor.T_e=0.1: the budget replanner.t_c (0.4 s) "
                                 "must be shorter than the event period monitor.T_e (0.1 s)")
    with pytest.raises(RuntimeConfigError) as caught:
        load_runtime_config(overrides={"controller.period": "0.0001"})
    assert str(caught.value) == ("--runtime controller.period=0.0001: plant.step (0.001 s) is "
                                 "longer than controller.period (0.0001 s); it must not be")
    # both items the check reads, in the order given; a key it does not read is left out
    with pytest.raises(RuntimeConfigError) as caught:
        load_runtime_config(overrides={"worker.t_c": "1", "replanner.t_c": "0.3",
                                       "monitor.T_e": "0.2"})
    assert str(caught.value) == (
        "--runtime replanner.t_c=0.3, --runtime monitor.T_e=0.2: the budget replanner.t_c "
        "(0.3 s) must be shorter than the event period monitor.T_e (0.2 s)")


def test_a_file_error_no_override_touches_stays_the_files(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text((SPECS / "runtime.toml").read_text().replace("t_c = 0.4  ", "t_c = 0.6  ",
                                                                  1))
    with pytest.raises(RuntimeConfigError) as caught:
        load_runtime_config(path, {"controller.observer_gain": "10"})
    assert str(caught.value) == (f"{path}: replanner.t_c: the budget t_c (0.6 s) must be "
                                 "shorter than the event period T_e (0.5 s)")


@pytest.mark.parametrize(("item", "message"), [
    ("simulation.tail=1e9", "stlmission: error: --runtime simulation.tail=1e9: must be at "
                            "most 600 s"),
    ("plant.step=1e-9", "stlmission: error: --runtime plant.step=1e-9: must be at least"),
    ("monitor.T_e=0.1", "stlmission: error: --runtime monitor.T_e=0.1: the budget "
                        "replanner.t_c (0.4 s) must be shorter than the event period "
                        "monitor.T_e (0.1 s)\n"),
])
def test_the_cli_names_the_flag_in_one_line_and_exits_2(item, message, tmp_path, capsys):
    from stlmission.experiments.cli.main import main

    code = main(["simulate", str(SPECS / "handover.stl"), "--plan", str(PLAN_CSV),
                 "--runtime", item, "--out", str(tmp_path / "o"), "--no-figures"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith(message) and len(err.splitlines()) == 1
    assert "runtime.toml" not in err
