"""A sweep's cells as tasks on a Dask distributed cluster (`DaskExecutor`)."""

from __future__ import annotations

import threading
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from stlmission.experiments.sweep.cells import Cell
from stlmission.experiments.sweep.worker_process import (
    CellFunction,
    broken_row,
    say,
)

_STOP_TIMEOUT = 300.0  # [s] Ctrl-C on a cluster: the longest wait for the running cells
_POLL = 0.25  # [s] between two questions to the cluster about the running cells
# cells running in this (worker) process, by task key (`_run_tracked`)
_ACTIVE: set[str] = set()
_ACTIVE_LOCK = threading.Lock()


def _run_tracked(function: CellFunction, cell: Cell, key: str) -> dict[str, Any]:
    """Run ``function(cell)`` on a Dask worker, known as running (`_running_keys`) until
    it returns: Dask cannot stop a task that has started, not even a cancelled one."""
    with _ACTIVE_LOCK:
        _ACTIVE.add(key)
    try:
        return function(cell)
    finally:
        with _ACTIVE_LOCK:
            _ACTIVE.discard(key)


def _running_keys(keys: Sequence[str]) -> list[str]:
    """Which of ``keys`` run in this worker process now (run by ``Client.run``)."""
    with _ACTIVE_LOCK:
        return sorted(_ACTIVE.intersection(keys))


def _died(error: Exception) -> str:
    """A cell's row for Dask's ``KilledWorker``: every worker that ran the cell died."""
    attempts = error.args[2] + 1 if len(error.args) > 2 else "every"
    last = getattr(error.args[1], "address", error.args[1]) if len(error.args) > 1 else "?"
    return (f"the worker process died while running this cell, on each of the {attempts} "
            f"workers that ran it (Dask's KilledWorker; the last was {last}, whose log says "
            "why)")


