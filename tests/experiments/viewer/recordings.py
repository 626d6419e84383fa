"""A Rerun recording read back with the SDK's own reader (`rerun.chunk.RrdReader`): each
entity's static components and its rows on the time line."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd


@dataclass
class Entity:
    """One entity of a recording: ``static`` component -> its value (the last logged),
    ``timed`` the rows logged on the time line (column ``time`` in s, one column per
    component, e.g. ``Transform3D:translation``)."""

    static: dict[str, object] = field(default_factory=dict)
    timed: pd.DataFrame = field(default_factory=pd.DataFrame)

    def at(self, component: str, t: float) -> np.ndarray:
        """The value of ``component`` logged at time ``t`` [s] exactly."""
        rows = self.timed[np.isclose(self.timed["time"], t, atol=1e-9)]
        assert len(rows) == 1, f"{len(rows)} rows at t = {t}"
        return np.asarray(rows[component].iloc[0])


def read_recording(path: Path) -> dict[str, Entity]:
    """entity path (without the leading '/') -> `Entity`."""
    import rerun as rr

    entities: dict[str, Entity] = {}
    timed: dict[str, list[pd.DataFrame]] = {}
    for chunk in rr.chunk.RrdReader(path).stream().to_chunks():
        name = chunk.entity_path.lstrip("/")
        frame = chunk.to_record_batch().to_pandas()
        frame = frame.drop(columns=[c for c in frame.columns
                                    if c.startswith("rerun.") or c == "log_time"])
        entity = entities.setdefault(name, Entity())
        if chunk.is_static:
            for column in frame.columns:
                entity.static[column] = frame[column].iloc[-1]
        else:
            frame["time"] = frame["time"].to_numpy().astype("timedelta64[ns]").astype(
                np.int64) / 1e9
            timed.setdefault(name, []).append(frame)
    for name, frames in timed.items():
        entities[name].timed = (pd.concat(frames, ignore_index=True)
                                .sort_values("time", kind="stable").reset_index(drop=True))
    return entities


def single(value: object) -> np.ndarray:
    """The one element of a logged batch (a box's centre, a transform's translation)."""
    array = np.asarray(list(value))
    assert len(array) == 1, f"a batch of {len(array)}"
    return np.asarray(array[0], dtype=float)
