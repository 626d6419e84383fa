"""Where sweep cells run: a local process pool, or a Dask distributed cluster.

Both executors share one small interface that `stlmission.experiments.sweep.run.run_sweep`
uses, so the sweep does not care where a cell runs:

* ``submit_all(function, cells) -> handles``: start the cells (as many as there are
  workers at once on the process pool, every cell on a cluster);
* ``completed(handles)``: yield each cell's result (its runs row) as it finishes; a cell
  whose task itself broke (not the cell's own error, which `run_cell` turns into a row)
  gives a row with ``status = "error"``, ``stage = "executor"`` that is not written to
  disk, so ``--resume`` runs it again;
* ``running(handles) -> int``: cells being worked on now;
* ``cancel()``: on Ctrl-C, drop what has not started and stop the workers (on a cluster
  that is not ours: wait for the cells that run, see `DaskExecutor.cancel`);
* ``close()`` (also as a context manager).

`ProcessPoolExecutor` (default) runs each worker process in a ``concurrent.futures`` pool
of its own, with the ``forkserver`` start method (a plain ``fork`` of the threaded driver
does not mix with CasADi; the fork server is single-threaded and preloads the cell code)
and workers that ignore SIGINT, so Ctrl-C reaches only the driver, which then stops them;
workers exit within a second when the driver dies (even of SIGKILL). A worker process
that dies (a segfault in native code, ``os._exit``, the out-of-memory killer) costs only
the cell it was running: that cell runs once more in a fresh worker process, and if that
one dies too, the cell's row says so (exit code or signal, pids); the other workers never
notice. `DaskExecutor` connects to an existing scheduler (``address``) or starts a
`distributed.LocalCluster`. With a remote cluster every worker must see the output folder
and the plan cache at the same paths (a shared file system) and have stlmission installed.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from stlmission.experiments.sweep.cells import Cell
from stlmission.experiments.sweep.dask_executor import DaskExecutor
from stlmission.experiments.sweep.process_pool import ProcessPoolExecutor
from stlmission.experiments.sweep.worker_process import (
    CellFunction,
    broken_row,
)

__all__ = ["DaskExecutor", "ProcessPoolExecutor", "SerialExecutor", "cluster_security",
           "make_executor"]


class SerialExecutor:
    """Run cells one after the other in this process (for debugging and ``--workers 0``)."""

    workers = 1

    def submit_all(self, function: CellFunction, cells: Sequence[Cell]) -> list[Any]:
        self._function = function
        return list(cells)

    def completed(self, handles: list[Any]) -> Iterator[dict[str, Any]]:
        for cell in handles:
            try:
                yield self._function(cell)
            except Exception as error:
                yield broken_row(cell, error)

    def running(self, handles: list[Any]) -> int:
        return 0

    def cancel(self) -> None:
        """Nothing runs in the background."""

    def close(self) -> None:
        """Nothing to release."""

    def __enter__(self) -> SerialExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()




def cluster_security(ca_file: Path, certificate: Path, key: Path | None = None) -> Any:
    """The `distributed.security.Security` of a TLS client: the scheduler's certificate
    authority, this client's certificate and key (PEM files); encryption required."""
    from distributed.security import Security

    return Security(tls_ca_file=str(ca_file), tls_client_cert=str(certificate),
                    tls_client_key=str(key) if key is not None else None,
                    require_encryption=True)


def make_executor(workers: int | None = None, cluster: str | None = None,
                  local_cluster: int | None = None, security: Any = None) -> Any:
    """The executor the CLI options ask for: ``--cluster ADDRESS`` (with ``security``:
    `cluster_security`), ``--local-cluster N`` or (default) a process pool of
    ``--workers N`` (default: the CPU count; 0: serial)."""
    if cluster is not None and local_cluster is not None:
        raise ValueError("--cluster and --local-cluster exclude each other")
    if cluster is not None:
        return DaskExecutor(address=cluster, security=security)
    if local_cluster is not None:
        return DaskExecutor(workers=local_cluster)
    if workers == 0:
        return SerialExecutor()
    return ProcessPoolExecutor(workers or multiprocessing.cpu_count())
