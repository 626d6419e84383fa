"""samples.parquet written chunk by chunk (bounded memory for any K), through a
temporary file and a rename so no reader sees half a file; mode 0644 (less the umask)
like the command's other outputs."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from types import TracebackType

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq


def readable_mode() -> int:
    """0666 less the process umask: the mode `open` gives a new file (0644 by default)."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


class SamplesFile:
    """A Parquet file appended one table (row group) at a time; every table must have
    the first one's columns. Use as a context manager: the file appears at ``path`` only
    when the block ends without an exception."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._writer: pq.ParquetWriter | None = None
        self._schema: pa.Schema | None = None
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, name = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        os.close(handle)
        self._temporary = Path(name)

    def write(self, table: pd.DataFrame) -> None:
        """Append ``table``'s rows."""
        arrow = pa.Table.from_pandas(table, schema=self._schema, preserve_index=False)
        if self._writer is None:
            self._schema = arrow.schema
            self._writer = pq.ParquetWriter(self._temporary, self._schema)
        self._writer.write_table(arrow)

    def __enter__(self) -> SamplesFile:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        if self._writer is not None:
            self._writer.close()
        if kind is not None or self._writer is None:
            self._temporary.unlink(missing_ok=True)
            return
        os.chmod(self._temporary, readable_mode())
        os.replace(self._temporary, self.path)
