"""The lazy signal table (`signal_table.SignalTable`): a mission's robustness through it,
each signal built when first read and vectors read by component from their columns,
equals the robustness on every signal built and stacked beforehand (`mission_signals`),
bit for bit, on random batches of trajectories; and the table's components are the
trajectory's own columns, not copies."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from benchmarks.bench_robustness import random_trajectories
from stlmission.compiler.language.frontend import compile_text
from stlmission.compiler.semantics.robustness import evaluate
from stlmission.compiler.semantics.signal_table import SignalTable
from stlmission.compiler.semantics.signals import TrajectoryError
from stlmission.compiler.semantics.trajectory import mission_signals
from stlmission.mission import Mission
from tests.support.paths import SPECS

HANDOVER = SPECS / "handover.stl"
BASE = pd.read_csv(SPECS / "examples" / "handover_trajectory.csv")
# every kind of read: whole vectors in boxes (nominal and rotated frames) and a polytope,
# single components, a band of rotor speeds, derived signals (speed, course), a frame
# signal and an expression over components
SPECS_UNDER_TEST = {
    "handover": None,
    "components": (
        "spec := always[0 s, 17 s] (ws and position.z >= 0.5 m and position.x - position.y"
        " <= 4 m) and eventually[0 s, 10 s] (pro and vel and vis)\n"),
    "polytope": (
        "region wedge = polytope (1, 1, 0) <= 2 m, (-1, 0, 0) <= 3 m, (0, -1, 0) <= 3 m\n"
        "region tilted = box x [-2, 2] y [-2, 2] z [0, 2.2] m in turned\n"
        "spec := always[0 s, 8 s] (position in wedge or position in tilted) and "
        "eventually[0 s, 12 s] (rotor_speed[2] >= 50 Hz)\n"),
}


def mission_of(name: str) -> Mission:
    text = HANDOVER.read_text()
    spec = SPECS_UNDER_TEST[name]
    if spec is not None:
        extra = "frame turned at (0.5, 0, 0) m rpy (0, 0, 40) deg\n" if "turned" in spec else ""
        text = text[: text.index("spec :=")] + extra + spec + text[text.index("\ncritical"):]
    return Mission(compile_text(text, str(HANDOVER)))


MISSIONS = {name: mission_of(name) for name in SPECS_UNDER_TEST}


def perturbed(count: int, seed: int, amplitude: float) -> dict[str, np.ndarray]:
    """``count`` copies of the example flight, each column plus a random smooth offset."""
    return random_trajectories(BASE, count, seed, amplitude)


@settings(max_examples=25, deadline=None)
@given(name=st.sampled_from(sorted(SPECS_UNDER_TEST)), count=st.integers(1, 9),
       seed=st.integers(0, 2**31), amplitude=st.floats(0.0, 1.5), trace=st.booleans())
def test_only_the_signals_read_equal_every_signal_built(name, count, seed, amplitude, trace):
    mission = MISSIONS[name]
    batch = perturbed(count, seed, amplitude)
    every, _ = mission_signals(mission.compiled, batch)
    assert isinstance(every, dict)
    expected = evaluate(mission.formula, every, regions=mission.compiled.regions,
                        frames=mission.compiled.frame_poses(), trace=trace)
    lazy = mission.robustness(batch, trace=trace)
    np.testing.assert_array_equal(lazy, expected)


def test_the_checked_specs_are_not_trivially_equal():
    # the property above compares values that vary, in both signs
    for mission in MISSIONS.values():
        values = mission.robustness(perturbed(40, 1, 1.0))
        assert np.unique(values).size > 20


def test_components_are_the_trajectory_columns_themselves():
    batch = perturbed(3, 0, 0.5)
    table = SignalTable(batch, {"position", "rotor_speed", "speed"}, 6, 1e-3)
    position = table.components("position")
    assert all(np.shares_memory(c, batch[n]) for c, n in zip(position, ("p_x", "p_y", "p_z"),
                                                            strict=True))
    np.testing.assert_array_equal(table["position"], np.stack([batch[n] for n in (
        "p_x", "p_y", "p_z")]))
    first = table.prefix(5).components("rotor_speed")
    assert len(first) == 6 and first[0].shape == (3, 5)
    assert np.shares_memory(first[0], batch["rotor_speed_1"])
    # a derived signal read first on a prefix is built there, then whole when read whole
    short = table.prefix(5)["speed"]
    assert short.shape == (1, 3, 5)
    assert table["speed"].shape == (1, 3, len(BASE))
    np.testing.assert_array_equal(short, table["speed"][:, :, :5])
    np.testing.assert_array_equal(table.prefix(7)["speed"], table["speed"][:, :, :7])
    assert set(table) == {"position", "rotor_speed", "speed"} and "euler" not in table
    with pytest.raises(KeyError):
        table["euler"]


def test_a_missing_column_is_an_error_before_anything_is_read():
    batch = perturbed(2, 0, 0.5)
    del batch["v_y"]
    with pytest.raises(TrajectoryError, match="no column 'v_y'"):
        SignalTable(batch, {"position", "speed"}, 6, 1e-3)


def test_rotor_speed_from_forces_without_speed_columns():
    batch = {k: v for k, v in perturbed(2, 0, 0.5).items() if not k.startswith("rotor_speed")}
    table = SignalTable(batch, {"rotor_speed"}, 6, 2e-3)
    expected = np.sqrt(np.maximum(np.stack([batch[f"xi_{i}"] for i in range(1, 7)]), 0) / 2e-3)
    np.testing.assert_array_equal(np.stack(table.components("rotor_speed")), expected)
    with pytest.raises(TrajectoryError, match="rotor_speed needs rotor_speed_i columns"):
        SignalTable(batch, {"rotor_speed"}, 6, None)
