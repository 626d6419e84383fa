"""Trajectory tables on disk: Parquet or CSV, one row per sample."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pandas as pd


def read_trajectory(path: Path) -> pd.DataFrame:
    """A trajectory table from ``.parquet`` or ``.csv``."""
    if path.suffix == ".parquet":
        return pd.read_parquet(path)
    if path.suffix == ".csv":
        return pd.read_csv(path)
    raise ValueError("use a .parquet or .csv file")


def write_table_atomic(table: pd.DataFrame, path: Path) -> None:
    """Write Parquet through a temporary file and a rename, so no reader ever sees half
    a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    os.close(handle)
    try:
        table.to_parquet(temporary, index=False)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
