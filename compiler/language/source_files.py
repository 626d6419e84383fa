"""Reading a mission or included file: a regular file of UTF-8 text within the size
limit, else a `MissionFileError` that says which of these it is not."""

from __future__ import annotations

import os
import stat
from pathlib import Path

from stlmission.compiler.language.errors import MissionFileError, SourceSpan
from stlmission.compiler.language.limits import MAX_FILE_BYTES


def read_source(path: Path, shown: str, at: SourceSpan | None = None) -> str:
    """The text of the file ``path`` (``shown`` is how the user wrote it); errors about
    the file as a whole are reported at ``at`` (an `include` line), errors in its bytes at
    their own line and column. A UTF-8 byte order mark is dropped."""
    check_regular_file(path, shown, at)
    try:
        with open(path, "rb") as handle:
            raw = handle.read(MAX_FILE_BYTES + 1)
    except OSError as error:
        raise MissionFileError(at, f"cannot read '{shown}': {error.strerror}") from None
    if len(raw) > MAX_FILE_BYTES:  # it grew since the stat
        raise MissionFileError(at, _too_large(shown, len(raw)))
    return decode_source(raw, str(path))


def check_regular_file(path: Path, shown: str, at: SourceSpan | None = None,
                       what: str = "a mission file") -> None:
    """An error at ``at`` unless ``path`` is a regular file of at most `MAX_FILE_BYTES`
    (not a directory, a device such as /dev/zero, or a pipe, which would never end)."""
    try:
        info = os.stat(path)
    except (OSError, ValueError) as error:  # ValueError: a NUL byte in the path
        reason = getattr(error, "strerror", None) or "not a valid path"
        raise MissionFileError(at, f"cannot read '{shown}': {reason}") from None
    if stat.S_ISDIR(info.st_mode):
        raise MissionFileError(at, f"'{shown}' is a directory, not {what}")
    if not stat.S_ISREG(info.st_mode):
        raise MissionFileError(at, f"'{shown}' is not a regular file (a device or a pipe)")
    if info.st_size > MAX_FILE_BYTES:
        raise MissionFileError(at, _too_large(shown, info.st_size))


def decode_source(raw: bytes, file: str) -> str:
    """UTF-8 bytes to text, else an error at the first byte that is not UTF-8."""
    try:
        return raw.decode("utf-8").removeprefix("\ufeff")
    except UnicodeDecodeError as error:
        line_start = raw.rfind(b"\n", 0, error.start) + 1
        line = raw.count(b"\n", 0, error.start) + 1
        column = len(raw[line_start:error.start].decode("utf-8", errors="replace")) + 1
        raise MissionFileError(
            SourceSpan(file, line, column, line, column + 1),
            f"the file is not UTF-8 text: byte 0x{raw[error.start]:02x} is not part of "
            "a character",
        ) from None


def _too_large(shown: str, size: int) -> str:
    return f"'{shown}' has {size} bytes; a file may have at most {MAX_FILE_BYTES}"
