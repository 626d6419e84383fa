"""Write a file atomically: into a temporary file in the target's folder, then a rename,
so a reader (or a killed writer) never sees half a file. The file gets the mode an
ordinary ``open`` would give it (0666 minus the umask), not ``mkstemp``'s 0600."""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

__all__ = ["file_sha256", "new_file_mode", "write_atomically"]


def new_file_mode() -> int:
    """The mode ``open(path, "w")`` gives a new file: 0o666 minus the process's umask."""
    try:  # Linux reports the umask without changing it (os.umask would, process-wide)
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return 0o666 & ~int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def write_atomically(path: Path, write: Callable[[Path], None]) -> Path:
    """Call ``write(temporary)``, then rename the temporary file to ``path`` (mode as
    `new_file_mode`); the temporary file is removed whatever happens."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(handle)
    temporary = Path(name)
    try:
        write(temporary)
        os.chmod(temporary, new_file_mode())
        with open(temporary, "rb") as stream:
            os.fsync(stream.fileno())
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)
    return path


def file_sha256(path: Path) -> str:
    """The sha256 of a file's bytes (hex)."""
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
