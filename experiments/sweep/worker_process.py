"""What every sweep worker process shares: the cell function's type, the row of a cell
whose worker broke, a terminal line above the progress bar, and a pool worker's start
(it ignores Ctrl-C and dies with the driver)."""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

from stlmission.experiments.sweep.cells import Cell

CellFunction = Callable[[Cell], dict[str, Any]]
# Thread pools of numerical libraries, limited to one per worker process (inherited by the
# spawned workers; Dask's nanny does the same for its workers).
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
# Modules the fork server imports once for all workers.
WORKER_PRELOAD = ("stlmission.experiments.sweep.run", "stlmission.experiments.sweep.stages",
                  "stlmission.experiments.risk.analysis", "stlmission.compiler.planning.planner",
                  "stlmission.runtime.simulate")


def broken_row(cell: Cell, error: BaseException | str) -> dict[str, Any]:
    text = error if isinstance(error, str) else f"{type(error).__name__}: {error}"
    return {"run_id": cell.cell_id, "status": "error", "stage": "executor", "error": text}


def say(line: str) -> None:
    """A line on the terminal (stderr), above a progress bar, which stays intact."""
    from tqdm import tqdm

    tqdm.write(line, file=sys.stderr)


_PR_SET_PDEATHSIG = 1  # prctl(2): the signal a process gets when its parent dies
_WATCH_PERIOD = 0.5  # [s] how often a worker checks that its driver is alive


def start_worker(driver: int) -> None:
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