class DaskExecutor:
    """Cells as tasks on a Dask distributed cluster.

    ``address``: an existing scheduler (``tcp://host:8786``); else a `LocalCluster` of
    ``workers`` single-threaded worker processes (``processes=False``: threads in this
    process, for tests). On our own cluster a cell whose worker dies runs once more on
    another worker; after a second death its row says so (`_died`), as on the process
    pool. On a cluster at ``address`` the scheduler's own ``allowed-failures`` applies.

    Every submission gets keys of its own (``cell-<cell id>-<random>``): two sweeps of the
    same config into different folders on one cluster are different tasks (a key that
    Dask still holds would hand the second sweep the first one's result, and the second
    folder would stay empty).

    Ctrl-C (`cancel`): the cells that have not started are dropped. A running task cannot
    be stopped by Dask, and a cell that runs on after the sweep released its output
    folder's lock could write there while a ``--resume`` runs the same cell. So on our
    own `LocalCluster` of processes the worker processes are stopped (as the process pool
    does); on a cluster that is not ours (``address``, or threads) `cancel` says so on the
    terminal and waits for the running cells to finish (their records are complete and
    ``--resume`` skips them), at most ``stop_timeout`` seconds; a second Ctrl-C stops the
    wait. When it stops before they finished, it says which folder they may still write
    into.
    """

    def __init__(self, address: str | None = None, workers: int = 2, processes: bool = True,
                 security: Any = None, stop_timeout: float = _STOP_TIMEOUT,
                 warn: Callable[[str], None] = say):
        import dask
        from distributed import Client, LocalCluster

        self._cluster = None
        self._processes = processes
        if address is None:
            # a cell whose worker dies runs once more, as on the process pool (Dask's
            # default, 3, lets one bad cell take down four workers, and with each the
            # results they held for other cells, which then run again); a worker is
            # given one cell at a time, so a death counts against the cell it ran only
            with dask.config.set({"distributed.scheduler.allowed-failures": 1,
                                  "distributed.scheduler.worker-saturation": 1.0}):
                self._cluster = LocalCluster(n_workers=workers, threads_per_worker=1,
                                             processes=processes, dashboard_address=None)
            self._client = Client(self._cluster)
        else:
            self._client = Client(address, security=security)
        self.workers = max(1, sum(self._client.nthreads().values()))
        self.stop_timeout = stop_timeout
        self._warn = warn
        self._cells: dict[str, Cell] = {}
        self._futures: list[Any] = []

    def submit_all(self, function: CellFunction, cells: Sequence[Cell]) -> list[Any]:
        futures = []
        for cell in cells:
            key = f"cell-{cell.cell_id}-{uuid.uuid4().hex[:16]}"  # readable, and ours alone
            future = self._client.submit(_run_tracked, function, cell, key, key=key,
                                         pure=False, retries=0)
            self._cells[future.key] = cell
            futures.append(future)
        self._futures = futures
        return futures

    def completed(self, handles: list[Any]) -> Iterator[dict[str, Any]]:
        from distributed import as_completed
        from distributed.scheduler import KilledWorker

        for future in as_completed(handles):
            try:
                yield future.result()
            except KilledWorker as error:
                yield broken_row(self._cells[future.key], _died(error))
            except Exception as error:
                yield broken_row(self._cells[future.key], error)
            finally:
                future.release()

    def running(self, handles: list[Any]) -> int:
        return min(sum(1 for f in handles if f.status == "pending"), self.workers)

    def cancel(self) -> None:
        """Drop the cells that have not started; stop or wait for the running ones (see
        the class docstring): when this returns, no cell of this executor writes any more,
        unless the terminal says otherwise."""
        futures, self._futures = self._futures, []
        if not futures:
            return
        keys = [future.key for future in futures]
        self._client.cancel(futures, force=True)
        if self._cluster is not None and self._processes:
            self._client.close()  # our own worker processes: stopping them stops the cells
            self._cluster.close()
            self._cluster = None
            return
        self._wait_for_running(keys)

    def _wait_for_running(self, keys: Sequence[str]) -> None:
        folders = sorted({str(self._cells[key].output) for key in keys if key in self._cells})
        where = ", ".join(folders) or "the output folder"
        deadline = time.monotonic() + self.stop_timeout
        said = False
        quiet = 0  # questions in a row that found none running (a task may be starting)
        try:
            while quiet < 2:
                running = self._running(keys)
                if running is None:
                    self._warn(f"stlmission: warning: cannot ask the cluster which cells of "
                               f"this sweep still run; they may still write into {where}")
                    return
                quiet = 0 if running else quiet + 1
                if running and not said:
                    said = True
                    self._warn(f"stlmission: waiting for {len(running)} running cell(s) to "
                               f"finish on the cluster before releasing {where} (Dask cannot "
                               f"stop a running task; at most {self.stop_timeout:g} s; "
                               f"Ctrl-C again to stop waiting)")
                if running and time.monotonic() > deadline:
                    self._warn(self._still_running(running, where, "after "
                                                   f"{self.stop_timeout:g} s"))
                    return
                time.sleep(_POLL)
        except KeyboardInterrupt:
            running = self._running(keys) or []
            if running:
                self._warn(self._still_running(running, where, "stopped waiting"))
            return
        if said:
            self._warn("stlmission: the running cells finished")

    @staticmethod
    def _still_running(running: Sequence[str], where: str, why: str) -> str:
        return (f"stlmission: warning: {why}: {len(running)} cell(s) still running on the "
                f"cluster may write into {where} after this sweep stopped; let them finish "
                f"before --resume ({', '.join(running)})")

    def _running(self, keys: Sequence[str]) -> list[str] | None:
        """The keys of ``keys`` running on any worker now (None: the cluster did not say)."""
        try:
            answers = self._client.run(_running_keys, list(keys), on_error="return")
        except Exception:
            return None
        return sorted({key for answer in answers.values() if isinstance(answer, list)
                       for key in answer})

    def close(self) -> None:
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def __enter__(self) -> DaskExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

