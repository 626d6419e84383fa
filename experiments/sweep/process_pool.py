"""The local process pool of a sweep: one ``concurrent.futures`` pool per worker process
(a slot), so that a worker that dies costs only the cell it ran (`ProcessPoolExecutor`)."""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import signal
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from stlmission.experiments.sweep.cells import Cell
from stlmission.experiments.sweep.worker_process import (
    THREAD_VARIABLES,
    WORKER_PRELOAD,
    CellFunction,
    broken_row,
    say,
    start_worker,
)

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
                 warn: Callable[[str], None] = say):
        if workers < 1:
            raise ValueError("workers must be >= 1")
        if retries < 0:
            raise ValueError("retries must be >= 0")
        self.workers = workers
        self.retries = retries
        self._warn = warn
        for name in THREAD_VARIABLES:  # one thread per worker: N workers use N cores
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
                max_workers=1, mp_context=self._context, initializer=start_worker,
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
            return broken_row(cell, _died_words(deaths))
        except Exception as error:  # e.g. a cell that cannot be pickled
            return broken_row(cell, error)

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

