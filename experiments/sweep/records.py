"""Sweep records: one Parquet dataset per kind of record (`KINDS`), written one file per
cell (``out/<kind>/<mission>/<cell_id>.parquet``), atomically, the ``runs`` file last as
the cell's finished marker. The columns of every kind are in ``docs/sweeps.md``.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

import stlmission
from stlmission.experiments.sweep.cells import Cell

__all__ = [
    "COMMON_COLUMNS",
    "KINDS",
    "TIMING_COLUMNS",
    "cell_files",
    "common_columns",
    "finished_cells",
    "read_records",
    "remove_cell",
    "write_record",
]

KINDS: tuple[str, ...] = ("runs", "plans", "trajectories", "risk", "samples", "flights",
                          "replans")
COMMON_COLUMNS: tuple[str, ...] = (
    "run_id", "sweep", "config_hash", "mission", "mission_hash", "params", "plan_method",
    "energy_weight", "plan_options", "seed", "package_version",
)
# Columns that may differ between two runs of the same cell: times, hosts, and whether
# the plan came from the cache (which worker got there first).
TIMING_COLUMNS: tuple[str, ...] = (
    "wall_time", "started_at", "worker", "solve_time", "build_time", "plan_solve_time",
    "plan_cached", "cached",
)
_STRING_COLUMNS = {"run_id", "sweep", "config_hash", "mission", "mission_hash", "params",
                   "plan_method", "plan_options", "package_version", "status", "error",
                   "stage", "plan_key", "started_at", "worker", "flight", "disturbance",
                   "part"}
_BOOL_COLUMNS = {"plan_cached", "success", "cached"}
_INT_COLUMNS = {"seed", "risk_levels", "flights", "flight_seed"}
_FLOAT_COLUMNS = {"energy_weight", "plan_robustness", "wall_time", "robustness",
                  "solve_time"}


def common_columns(cell: Cell, mission_name: str, mission_hash: str,
                   default_weight: float | None = None) -> dict[str, Any]:
    """The columns every row of ``cell`` carries (module docstring); ``default_weight``
    is the mission's own energy weight, used when the cell does not set one."""
    options = cell.plan_options_dict
    weight = options.get("energy_weight", default_weight)
    columns: dict[str, Any] = {
        "run_id": cell.cell_id,
        "sweep": cell.sweep,
        "config_hash": cell.config_hash,
        "mission": mission_name,
        "mission_hash": mission_hash,
    }
    params = cell.params_dict
    for name in cell.param_names:
        columns[f"param_{name}"] = params.get(name)
    columns.update({
        "params": json.dumps(params, sort_keys=True),
        "plan_method": str(options.get("method", "")),
        "energy_weight": float(weight) if weight is not None else math.nan,
        "plan_options": json.dumps(options, sort_keys=True, default=str),
        "seed": int(cell.seed),
        "package_version": stlmission.__version__,
    })
    return columns


def _directory(out: Path, kind: str, cell: Cell) -> Path:
    if kind not in KINDS:
        raise ValueError(f"unknown record kind '{kind}'; kinds are {', '.join(KINDS)}")
    return Path(out) / kind / cell.mission_stem


def cell_files(out: Path, cell: Cell) -> dict[str, Path]:
    """The file of each kind that ``cell`` writes (existing or not)."""
    return {kind: _directory(out, kind, cell) / f"{cell.cell_id}.parquet" for kind in KINDS}


def _arrow_table(frame: pd.DataFrame) -> pa.Table:
    """A pyarrow table with fixed types for the known columns (so every file of a dataset
    has the same schema, even when a column is all null)."""
    frame = frame.reset_index(drop=True)
    fields = []
    arrays = []
    for name in frame.columns:
        column = frame[name]
        if name in _STRING_COLUMNS or name.startswith("param_"):
            values = [None if _missing(v) else str(v) for v in column]
            arrays.append(pa.array(values, type=pa.string()))
        elif name in _BOOL_COLUMNS:
            arrays.append(pa.array([None if _missing(v) else bool(v) for v in column],
                                   type=pa.bool_()))
        elif name in _INT_COLUMNS:
            arrays.append(pa.array([None if _missing(v) else int(v) for v in column],
                                   type=pa.int64()))
        elif name in _FLOAT_COLUMNS:
            arrays.append(pa.array([math.nan if _missing(v) else float(v) for v in column],
                                   type=pa.float64()))
        else:
            array = pa.Array.from_pandas(column)
            if pa.types.is_null(array.type):
                array = pa.array([None] * len(column), type=pa.string())
            arrays.append(array)
        fields.append(pa.field(str(name), arrays[-1].type))
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields))


def _missing(value: Any) -> bool:
    if value is None:
        return True
    try:
        return bool(pd.isna(value))
    except (TypeError, ValueError):
        return False


def write_record(out: Path, kind: str, cell: Cell, frame: pd.DataFrame,
                 common: Mapping[str, Any]) -> Path:
    """Write ``frame`` as ``cell``'s file of ``kind`` with the common columns first
    (temporary file in the same folder, then an atomic rename)."""
    path = cell_files(out, cell)[kind]
    body = frame.drop(columns=[c for c in common if c in frame.columns])
    table = pd.DataFrame({name: [value] * len(body) for name, value in common.items()})
    table = pd.concat([table, body.reset_index(drop=True)], axis=1)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=".", suffix=".tmp")
    os.close(handle)
    try:
        pq.write_table(_arrow_table(table), temporary)
        with open(temporary, "rb") as stream:
            os.fsync(stream.fileno())
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return path


def remove_cell(out: Path, cell: Cell) -> None:
    """Delete every file of ``cell`` (the runs marker first), before it runs again."""
    files = cell_files(out, cell)
    for kind in ("runs", *[k for k in KINDS if k != "runs"]):
        files[kind].unlink(missing_ok=True)


def finished_cells(out: Path) -> set[str]:
    """Ids of the cells whose runs file exists (finished, ok or failed)."""
    runs = Path(out) / "runs"
    if not runs.is_dir():
        return set()
    return {path.stem for path in runs.glob("*/*.parquet")}


def read_records(out: Path, kind: str, columns: Sequence[str] | None = None,
                 prefixes: Sequence[str] = ()) -> pd.DataFrame | None:
    """The dataset of ``kind`` under ``out`` (only ``columns`` and the columns starting
    with one of ``prefixes`` when given; missing ones are skipped), or None when there
    is none."""
    folder = Path(out) / kind
    files = sorted(folder.glob("*/*.parquet")) if folder.is_dir() else []
    if not files:
        return None
    if columns is None:
        return pd.read_parquet(folder)
    names = pq.read_schema(files[0]).names
    wanted = [n for n in names if n in columns or n.startswith(tuple(prefixes))]
    return pd.read_parquet(folder, columns=wanted)
