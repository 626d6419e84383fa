"""A Dask cluster of separate processes on this machine, as a user starts one: ``dask
scheduler`` and N ``dask worker tcp://127.0.0.1:PORT`` (one thread each), on a free
loopback port, stopped (and waited for) when the context ends."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

__all__ = ["dask_processes", "free_port"]

DASK = Path(sys.executable).with_name("dask")  # the CLI of this environment's distributed
START_TIMEOUT = 180.0  # [s] for the scheduler and every worker to come up (a busy machine)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _stop(process: subprocess.Popen) -> None:
    if process.poll() is not None:
        return
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGTERM)  # its own session: the worker's nanny too
    try:
        process.wait(timeout=20)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
        process.wait(timeout=10)


@contextlib.contextmanager
def dask_processes(workers: int, folder: Path) -> Iterator[str]:
    """Start a scheduler and ``workers`` single-threaded workers (logs and scratch space
    in ``folder``); yields the scheduler's address once every worker has joined."""
    from distributed import Client

    folder.mkdir(parents=True, exist_ok=True)
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    environment = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                   "MKL_NUM_THREADS": "1"}
    processes: list[subprocess.Popen] = []

    def start(name: str, arguments: list[str]) -> None:
        log = open(folder / f"{name}.log", "w")  # noqa: SIM115 (closed with the process)
        processes.append(subprocess.Popen(
            [str(DASK), *arguments], stdout=log, stderr=subprocess.STDOUT, env=environment,
            cwd=folder, start_new_session=True))
        log.close()

    try:
        start("scheduler", ["scheduler", "--host", "127.0.0.1", "--port", str(port),
                            "--no-dashboard"])
        for index in range(workers):
            start(f"worker{index}", ["worker", address, "--nthreads", "1",
                                     "--no-dashboard", "--host", "127.0.0.1",
                                     "--local-directory", str(folder / f"w{index}")])
        deadline = time.monotonic() + START_TIMEOUT
        while True:
            try:
                with Client(address, timeout=10) as client:
                    client.wait_for_workers(workers, timeout=max(1.0, deadline -
                                                                 time.monotonic()))
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(1.0)
        yield address
    finally:
        for process in reversed(processes):  # workers first, then the scheduler
            _stop(process)
