"""A finished cell's manifest: a small JSON file, written after every record of the cell,
that lists each record file with the sha256 of its bytes and the cell's status. A cell is
finished when its manifest reads and every file it lists is there with that hash; an
edited, truncated or corrupt record makes the cell unfinished (``--resume`` runs it again
and says why), and the report skips such a file by name."""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from stlmission.experiments.sweep.atomic_write import file_sha256, write_atomically

__all__ = ["Manifest", "ManifestError", "read_manifest", "write_manifest"]


class ManifestError(ValueError):
    """A manifest that cannot be read or is not one; the message is a sentence."""


@dataclass(frozen=True)
class Manifest:
    """A cell's status and its record files: (kind, path relative to the output folder,
    sha256 of the file's bytes)."""

    run_id: str
    status: str
    files: tuple[tuple[str, str, str], ...]

    def problem(self, out: Path) -> str | None:
        """Why the cell's records cannot be trusted (a sentence), or None when every file
        is there with its hash."""
        for kind, relative, digest in self.files:
            path = Path(out) / relative
            try:
                actual = file_sha256(path)
            except FileNotFoundError:
                return f"its {kind} record {path} is missing"
            except OSError as error:
                return f"its {kind} record {path} cannot be read ({error.strerror or error})"
            if actual != digest:
                return (f"its {kind} record {path} does not match the content hash written "
                        f"with it (edited or corrupt)")
        return None

    def sha256_of(self, relative: str) -> str | None:
        """The recorded hash of the file at ``relative`` (None: not listed)."""
        return next((digest for _, path, digest in self.files if path == relative), None)


def write_manifest(manifest: Path, out: Path, run_id: str, status: str,
                   files: Mapping[str, Path]) -> None:
    """Hash every file of ``files`` (kind -> path under ``out``) and write the manifest
    atomically."""
    entries = [{"kind": kind, "file": Path(path).relative_to(out).as_posix(),
                "sha256": file_sha256(Path(path))} for kind, path in files.items()]
    text = json.dumps({"run_id": run_id, "status": status, "files": entries}, indent=1)
    write_atomically(manifest, lambda temporary: temporary.write_text(text))


def read_manifest(manifest: Path) -> Manifest:
    """The manifest at ``manifest``.

    Raises:
        FileNotFoundError: there is none (the cell never finished).
        ManifestError: it cannot be read or is not a manifest.
    """
    try:
        raw = json.loads(Path(manifest).read_text())
        files = tuple((str(e["kind"]), str(e["file"]), str(e["sha256"]))
                      for e in raw["files"])
        return Manifest(str(raw["run_id"]), str(raw["status"]), files)
    except FileNotFoundError:
        raise
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError) as error:
        raise ManifestError(f"its manifest {manifest} cannot be read "
                            f"({type(error).__name__})") from None
