"""Signals of a frame of the vehicle (``tool.position``, ``tool.velocity``) in every
backend: hand-computed values, the NumPy and CasADi walks against each other and against
Pinocchio, the zero offset against the CoM, the margins, the MILP and the monitor."""

from __future__ import annotations

import math
from pathlib import Path

import casadi
import numpy as np
import pandas as pd
import pinocchio
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlmission.compiler import ir
from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.language.frontend import compile_text
from stlmission.compiler.planning.multirotor_trajectory import trajectory_table
from stlmission.compiler.semantics.casadi_margins import expr_value, state_signals
from stlmission.compiler.semantics.robustness import SmoothSemantics
from stlmission.compiler.semantics.smooth_casadi import SmoothRobustness, hold
from stlmission.compiler.semantics.trajectory import (
    mission_margins,
    mission_robustness,
    mission_signals,
)
from stlmission.compiler.vehicles.dynamics import quaternion_from_euler
from stlmission.compiler.vehicles.rigid_body import build_model
from stlmission.runtime.monitor import CriticalSet
from tests.support.paths import SPECS, VEHICLES

TILTED = VEHICLES / "tilted_hexarotor.toml"
STATE_COLUMNS = ("p_x", "p_y", "p_z", "roll", "pitch", "yaw", "v_x", "v_y", "v_z",
                 "omega_x", "omega_y", "omega_z")


def _mission(tmp_path: Path, offset: tuple[float, float, float], body: str) -> CompiledMission:
    """A mission on the tilted hexarotor with a `tool` frame at ``offset`` [m]."""
    vehicle = tmp_path / "tooled.toml"
    vehicle.write_text(TILTED.read_text() + "\n[[frame]]\nname = \"tool\"\n"
                       f"offset = [{offset[0]!r}, {offset[1]!r}, {offset[2]!r}]\n")
    text = ('mission m\nvehicle "tooled.toml"\nhorizon 1 s\nstep 0.5 s\n'
            'frame operator at (0, 0, 0) m\n'
            'region goal = box x [0, 2] y [0, 3] z [0, 2] m\n'
            'region near = box x [-1, 1] y [-1, 1] z [0, 2] m in operator\n' + body)
    return compile_text(text, str(tmp_path / "m.stl"))


def _table(**columns: float) -> dict[str, np.ndarray]:
    """A constant three-sample trajectory of the state columns (0 unless given)."""
    return {name: np.full(3, float(columns.get(name, 0.0))) for name in STATE_COLUMNS}


def test_a_quarter_turn_of_yaw_moves_the_tool_to_the_vehicles_left(tmp_path):
    # offset (0.5, 0, 0) ahead; yawed 90 deg, ahead is world +y: tool at (x, y + 0.5, z)
    mission = _mission(tmp_path, (0.5, 0.0, 0.0), "spec := tool.position.y >= 2.4 m\n")
    table = _table(p_x=1.0, p_y=2.0, p_z=1.0, yaw=math.pi / 2)
    assert mission_robustness(mission, table) == pytest.approx(0.1, abs=1e-12)
    lateral = _mission(tmp_path, (0.5, 0.0, 0.0), "spec := tool.position.x <= 1 m\n")
    assert mission_robustness(lateral, table) == pytest.approx(0.0, abs=1e-12)


def test_the_tool_moves_with_the_body_rotation(tmp_path):
    # yaw rate 1 rad/s at yaw 0, offset 0.5 m ahead: the tip moves 0.5 m/s to the left
    mission = _mission(tmp_path, (0.5, 0.0, 0.0),
                       "spec := tool.velocity.y >= 0.2 m/s and tool.velocity.x >= 0.1 m/s\n")
    table = _table(v_x=0.3, omega_z=1.0)
    assert mission_robustness(mission, table) == pytest.approx(0.2, abs=1e-12)


def test_a_region_predicate_reads_the_tools_point(tmp_path):
    # the CoM at x = -0.3 is outside goal (x >= 0); the tool 0.5 m ahead is 0.2 m inside
    mission = _mission(tmp_path, (0.5, 0.0, 0.0),
                       "spec := tool.position in goal and position outside goal\n")
    table = _table(p_x=-0.3, p_y=1.5, p_z=1.0)
    assert mission_robustness(mission, table) == pytest.approx(0.2, abs=1e-12)
    assert mission_margins(mission, table) == {}  # no named predicates


def _random_states(seed: int, samples: int = 7) -> np.ndarray:
    rng = np.random.default_rng(seed)
    states = rng.uniform(-2.0, 2.0, (12, samples))
    states[3:5] = rng.uniform(-1.2, 1.2, (2, samples))  # roll, pitch away from +-pi/2
    states[5] = rng.uniform(-math.pi, math.pi, samples)
    return states


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1),
       offset=st.tuples(*[st.floats(-1.0, 1.0, allow_nan=False)] * 3))
def test_casadi_frame_signals_equal_the_numpy_ones(tmp_path_factory, seed, offset):
    tmp_path = tmp_path_factory.mktemp("frames")
    mission = _mission(tmp_path, offset, "spec := norm(tool.velocity) >= 0 m/s "
                                         "and tool.position.z >= 0 m\n")
    point = ir.BodyPoint("tool", tuple(float(c) for c in offset))
    states = _random_states(seed)
    table = {name: states[i] for i, name in enumerate(STATE_COLUMNS)}
    numeric, _ = mission_signals(mission, table)
    symbolic = state_signals(casadi.DM(np.vstack([states, np.zeros((6, states.shape[1]))])),
                             6, mission.force_coefficient)
    for name in ("position", "velocity"):
        ref = ir.SignalRef(name, frame=point)
        from_casadi = np.asarray(expr_value(ref, symbolic))
        from_numpy = _numpy_value(ref, numeric)
        np.testing.assert_allclose(from_casadi, from_numpy, rtol=0, atol=1e-12)


