"""`Mission.robustness` and `Mission.margins` read row k as sample k: a table that is not
the mission's samples (too short, off its grid) or a pose for a frame it does not have is
refused, not scored as if it were right."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from stlmission.compiler.semantics.geometry import FramePose
from stlmission.compiler.semantics.robustness import MonitorError
from stlmission.mission import load_mission

MISSION = """\
mission reach
horizon 1 s
step 0.1 s
{extend}frame goal at (0, 0, 0) m rpy (0, 0, 0) deg
region box = box x [0.5, 2] y [-1, 1] z [0, 2] m in goal
spec := eventually[0 s, {window}] (position in box)
"""


def _mission(tmp_path, extend=False, window="1 s"):
    path = tmp_path / "reach.stl"
    path.write_text(MISSION.format(extend="extend hold\n" if extend else "", window=window))
    return load_mission(path)


def _table(x, step=0.1):
    x = np.asarray(x, dtype=float)
    zeros = np.zeros_like(x)
    return pd.DataFrame({"t": step * np.arange(x.size), "p_x": x, "p_y": zeros,
                         "p_z": zeros + 1.0, "roll": zeros, "pitch": zeros, "yaw": zeros,
                         "v_x": zeros, "v_y": zeros, "v_z": zeros})


def test_a_table_shorter_than_the_horizon_is_refused_naming_both_lengths(tmp_path):
    mission = _mission(tmp_path)
    # three samples reaching x = 1: scored with the last one held, it read as satisfied
    with pytest.raises(MonitorError, match=r"^the trajectory has 3 samples; the formula "
                       r"looks 10 steps of 0\.1 s ahead and needs 11 "):
        mission.robustness(_table([0.0, 0.0, 1.0]))
    with pytest.raises(MonitorError, match="has 3 samples"):
        mission.margins(_table([0.0, 0.0, 1.0]))
    batch = {c: np.tile(v, (4, 1)) for c, v in _table([0.0, 0.0, 1.0]).items()}
    with pytest.raises(MonitorError, match="has 3 samples"):
        mission.robustness(batch)
    assert mission.robustness(_table(np.linspace(0.0, 1.0, 11))) == pytest.approx(0.5)
    # a formula that looks less far ahead needs fewer: `position in box` reads sample 0
    inside = mission.formula.arg
    assert mission.robustness(_table([1.0]), formula=inside) == pytest.approx(0.5)


def test_extend_hold_holds_the_last_sample_of_a_short_table(tmp_path):
    mission = _mission(tmp_path, extend=True, window="1.5 s")
    short = _table([0.0, 0.2, 0.6])
    held = _table([0.0, 0.2, *[0.6] * 14])
    assert mission.robustness(short) == pytest.approx(0.1)
    assert mission.robustness(short) == mission.robustness(held)


def test_a_time_column_off_the_grid_is_refused_naming_the_row(tmp_path):
    mission = _mission(tmp_path)
    doubled = _table(np.linspace(0.0, 1.0, 11), step=0.2)  # 0.2 s rows read as 0.1 s ones
    with pytest.raises(MonitorError, match=r"t is off the mission's grid t_k = k \* 0\.1 s: "
                       r"row 2 has t = 0\.2 s, not 0\.1 s"):
        mission.robustness(doubled)
    rounded = doubled.assign(t=np.round(0.1 * np.arange(11), 4) + 1e-5)  # a CSV's rounding
    assert mission.robustness(rounded) == pytest.approx(0.5)


def test_a_pose_for_a_frame_the_mission_lacks_is_refused(tmp_path):
    mission = _mission(tmp_path)
    moved = FramePose(np.array([5.0, 0.0, 0.0]), np.eye(3))
    table = _table(np.linspace(0.0, 1.0, 11))
    assert mission.robustness(table, frames={"goal": moved}) < 0
    with pytest.raises(KeyError, match=r"the mission has no frame 'gaol' \(its frames: goal\)"):
        mission.robustness(table, frames={"gaol": moved})
