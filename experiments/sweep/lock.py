"""One sweep per output folder: ``<out>/.stlmission.lock`` holds the pid and host of the
sweep writing there, under an ``fcntl.flock`` that dies with its holder. A second sweep
into the same folder refuses with a sentence naming the holder; a lock file left by a
driver that was killed (its flock is gone) is taken over with a warning."""

from __future__ import annotations

import fcntl
import os
import socket
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from stlmission.experiments.sweep.keys import SweepConfigError

__all__ = ["LOCK_FILE", "OutputFolderBusyError", "output_lock"]

LOCK_FILE = ".stlmission.lock"


class OutputFolderBusyError(SweepConfigError):
    """Another sweep is writing into the same output folder."""

    def __init__(self, message: str):
        super().__init__(None, message)


@contextmanager
def output_lock(out: Path, warn: Callable[[str], None]) -> Iterator[None]:
    """Hold the output folder's lock while the body runs (see the module docstring).

    Raises:
        OutputFolderBusyError: a live sweep holds it.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / LOCK_FILE
    while True:
        descriptor = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(descriptor) or "one that is starting"
            os.close(descriptor)
            raise OutputFolderBusyError(
                f"another sweep ({holder}) is writing into {out}; wait for it to finish, "
                f"or give this one another --out") from None
        try:  # the file may have been removed by its last holder after we opened it
            same = os.fstat(descriptor).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(descriptor)
    previous = _holder(descriptor)
    if previous:
        warn(f"stlmission: warning: took over the lock of {out} left by {previous}, "
             f"which is no longer running")
    os.ftruncate(descriptor, 0)
    os.pwrite(descriptor, f"pid {os.getpid()} on {socket.gethostname()}\n".encode(), 0)
    try:
        yield
    finally:
        path.unlink(missing_ok=True)
        fcntl.flock(descriptor, fcntl.LOCK_UN)
        os.close(descriptor)


def _holder(descriptor: int) -> str:
    """The lock file's text: ``pid N on HOST`` ("" when empty)."""
    return os.pread(descriptor, 200, 0).decode(errors="replace").strip()
