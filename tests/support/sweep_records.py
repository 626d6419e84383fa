"""A sweep's records in a form two runs of the same cells can be compared in: timing
columns dropped, rows in a fixed order."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from stlmission.experiments.sweep import records

ORDER = ("run_id", "level", "beta", "semantics", "sample", "flight", "t", "time")


def comparable_records(out: Path) -> dict[str, pd.DataFrame]:
    """Every kind of record under ``out`` without `records.TIMING_COLUMNS`, sorted."""
    frames = {}
    for kind in records.KINDS:
        frame = records.read_records(out, kind)
        if frame is None:
            continue
        frame = frame.drop(columns=[c for c in records.TIMING_COLUMNS if c in frame.columns])
        keys = [c for c in ORDER if c in frame.columns]
        frames[kind] = frame.sort_values(keys).reset_index(drop=True)
    return frames
