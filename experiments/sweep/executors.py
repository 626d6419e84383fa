"""Where sweep cells run: a local process pool, or a Dask distributed cluster.

Both executors share one small interface that `stlmission.experiments.sweep.run.run_sweep`
uses, so the sweep does not care where a cell runs:

* ``submit_all(function, cells) -> handles``: start every cell;
* ``completed(handles)``: yield each cell's result (its runs row) as it finishes; a cell
  whose task itself broke (not the cell's own error, which `run_cell` turns into a row)
  gives a row with ``status = "error"`` that is not written to disk, so ``--resume`` runs
  it again;
* ``running(handles) -> int``: cells being worked on now;
* ``cancel()``: on Ctrl-C, drop what has not started and stop the workers;
* ``close()`` (also as a context manager).

`ProcessPoolExecutor` (default) uses ``concurrent.futures`` with the ``forkserver`` start
method (a plain ``fork`` of the threaded driver does not mix with CasADi; the fork server
is single-threaded and preloads the cell code) and workers that ignore SIGINT, so
Ctrl-C reaches only the driver, which then stops them; workers exit within a second when
the driver dies (even of SIGKILL). `DaskExecutor` connects to an
existing scheduler (``address``) or starts a `distributed.LocalCluster`. With a remote
cluster every worker must see the output folder and the plan cache at the same paths
(a shared file system) and have stlmission installed.
"""

from __future__ import annotations

import concurrent.futures as cf
import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from stlmission.experiments.sweep.cells import Cell

__all__ = ["DaskExecutor", "ProcessPoolExecutor", "SerialExecutor", "cluster_security",
           "make_executor"]

CellFunction = Callable[[Cell], dict[str, Any]]
# Thread pools of numerical libraries, limited to one per worker process (inherited by the
# spawned workers; Dask's nanny does the same for its workers).
_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
# Modules the fork server imports once for all workers.
WORKER_PRELOAD = ("stlmission.experiments.sweep.run", "stlmission.experiments.sweep.stages",
                  "stlmission.experiments.risk.analysis", "stlmission.compiler.planning.planner",
                  "stlmission.runtime.simulate")


def _broken_row(cell: Cell, error: BaseException) -> dict[str, Any]:
    return {"run_id": cell.cell_id, "status": "error", "stage": "executor",
            "error": f"{type(error).__name__}: {error}"}


_PR_SET_PDEATHSIG = 1  # prctl(2): the signal a process gets when its parent dies
_WATCH_PERIOD = 0.5  # [s] how often a worker checks that its driver is alive


def _start_worker(driver: int) -> None:
    """A pool worker's first act: ignore Ctrl-C (the driver stops the pool) and die with
    the driver. The worker's parent is the fork server, which exits when the driver
    does; on Linux the kernel then kills the worker (``PR_SET_PDEATHSIG``). A thread
    also checks every `_WATCH_PERIOD` that the parent and the driver are still there, so
    a killed driver never leaves workers writing cells (a cell cut short leaves no
    manifest and runs again on ``--resume``)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = os.getppid()
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):
            pass  # the watchdog below still stops the worker
    if os.getppid() != parent or not _alive(driver):  # died before prctl took effect
        os._exit(1)
    threading.Thread(target=_watch_driver, args=(driver, parent), daemon=True,
                     name="stlmission-driver-watch").start()


def _watch_driver(driver: int, parent: int) -> None:
    while os.getppid() == parent and _alive(driver):
        time.sleep(_WATCH_PERIOD)
    os._exit(1)  # no cleanup: the driver is gone and nobody reads this worker's results


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else (pid reused): not our driver
        return False
    return True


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
                yield _broken_row(cell, error)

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


class ProcessPoolExecutor:
    """A local pool of ``workers`` processes (``concurrent.futures``)."""

    def __init__(self, workers: int = 2):
        if workers < 1:
            raise ValueError("workers must be >= 1")
        self.workers = workers
        for name in _THREAD_VARIABLES:  # one thread per worker: N workers use N cores
            os.environ.setdefault(name, "1")
        # forkserver: a clean server process (no threads, unlike the driver) imports the
        # cell code once and forks each worker from it, so a worker starts in
        # milliseconds instead of re-importing CasADi, highspy and Pinocchio (~2 s each)
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(list(WORKER_PRELOAD))
        # a worker runs many cells (no per-cell process), so a planner cache in the worker
        # (one compiled NLP per mission structure) serves every cell it runs
        self._pool = cf.ProcessPoolExecutor(
            max_workers=workers, mp_context=context, initializer=_start_worker,
            initargs=(os.getpid(),))
        self._cells: dict[cf.Future, Cell] = {}

    def submit_all(self, function: CellFunction, cells: Sequence[Cell]) -> list[cf.Future]:
        futures = []
        for cell in cells:
            future = self._pool.submit(function, cell)
            self._cells[future] = cell
            futures.append(future)
        return futures

    def completed(self, handles: list[cf.Future]) -> Iterator[dict[str, Any]]:
        for future in cf.as_completed(handles):
            try:
                yield future.result()
            except Exception as error:
                yield _broken_row(self._cells[future], error)

    def running(self, handles: list[cf.Future]) -> int:
        return min(sum(1 for f in handles if not f.done()), self.workers)

    def cancel(self) -> None:
        """Cancel queued cells and terminate the workers (their unfinished cells leave
        no complete file and run again on ``--resume``)."""
        processes = list(getattr(self._pool, "_processes", {}).values())
        self._pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            if process.is_alive():
                process.terminate()
        for process in processes:
            process.join(timeout=5)

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> ProcessPoolExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class DaskExecutor:
    """Cells as tasks on a Dask distributed cluster.

    ``address``: an existing scheduler (``tcp://host:8786``); else a `LocalCluster` of
    ``workers`` single-threaded worker processes (``processes=False``: threads in this
    process, for tests).
    """

    def __init__(self, address: str | None = None, workers: int = 2, processes: bool = True,
                 security: Any = None):
        from distributed import Client, LocalCluster

        self._cluster = None
        if address is None:
            self._cluster = LocalCluster(n_workers=workers, threads_per_worker=1,
                                         processes=processes, dashboard_address=None)
            self._client = Client(self._cluster)
        else:
            self._client = Client(address, security=security)
        self.workers = max(1, sum(self._client.nthreads().values()))
        self._cells: dict[str, Cell] = {}
        self._futures: list[Any] = []

    def submit_all(self, function: CellFunction, cells: Sequence[Cell]) -> list[Any]:
        futures = []
        for cell in cells:
            future = self._client.submit(function, cell, key=f"cell-{cell.cell_id}",
                                         pure=False, retries=0)
            self._cells[future.key] = cell
            futures.append(future)
        self._futures = futures
        return futures

    def completed(self, handles: list[Any]) -> Iterator[dict[str, Any]]:
        from distributed import as_completed

        for future in as_completed(handles):
            try:
                yield future.result()
            except Exception as error:
                yield _broken_row(self._cells[future.key], error)
            finally:
                future.release()

    def running(self, handles: list[Any]) -> int:
        return min(sum(1 for f in handles if f.status == "pending"), self.workers)

    def cancel(self) -> None:
        if self._futures:
            self._client.cancel(self._futures, force=True)

    def close(self) -> None:
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()

    def __enter__(self) -> DaskExecutor:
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
