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
from stlmission.runtime.config import RuntimeConfig, RuntimeConfigError, runtime_config_from_table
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
