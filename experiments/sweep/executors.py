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

import concurrent.futures as cf
import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
import uuid
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures.process import BrokenProcessPool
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


def _broken_row(cell: Cell, error: BaseException | str) -> dict[str, Any]:
    text = error if isinstance(error, str) else f"{type(error).__name__}: {error}"
    return {"run_id": cell.cell_id, "status": "error", "stage": "executor", "error": text}


def _say(line: str) -> None:
    """A line on the terminal (stderr), above a progress bar, which stays intact."""
    from tqdm import tqdm

    tqdm.write(line, file=sys.stderr)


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


_RETRIES = 1  # a cell whose worker process died runs this many more times, each in a fresh one
_MANAGER_JOIN = 10.0  # [s] for a broken pool's manager thread to reap its dead worker


class _Batch:
    """The cells of one `ProcessPoolExecutor.submit_all`: those ``waiting`` for a worker,
    and those ``running`` (future -> worker slot, cell, how its earlier workers died)."""

    def __init__(self, function: CellFunction, cells: Sequence[Cell]):
        self.function = function
        self.waiting: deque[Cell] = deque(cells)
        self.running: dict[cf.Future, tuple[int, Cell, tuple[str, ...]]] = {}


class ProcessPoolExecutor:
    """A local pool of ``workers`` processes.

    Each worker process is a ``concurrent.futures`` pool of one (a *slot*) that runs one
    cell at a time, so when a worker dies, ``concurrent.futures`` fails only the future of
    the cell that worker was running (one shared pool would fail every pending cell with
    ``BrokenProcessPool``). The slot gets a fresh pool; the cell runs again there up to
    ``retries`` times (a worker may die of something else than its cell: the out-of-memory
    killer, a kill), then is an error row naming how each worker died. A crash can thus
    never loop: a cell is run at most ``1 + retries`` times. Progress lines (a worker that
    died, the cell run again) go to ``warn``.
    """

    def __init__(self, workers: int = 2, retries: int = _RETRIES,
                 warn: Callable[[str], None] = _say):
        if workers < 1:
            raise ValueError("workers must be >= 1")
        if retries < 0:
            raise ValueError("retries must be >= 0")
        self.workers = workers
        self.retries = retries
        self._warn = warn
        for name in _THREAD_VARIABLES:  # one thread per worker: N workers use N cores
            os.environ.setdefault(name, "1")
        # forkserver: a clean server process (no threads, unlike the driver) imports the
        # cell code once and forks each worker from it, so a worker starts in
        # milliseconds instead of re-importing CasADi, highspy and Pinocchio (~2 s each);
        # one fork server serves every slot, also a slot's fresh pool after a crash
        self._context = multiprocessing.get_context("forkserver")
        self._context.set_forkserver_preload(list(WORKER_PRELOAD))
        # a worker runs many cells (no per-cell process), so a planner cache in the worker
        # (one compiled NLP per mission structure) serves every cell it runs
        self._pools: list[cf.ProcessPoolExecutor | None] = [None] * workers
        self._batch: _Batch | None = None

    def submit_all(self, function: CellFunction, cells: Sequence[Cell]) -> _Batch:
        self._drain()
        batch = self._batch = _Batch(function, cells)
        for slot in range(self.workers):
            if not batch.waiting:
                break
            self._start(batch, slot, batch.waiting.popleft(), ())
        return batch

    def completed(self, handles: _Batch) -> Iterator[dict[str, Any]]:
        batch = handles
        while batch.running:
            done, _ = cf.wait(list(batch.running), return_when=cf.FIRST_COMPLETED)
            for future in sorted(done, key=lambda f: batch.running[f][0]):
                slot, cell, deaths = batch.running.pop(future)
                row = self._outcome(batch, future, slot, cell, deaths)
                if row is None:
                    continue  # the cell runs again in a fresh worker of this slot
                if batch.waiting:  # keep the slot busy before the driver reads the row
                    self._start(batch, slot, batch.waiting.popleft(), ())
                yield row

    def running(self, handles: _Batch) -> int:
        return len(handles.running)

    def _pool(self, slot: int) -> cf.ProcessPoolExecutor:
        pool = self._pools[slot]
        if pool is None:
            pool = self._pools[slot] = cf.ProcessPoolExecutor(
                max_workers=1, mp_context=self._context, initializer=_start_worker,
                initargs=(os.getpid(),))
        return pool

    def _start(self, batch: _Batch, slot: int, cell: Cell, deaths: tuple[str, ...]) -> None:
        try:
            future = self._pool(slot).submit(batch.function, cell)
        except BrokenProcessPool:  # its worker died while idle: the cell never started
            self._retire(slot)
            future = self._pool(slot).submit(batch.function, cell)
        batch.running[future] = (slot, cell, deaths)

    def _outcome(self, batch: _Batch, future: cf.Future, slot: int, cell: Cell,
                 deaths: tuple[str, ...]) -> dict[str, Any] | None:
        """The cell's row, or None when it was started again after its worker died."""
        try:
            return future.result()
        except BrokenProcessPool as error:
            how = self._retire(slot)
            if error.__cause__ is not None:  # the pool broke reading the worker's result
                how += f"; {str(error.__cause__).strip().splitlines()[-1]}"
            deaths = (*deaths, how)
            if len(deaths) <= self.retries:
                self._warn(f"stlmission: warning: cell {cell.cell_id}: its worker process "
                           f"died ({how}); running the cell again in a fresh worker process")
                self._start(batch, slot, cell, deaths)
                return None
            return _broken_row(cell, _died_words(deaths))
        except Exception as error:  # e.g. a cell that cannot be pickled
            return _broken_row(cell, error)

    def _retire(self, slot: int) -> str:
        """Drop the slot's broken pool (the next cell gets a fresh one); how its worker
        died (exit code or signal, pid)."""
        pool, self._pools[slot] = self._pools[slot], None
        if pool is None:
            return "exit code unknown"
        processes = list((getattr(pool, "_processes", None) or {}).values())
        manager = getattr(pool, "_executor_manager_thread", None)
        if manager is not None:  # it reaps the dead worker (its exit code) and stops
            manager.join(timeout=_MANAGER_JOIN)
        pool.shutdown(wait=False, cancel_futures=True)
        return _exit_words(processes)

    def _drain(self) -> None:
        """Wait for the cells an earlier batch still runs (nobody read their rows)."""
        if self._batch is not None and self._batch.running:
            self._batch.waiting.clear()
            cf.wait(list(self._batch.running))
            for future, (slot, _, _) in self._batch.running.items():
                if not future.cancelled() and isinstance(future.exception(),
                                                         BrokenProcessPool):
                    self._retire(slot)
            self._batch.running.clear()

    def cancel(self) -> None:
        """Cancel queued cells and terminate the workers (their unfinished cells leave
        no complete file and run again on ``--resume``)."""
        if self._batch is not None:  # nobody waits for them: the workers are stopped
            self._batch.waiting.clear()
            self._batch.running.clear()
        pools = [pool for pool in self._pools if pool is not None]
        self._pools = [None] * self.workers
        processes = [process for pool in pools
                     for process in (getattr(pool, "_processes", None) or {}).values()]
        for pool in pools:
            pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            if process.is_alive():
                process.terminate()
        for process in processes:
            process.join(timeout=5)

    def close(self) -> None:
        for pool in self._pools:
            if pool is not None:
                pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> ProcessPoolExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _exit_words(processes: Sequence[Any]) -> str:
    """How a (dead) worker process ended: ``exit code 1, pid 123``, ``killed by signal
    SIGSEGV, pid 123``."""
    if not processes:
        return "exit code unknown"
    process = processes[0]
    code = process.exitcode
    if code is None:
        how = "exit code unknown"
    elif code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = str(-code)
        how = f"killed by signal {name}" + (
            " (the out-of-memory killer or kill -9?)" if -code == signal.SIGKILL else "")
    else:
        how = f"exit code {code}"
    return f"{how}, pid {process.pid}"


def _died_words(deaths: Sequence[str]) -> str:
    """The error of a cell whose worker process died on every try."""
    text = f"the worker process died while running this cell ({deaths[0]})"
    again = list(deaths[1:])
    if len(again) == 1:
        text += f", and again when it ran once more in a fresh worker process ({again[0]})"
    elif again:
        text += (f", and again each of the {len(again)} times it ran in a fresh worker "
                 f"process ({'; '.join(again)})")
    return text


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


class DaskExecutor:
    """Cells as tasks on a Dask distributed cluster.

    ``address``: an existing scheduler (``tcp://host:8786``); else a `LocalCluster` of
    ``workers`` single-threaded worker processes (``processes=False``: threads in this
    process, for tests).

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
                 warn: Callable[[str], None] = _say):
        from distributed import Client, LocalCluster

        self._cluster = None
        self._processes = processes
        if address is None:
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
