"""Sweep records: one Parquet dataset per kind of record (`KINDS`), written one file per
cell (``out/<kind>/<mission>/<cell_id>.parquet``), atomically, the ``runs`` file last, then
the cell's manifest (``out/manifests/<mission>/<cell_id>.json``: the sha256 of every file),
which marks the cell finished. The columns of every kind are in ``docs/sweeps.md``.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Callable, Mapping, Sequence
from collections.abc import Set as AbstractSet
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

import stlmission
from stlmission.experiments.sweep.atomic_write import write_atomically
from stlmission.experiments.sweep.cells import Cell
from stlmission.experiments.sweep.manifests import ManifestError, read_manifest, write_manifest
from stlmission.experiments.sweep.stage_clock import stage_columns

__all__ = [
    "COMMON_COLUMNS",
    "KINDS",
    "TIMING_COLUMNS",
    "MANIFESTS",
    "CellState",
    "cell_files",
    "cell_state",
    "common_columns",
    "finish_cell",
    "manifest_file",
    "other_files",
    "read_records",
    "record_files",
    "remove_cell",
    "write_record",
]

# the folder of the cells' manifests (next to the kinds' folders)
MANIFESTS = "manifests"
KINDS: tuple[str, ...] = ("runs", "plans", "trajectories", "risk", "samples", "flights",
                          "replans")
COMMON_COLUMNS: tuple[str, ...] = (
    "run_id", "sweep", "config_hash", "mission", "mission_hash", "params", "plan_method",
    "energy_weight", "plan_options", "seed", "package_version",
)
# Columns that may differ between two runs of the same cell: times, hosts, and whether
# the plan came from the cache (which worker got there first).
TIMING_COLUMNS: tuple[str, ...] = (
    "wall_time", "cpu_time", *stage_columns(), "started_at", "worker", "solve_time",
    "build_time", "total_time", "guess_time", "plan_solve_time", "plan_cached", "cached",
)
_STRING_COLUMNS = {"run_id", "sweep", "config_hash", "mission", "mission_hash", "params",
                   "plan_method", "plan_options", "package_version", "status", "error",
                   "stage", "plan_key", "started_at", "worker", "flight", "disturbance",
                   "part", "recomputed"}
_BOOL_COLUMNS = {"plan_cached", "success", "cached"}
_INT_COLUMNS = {"seed", "risk_levels", "flights", "flight_seed"}
_FLOAT_COLUMNS = {"energy_weight", "plan_robustness", "wall_time", "robustness",
                  "solve_time", "cpu_time", *stage_columns()}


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
            arrays.append(_strings(column))
        elif name in _BOOL_COLUMNS:
            arrays.append(_typed(column, pa.bool_(), "b", bool))
        elif name in _INT_COLUMNS:
            arrays.append(_typed(column, pa.int64(), "iu", int))
        elif name in _FLOAT_COLUMNS:
            arrays.append(_floats(column))
        else:
            array = pa.Array.from_pandas(column)
            if pa.types.is_null(array.type):
                array = pa.array([None] * len(column), type=pa.string())
            arrays.append(array)
        fields.append(pa.field(str(name), arrays[-1].type))
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields))


# The typed columns below convert whole columns at once (a flight's table has thousands
# of rows); a column that does not convert so (mixed values) goes value by value.

def _strings(column: pd.Series) -> pa.Array:
    """Strings, null where missing; values that are not strings as ``str(value)``."""
    try:
        return pa.array(column, type=pa.string(), from_pandas=True)
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        return pa.array([None if _missing(v) else str(v) for v in column], type=pa.string())


def _typed(column: pd.Series, kind: pa.DataType, numpy_kinds: str, convert: type
           ) -> pa.Array:
    """Booleans or integers, null where missing."""
    if column.dtype.kind in numpy_kinds:
        return pa.array(column.to_numpy(), type=kind)
    return pa.array([None if _missing(v) else convert(v) for v in column], type=kind)


def _floats(column: pd.Series) -> pa.Array:
    """Doubles, NaN (not null) where missing."""
    if column.dtype.kind in "fiub":
        return pa.array(column.to_numpy(dtype=float), type=pa.float64())
    return pa.array([math.nan if _missing(v) else float(v) for v in column],
                    type=pa.float64())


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
    (temporary file in the same folder, then an atomic rename; mode 0666 minus the
    umask, like any other output)."""
    path = cell_files(out, cell)[kind]
    body = frame.drop(columns=[c for c in common if c in frame.columns])
    table = pd.DataFrame({name: [value] * len(body) for name, value in common.items()})
    table = pd.concat([table, body.reset_index(drop=True)], axis=1)
    arrow = _arrow_table(table)
    return write_atomically(path, lambda temporary: pq.write_table(arrow, temporary))


