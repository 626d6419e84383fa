"""plan.png says what it shows: a title, every region colour and the shaded windows in a
legend (on a hand-made straight-line trajectory through the handover spot)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from stlmission.experiments.figures.plan import draw_plan
from stlmission.mission import load_mission
from tests.support.paths import SPECS


def _line(mission, start: np.ndarray, end: np.ndarray) -> pd.DataFrame:
    """A trajectory at the mission's clock from ``start`` to ``end`` [m], level, at rest
    rotor speeds of 58 Hz."""
    compiled = mission.compiled
    t = np.arange(compiled.steps + 1) * compiled.step
    s = np.linspace(0.0, 1.0, len(t))[:, None]
    position = start + s * (end - start)
    table = {"t": t, "p_x": position[:, 0], "p_y": position[:, 1], "p_z": position[:, 2]}
    for name in ("roll", "pitch", "yaw", "v_x", "v_y", "v_z", "omega_x", "omega_y",
                 "omega_z"):
        table[name] = np.zeros(len(t))
    for i in range(1, 7):
        table[f"rotor_speed_{i}"] = np.full(len(t), 58.0)
    return pd.DataFrame(table)


def test_plan_figure_has_a_title_and_a_legend_for_every_colour() -> None:
    mission = load_mission(SPECS / "handover.stl")
    handover = mission.compiled.frame_poses({})["operator"].position.reshape(-1)[:3] + 1.0
    figure = draw_plan(mission, _line(mission, np.array([-1.8, 0.0, 1.0]), handover))
    try:
        assert "planned trajectory" in figure._suptitle.get_text()
        path_axes = figure.axes[0]
        labels = [text.get_text() for text in path_axes.get_legend().get_texts()]
        drawn = [r.name for r in mission.ir.regions if r.name != "workspace"]
        assert labels == [f"region {name}" for name in drawn] + ["planned path", "start"]
        colours = [tuple(line.get_color()) if not isinstance(line.get_color(), str)
                   else line.get_color()
                   for line in path_axes.get_legend().get_lines()[:len(drawn)]]
        assert len(set(colours)) == len(drawn)  # no two regions share a colour
        (windows,) = figure.legends
        assert [t.get_text() for t in windows.get_texts()] == ["region stop",
                                                               "region handover"]
        assert "inside" in windows.get_title().get_text()
    finally:
        plt.close(figure)


def test_a_frame_predicate_draws_the_frames_path_and_shades_by_it() -> None:
    # specs/handover_tool.stl: `ho := tool.position in handover`, the tool at the offset
    # (0.78, 0, -0.096) m of the body (its vehicle file); a level body at yaw 0 carries
    # the tool that far ahead of and below its position
    mission = load_mission(SPECS / "handover_tool.stl")
    offset = np.array(mission.compiled.vehicle.frames["tool"].offset)
    start = np.array([-1.8, 0.0, 1.0])
    # the body's line ends where the tool is inside the handover box (operator at the
    # origin, the box x, y in [0.4, 1.6], z in [0.4, 1.6] m) and the body is not
    trajectory = _line(mission, start, np.array([1.0, 1.0, 1.0]) - offset)
    figure = draw_plan(mission, trajectory)
    try:
        path_axes = figure.axes[0]
        [tool] = [line for line in path_axes.get_lines() if line.get_label() == "tool path"]
        x, y, z = tool.get_data_3d()
        body = trajectory[["p_x", "p_y", "p_z"]].to_numpy()
        assert np.allclose(np.column_stack([x, y, z]), body + offset, atol=1e-12)
        (windows,) = figure.legends
        assert [t.get_text() for t in windows.get_texts()] == ["region stop",
                                                               "region handover (tool)"]
    finally:
        plt.close(figure)
