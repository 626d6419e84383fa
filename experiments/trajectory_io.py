"""Trajectory tables on disk: Parquet or CSV, one row per sample."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pandas as pd

from stlmission.compiler.semantics.signals import TrajectoryError

# Files the commands write are readable by all, like any file `open` creates: mkstemp's
# temporary file is 0600, so the umask is applied to this mode before the rename.
FILE_MODE = 0o666


def read_trajectory(path: Path) -> pd.DataFrame:
    """A trajectory table from ``.parquet`` or ``.csv``; a file that cannot be read as
    one is a `TrajectoryError` naming it."""
    path = Path(path)
    if path.suffix not in (".parquet", ".csv"):
        raise TrajectoryError(f"{path}: a trajectory is a .parquet or .csv file")
    if not path.is_file():
        reason = "it is a directory" if path.is_dir() else "No such file or directory"
        raise TrajectoryError(f"{path}: cannot read the trajectory: {reason}")
    try:
        if path.suffix == ".parquet":
            return pd.read_parquet(path)
        return pd.read_csv(path)
    except (OSError, ValueError) as error:  # pandas' and pyarrow's parse errors
        raise TrajectoryError(f"{path}: cannot read the trajectory: {_reason(error)}"
                              ) from None


def _reason(error: Exception) -> str:
    """The first line of an error's message (an OSError's without the file name)."""
    if isinstance(error, OSError) and error.strerror:
        return error.strerror
    lines = str(error).strip().splitlines()
    return lines[0] if lines else type(error).__name__


def write_table_atomic(table: pd.DataFrame, path: Path) -> None:
    """Write Parquet through a temporary file and a rename, so no reader ever sees half
    a file; the file gets the mode a plain ``open`` would give it (0644 under umask 022)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    os.close(handle)
    try:
        table.to_parquet(temporary, index=False)
        os.chmod(temporary, FILE_MODE & ~_umask())
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def _umask() -> int:
    current = os.umask(0)  # the only way to read it is to set it
    os.umask(current)
    return current