def _numpy_value(ref: ir.SignalRef, signals) -> np.ndarray:
    from stlmission.compiler.semantics.expressions import NUMPY, expression_value

    return expression_value(ref, signals, NUMPY)[:, 0, :]


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_frame_signals_equal_pinocchios_frame_placement_and_velocity(tmp_path_factory, seed):
    tmp_path = tmp_path_factory.mktemp("pinocchio")
    offset = (0.6, -0.2, 0.15)
    mission = _mission(tmp_path, offset, "spec := tool.position.z >= 0 m "
                                         "and tool.velocity.z >= 0 m/s\n")
    model = build_model(mission.vehicle)
    data = model.createData()
    frame_id = model.getFrameId("tool")
    point = ir.BodyPoint("tool", offset)
    states = _random_states(seed, samples=1)
    table = {name: states[i] for i, name in enumerate(STATE_COLUMNS)}
    signals, _ = mission_signals(mission, table)
    position = _numpy_value(ir.SignalRef("position", frame=point), signals)[:, 0]
    velocity = _numpy_value(ir.SignalRef("velocity", frame=point), signals)[:, 0]

    x = states[:, 0]
    q = np.concatenate([x[0:3], np.asarray(quaternion_from_euler(casadi.DM(x[3:6]))).ravel()])
    rotation = pinocchio.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
    twist = np.concatenate([rotation.T @ x[6:9], x[9:12]])  # body linear, body angular
    pinocchio.forwardKinematics(model, data, q, twist)
    pinocchio.updateFramePlacements(model, data)
    expected = pinocchio.getFrameVelocity(model, data, frame_id,
                                          pinocchio.LOCAL_WORLD_ALIGNED).linear
    np.testing.assert_allclose(position, data.oMf[frame_id].translation, atol=1e-12)
    np.testing.assert_allclose(velocity, expected, atol=1e-12)


def test_a_frame_at_the_centre_of_mass_scores_as_position(tmp_path):
    handover = (SPECS / "handover.stl").read_text()
    vehicle = tmp_path / "com_tool.toml"
    vehicle.write_text(TILTED.read_text()
                       + '\n[[frame]]\nname = "tool"\noffset = [0.0, 0.0, 0.0]\n')
    plain = compile_text(handover.replace('"vehicles/tilted_hexarotor.toml"',
                                          f'"{TILTED}"'), str(tmp_path / "plain.stl"))
    framed = compile_text(
        handover.replace('"vehicles/tilted_hexarotor.toml"', f'"{vehicle}"')
        .replace("ho  := position in handover", "ho  := tool.position in handover")
        .replace("beh := position outside behind", "beh := tool.position outside behind"),
        str(tmp_path / "framed.stl"))
    flight = pd.read_csv(SPECS / "examples" / "handover_trajectory.csv")
    assert mission_robustness(framed, flight) == mission_robustness(plain, flight)
    assert mission_margins(framed, flight) == mission_margins(plain, flight)


def test_the_smooth_casadi_walk_equals_the_numpy_smooth_semantics(tmp_path):
    mission = _mission(tmp_path, (0.6, 0.0, -0.1),
                       "spec := always[0 s, 1 s] (tool.position in goal) "
                       "and eventually[0 s, 1 s] (tool.position outside near)\n")
    states = np.vstack([_random_states(5, samples=mission.steps + 1),
                        np.full((6, mission.steps + 1), 4.0)])
    states[0:3] = [[0.5], [1.5], [1.0]] + 0.3 * states[0:3] / 2
    signals = state_signals(casadi.DM(states), 6, mission.force_coefficient)
    walk = SmoothRobustness(hold(signals, 0), mission.regions, mission.frame_poses(), 10.0)
    symbolic = float(walk.formula(mission.formula)[0, 0])
    table = trajectory_table(mission, states, np.zeros((6, states.shape[1] - 1)))
    assert symbolic == pytest.approx(
        mission_robustness(mission, table, semantics=SmoothSemantics(10.0)), abs=1e-12)
    assert symbolic <= mission_robustness(mission, table)


def test_the_monitor_reads_the_tool_at_the_measured_attitude(tmp_path):
    mission = _mission(tmp_path, (0.5, 0.0, 0.0),
                       "spec := true\ncritical := tool.position outside near\n")
    critical = CriticalSet.from_mission(mission)
    frames = mission.frame_poses()
    centre = np.array([1.3, 0.0, 1.0])  # 0.3 m beyond near's face x = 1
    # facing +x the tool is 0.8 m beyond; facing -x it is 0.2 m inside near
    assert critical.margin(centre, frames, np.array([0.0, 0.0, 0.0])) == pytest.approx(0.8)
    assert critical.margin(centre, frames, np.array([0.0, 0.0, math.pi])) == pytest.approx(-0.2)
    # without the attitude: the bound over every attitude, 0.3 - 0.5
    assert critical.margin(centre, frames) == pytest.approx(-0.2)
    # the affine rows agree with the margin at a fixed attitude
    for yaw in (0.0, 1.0, math.pi):
        euler = np.array([0.0, 0.0, yaw])
        c, d = critical.linear_rows(centre, frames, euler)
        assert float(np.min(c @ centre + d)) == pytest.approx(
            critical.margin(centre, frames, euler), abs=1e-12)
