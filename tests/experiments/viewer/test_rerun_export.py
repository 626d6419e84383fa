"""The viewer's recordings, read back with Rerun's own reader: the handover plan and a
gust flight of it hold the vehicle's pose at every sample, the regions as boxes in their
frame, the paths, and the rotor speeds and predicate margins on the mission's time line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

rr = pytest.importorskip("rerun", reason="the viewer extra (rerun-sdk) is not installed")

from stlmission.compiler.semantics.geometry import rotation_matrix  # noqa: E402
from stlmission.experiments.viewer import entities  # noqa: E402
from stlmission.experiments.viewer.rerun_export import export_flight, export_plan  # noqa: E402
from stlmission.mission import load_mission  # noqa: E402
from tests.experiments.viewer.flights import gust_flight, handover, handover_plan  # noqa: E402
from tests.experiments.viewer.recordings import Entity, read_recording, single  # noqa: E402
from tests.support.paths import SPECS  # noqa: E402


@pytest.fixture(autouse=True)
def strict_rerun():
    """A value Rerun cannot convert is an error here, not a warning and a missing part."""
    rr.set_strict_mode(True)
    yield
    rr.set_strict_mode(False)


@pytest.fixture(scope="module")
def plan_recording(tmp_path_factory) -> dict[str, Entity]:
    rr.set_strict_mode(True)
    path = tmp_path_factory.mktemp("viewer") / "plan.rrd"
    export_plan(handover(), handover_plan(), path)
    return read_recording(path)


@pytest.fixture(scope="module")
def flight_recording(tmp_path_factory) -> dict[str, Entity]:
    rr.set_strict_mode(True)
    path = tmp_path_factory.mktemp("viewer") / "flight.rrd"
    export_flight(handover(), handover_plan(), gust_flight(), path)
    return read_recording(path)


def test_the_vehicle_pose_is_the_plan_at_every_sample(plan_recording):
    plan = handover_plan()
    vehicle = plan_recording[entities.VEHICLE]
    assert len(vehicle.timed) == len(plan) == 171
    np.testing.assert_allclose(vehicle.timed["time"], plan["t"], atol=1e-9)
    row = plan.iloc[20]
    assert row["t"] == pytest.approx(2.0)
    np.testing.assert_allclose(single(vehicle.at("Transform3D:translation", 2.0)),
                               row[["p_x", "p_y", "p_z"]].to_numpy(float), atol=1e-6)
    rotation = Rotation.from_quat(single(vehicle.at("Transform3D:quaternion", 2.0)))
    np.testing.assert_allclose(rotation.as_matrix(),
                               rotation_matrix(row["roll"], row["pitch"], row["yaw"]),
                               atol=1e-6)


def test_every_region_is_a_box_under_its_frame(plan_recording):
    mission = handover()
    for region in mission.ir.regions:
        entity = entities.region(region.name, region.frame)
        assert entity in plan_recording, entity
    # behind: x [-1.1, 0.3] y [-0.8, 0.8] z [0, 2.5] m in operator
    behind = plan_recording["world/frames/operator/regions/behind"].static
    np.testing.assert_allclose(single(behind["Boxes3D:centers"]), [-0.4, 0.0, 1.25], atol=1e-6)
    np.testing.assert_allclose(single(behind["Boxes3D:half_sizes"]), [0.7, 0.8, 1.25],
                               atol=1e-6)
    assert list(behind["Boxes3D:labels"]) == ["beh: stay out of behind"]
    workspace = plan_recording["world/regions/workspace"].static
    np.testing.assert_allclose(single(workspace["Boxes3D:half_sizes"]), [3.6, 2.85, 1.25],
                               atol=1e-6)


def test_a_plan_holds_the_frame_at_its_nominal_pose(plan_recording):
    operator = plan_recording[entities.frame("operator")]
    assert len(operator.timed) == 171
    translations = np.stack([single(v) for v in operator.timed["Transform3D:translation"]])
    np.testing.assert_allclose(translations, 0.0, atol=1e-9)


def test_rotor_speeds_and_margins_are_series_on_the_time_line(plan_recording):
    plan = handover_plan()
    for rotor in range(1, 7):
        series = plan_recording[entities.rotor_speed(rotor)]
        assert len(series.timed) == 171
        assert single(series.at("Scalars:scalars", 2.0)) == pytest.approx(
            plan.loc[20, f"rotor_speed_{rotor}"], rel=1e-6)
    names = [d.name for d in handover().ir.definitions]
    assert {f"series/margins/{name}" for name in names} <= set(plan_recording)
    # at t = 0 the vehicle is at (-1.8, 0, 1.0): 1.0 m above the workspace's floor (its
    # nearest face) and 0.7 m outside behind's face x = -1.1
    ws = plan_recording[entities.margin("ws")]
    beh = plan_recording[entities.margin("beh")]
    assert single(ws.at("Scalars:scalars", 0.0)) == pytest.approx(1.0, abs=1e-6)
    assert single(beh.at("Scalars:scalars", 0.0)) == pytest.approx(0.7, abs=1e-6)
    assert list(ws.static["SeriesLines:names"]) == ["ws"]


def test_the_plan_is_one_planned_path(plan_recording):
    strip = plan_recording[entities.path("planned")].static["LineStrips3D:strips"]
    points = np.stack(list(strip[0]))
    np.testing.assert_allclose(points, handover_plan()[["p_x", "p_y", "p_z"]], atol=1e-6)


def test_a_flight_holds_every_record_step_and_its_triggers(flight_recording):
    flight = gust_flight()
    table = flight.table
    vehicle = flight_recording[entities.VEHICLE]
    assert len(vehicle.timed) == len(table) == 1801  # t = 0, 0.01, ..., 18 s (end + tail)
    k = int(np.searchsorted(table["t"], 5.0))
    np.testing.assert_allclose(single(vehicle.at("Transform3D:translation", table["t"][k])),
                               table.loc[k, ["p_x", "p_y", "p_z"]].to_numpy(float), atol=1e-6)
    flown = np.stack(list(flight_recording[entities.path("flown")].static
                          ["LineStrips3D:strips"][0]))
    np.testing.assert_allclose(flown, table[["p_x", "p_y", "p_z"]], atol=1e-6)
    nominal = np.stack(list(flight_recording[entities.path("nominal")].static
                            ["LineStrips3D:strips"][0]))
    np.testing.assert_allclose(nominal, handover_plan()[["p_x", "p_y", "p_z"]], atol=1e-6)
    assert flight.events  # the gust triggers the monitor
    log = flight_recording[entities.EVENTS].timed
    np.testing.assert_allclose(log["time"], [e.time for e in flight.events])
    assert [list(text)[0] for text in log["TextLog:text"]] == [
        e.describe().strip() for e in flight.events]
    assert not [name for name in flight_recording if name.startswith("world/paths/recovery")]
    rho_hat = flight_recording["series/flight/rho_hat"]
    assert single(rho_hat.at("Scalars:scalars", table["t"][k])) == pytest.approx(
        table.loc[k, "rho_hat"], rel=1e-6)


def test_a_flight_margins_are_on_the_mission_grid(flight_recording):
    beh = flight_recording[entities.margin("beh")]
    assert len(beh.timed) == handover().compiled.steps + 1
    np.testing.assert_allclose(beh.timed["time"], 0.1 * np.arange(171), atol=1e-9)


def test_a_recording_is_written_whole_or_not_at_all(tmp_path):
    path = tmp_path / "deep" / "plan.rrd"
    export_plan(handover(), handover_plan(), path)
    assert sorted(p.name for p in path.parent.iterdir()) == ["plan.rrd"]


def test_a_trajectory_without_attitude_is_refused(tmp_path):
    from stlmission.experiments.viewer.recording import ViewerError

    with pytest.raises(ViewerError, match="the trajectory has no roll, pitch, yaw"):
        export_plan(handover(), handover_plan().drop(columns=["roll", "pitch", "yaw"]),
                    tmp_path / "plan.rrd")
    assert not list(Path(tmp_path).iterdir())


@pytest.mark.slow
def test_the_boxes_move_with_the_worker_and_the_replan_appears(tmp_path):
    from tests.experiments.viewer.flights import planned_handover, worker_flight

    flight = worker_flight()
    path = tmp_path / "worker.rrd"
    export_flight(handover(), planned_handover(), flight, path)
    recording = read_recording(path)
    operator = recording[entities.frame("operator")]
    end = flight.table["t"].iloc[-1]
    true = flight.final_frames["operator"]
    p = single(operator.at("Transform3D:translation", end))
    R = Rotation.from_quat(single(operator.at("Transform3D:quaternion", end))).as_matrix()
    np.testing.assert_allclose(p, [0.0, 0.6, 0.0], atol=1e-6)
    np.testing.assert_allclose(R, true.rotation, atol=1e-6)  # turned 0.35 rad about z
    # the handover box, x y z [0.4, 1.6] m in operator: its centre in the world is where
    # the worker's true pose puts it
    box = recording["world/frames/operator/regions/handover"].static
    centre = single(box["Boxes3D:centers"])
    np.testing.assert_allclose(R @ centre + p, true.rotation @ [1.0, 1.0, 1.0] + true.position,
                               atol=1e-6)
    assert flight.mission_plans  # the re-plan was adopted: its path is in the recording
    for index, plan in flight.mission_plans.items():
        event = flight.events[index]
        replan = recording[entities.path(f"replan/{index}")]
        (time,) = replan.timed["time"]
        assert time == pytest.approx(event.time)
        later = plan["t"] >= event.t_start - 1e-9
        np.testing.assert_allclose(np.stack(list(replan.timed["LineStrips3D:strips"][0][0])),
                                   plan.loc[later, ["p_x", "p_y", "p_z"]], atol=1e-6)


def test_a_frame_a_region_predicate_reads_has_its_own_path(tmp_path):
    # specs/handover_tool.stl reads `tool.position in handover`: the plan's recording holds
    # the tool's path beside the vehicle's, the body's plus the tool's offset (level, yaw 0)
    mission = load_mission(SPECS / "handover_tool.stl")
    offset = np.array(mission.compiled.vehicle.frames["tool"].offset)
    trajectory = handover_plan().assign(roll=0.0, pitch=0.0, yaw=0.0)
    path = tmp_path / "tool.rrd"
    export_plan(mission, trajectory, path)
    recording = read_recording(path)
    strip = recording[entities.path("planned/tool")].static["LineStrips3D:strips"]
    points = np.stack(list(strip[0]))
    np.testing.assert_allclose(points, trajectory[["p_x", "p_y", "p_z"]] + offset, atol=1e-6)
