"""Where an output will go, checked before the work that produces it (a plan, a flight):
the nearest folder that exists on the way to it, and whether a file can be written there."""

from __future__ import annotations

import tempfile
from pathlib import Path

__all__ = ["cannot_write_in", "nearest_existing"]


def nearest_existing(path: Path) -> Path:
    """``path`` itself if it exists, else its nearest existing parent."""
    existing = path
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    return existing


def cannot_write_in(folder: Path) -> str | None:
    """None when a file can be created in ``folder``, else the system's reason."""
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as error:
        return str(error.strerror or error)
    return None
