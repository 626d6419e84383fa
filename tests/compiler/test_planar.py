"""Planar missions: a 2-D vehicle, 2-D regions, the same language and evaluator."""

import numpy as np
import pytest

from stlmission.compiler.language.errors import MissionError
from stlmission.mission import load_mission

MISSION = """mission planar
vehicle "{vehicle}"
horizon 10 s
step 1 s
region goal = box x [7, 8] y [8, 9] m
region obstacle = box x [3, 5] y [4, 6] m
region wedge = polytope (1, 1) <= 4 m, (-1, 0) <= 0 m, (0, -1) <= 0 m
spec := eventually[0 s, 10 s] (position in goal) and always[0 s, 10 s] (position outside obstacle)
critical := position outside obstacle
"""


@pytest.fixture
def planar(tmp_path, specs):
    path = tmp_path / "planar.stl"
    path.write_text(MISSION.format(vehicle=specs / "vehicles" / "double_integrator_2d.toml"))
    return load_mission(path)


def test_planar_regions_and_robustness(planar):
    assert planar.ir.dimension == 2
    assert planar.ir.region("goal").shape.lo == (7.0, 8.0)
    t = np.arange(11.0)
    path = {"p_x": np.linspace(0, 7.5, 11), "p_y": np.linspace(0, 8.5, 11), "t": t}
    # deepest inside the obstacle at k = 6, (4.5, 5.1): by min(1.5, 0.5, 1.1, 0.9) = 0.5
    assert planar.robustness(path) == pytest.approx(-0.5)
    path["p_y"] = np.where(t < 8, 1.0, 8.5)
    path["p_x"] = np.where(t < 8, t, 7.5)
    assert planar.robustness(path) == pytest.approx(0.5)


def test_a_3d_region_in_a_planar_mission_is_an_error(tmp_path, specs):
    path = tmp_path / "bad.stl"
    path.write_text(MISSION.format(vehicle=specs / "vehicles" / "double_integrator_2d.toml")
                    .replace("box x [7, 8] y [8, 9] m", "box x [7, 8] y [8, 9] z [0, 1] m"))
    with pytest.raises(MissionError, match="has 3 axes but the vehicle moves in 2-D space"):
        load_mission(path)