def manifest_file(out: Path, cell: Cell) -> Path:
    """The manifest of ``cell`` (`stlmission.experiments.sweep.manifests`)."""
    return Path(out) / MANIFESTS / cell.mission_stem / f"{cell.cell_id}.json"


def finish_cell(out: Path, cell: Cell, status: str, written: Mapping[str, Path]) -> None:
    """Mark ``cell`` finished: its manifest with the hash of every file it wrote."""
    write_manifest(manifest_file(out, cell), Path(out), cell.cell_id, status, written)


def remove_cell(out: Path, cell: Cell) -> None:
    """Delete every file of ``cell`` (the manifest first), before it runs again."""
    manifest_file(out, cell).unlink(missing_ok=True)
    files = cell_files(out, cell)
    for kind in ("runs", *[k for k in KINDS if k != "runs"]):
        files[kind].unlink(missing_ok=True)


@dataclass(frozen=True)
class CellState:
    """What the output folder holds of a cell: ``finished`` (manifest and every record
    intact) with its ``status``, or unfinished with the ``problem`` that makes its records
    untrustworthy ("" when it simply never finished)."""

    finished: bool
    status: str = ""
    problem: str = ""


def cell_state(out: Path, cell: Cell) -> CellState:
    """Whether ``cell`` finished and its records still match their content hashes."""
    try:
        manifest = read_manifest(manifest_file(out, cell))
    except FileNotFoundError:
        runs = cell_files(out, cell)["runs"]
        if runs.is_file():  # a runs record without a manifest: killed just before it,
            return CellState(False, problem=(  # or written before manifests existed
                f"its runs record {runs} has no manifest with content hashes"))
        return CellState(False)
    except ManifestError as error:
        return CellState(False, problem=str(error))
    problem = manifest.problem(Path(out))
    if problem is not None:
        return CellState(False, problem=problem)
    return CellState(True, status=manifest.status)


def record_files(out: Path, kind: str) -> list[Path]:
    """The record files of ``kind`` under ``out`` (complete ones: no temporary files)."""
    folder = Path(out) / kind
    return sorted(folder.glob("*/*.parquet")) if folder.is_dir() else []


def other_files(out: Path, cells: AbstractSet[str]) -> list[Path]:
    """The record files under ``out`` (every kind) of cells not in ``cells`` (cell ids):
    those an earlier config left in the folder."""
    return [path for kind in KINDS for path in record_files(out, kind)
            if path.stem not in cells]


def read_records(out: Path, kind: str, columns: Sequence[str] | None = None,
                 prefixes: Sequence[str] = (),
                 on_skipped: Callable[[Path, str], None] | None = None,
                 cells: AbstractSet[str] | None = None) -> pd.DataFrame | None:
    """The dataset of ``kind`` under ``out`` (only ``columns`` and the columns starting
    with one of ``prefixes`` when given; missing ones are skipped), or None when there
    is none; with ``cells`` (cell ids) only those cells' files. A file that cannot be read
    as Parquet, or that no longer matches the hash in its cell's manifest, is left out and
    passed to ``on_skipped(path, reason)``. Files of different columns are concatenated
    with every column of each (``pandas.read_parquet(out / kind)`` takes the columns of
    one file only)."""
    frames = []
    for path in record_files(out, kind):
        if cells is not None and path.stem not in cells:
            continue
        try:
            content = path.read_bytes()
        except OSError as error:
            _skip(on_skipped, path, f"cannot be read ({error.strerror or error})")
            continue
        expected = _recorded_sha256(Path(out), path)
        if expected is not None and hashlib.sha256(content).hexdigest() != expected:
            _skip(on_skipped, path, "does not match the content hash written with it "
                                    "(edited or corrupt)")
            continue
        try:
            parquet = pq.ParquetFile(pa.BufferReader(content))
            names = parquet.schema_arrow.names
            wanted = None if columns is None else [
                n for n in names if n in columns or n.startswith(tuple(prefixes))]
            frames.append(parquet.read(columns=wanted).to_pandas())
        except (pa.ArrowException, OSError, ValueError) as error:
            _skip(on_skipped, path, f"is not a readable Parquet file "
                                    f"({type(error).__name__}: {error})")
    if not frames:
        return None
    return pd.concat(frames, ignore_index=True) if len(frames) > 1 else frames[0]


def _skip(on_skipped: Callable[[Path, str], None] | None, path: Path, reason: str) -> None:
    if on_skipped is not None:
        on_skipped(path, reason)


def _recorded_sha256(out: Path, path: Path) -> str | None:
    """The hash the cell's manifest holds for record ``path`` (None: no manifest, e.g.
    a cell still running, or the file is not listed)."""
    relative = path.relative_to(out)
    manifest = out / MANIFESTS / relative.parent.name / f"{path.stem}.json"
    try:
        return read_manifest(manifest).sha256_of(relative.as_posix())
    except (FileNotFoundError, ManifestError):
        return None
