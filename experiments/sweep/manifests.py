"""A finished cell's manifest: a small JSON file, written after every record of the cell,
that lists each record file with the sha256 of its bytes and the cell's status. A cell is
finished when its manifest reads and every file it lists is there with that hash; an
edited, truncated or corrupt record makes the cell unfinished (``--resume`` runs it again
and says why), and the report skips such a file by name.

The sweep's own manifest (``out/sweep.json``, `SweepManifest`), written as a sweep starts,
names the config it runs (sweep name, config hash), every cell of it and the start time of
each run of it into the folder (``--resume`` adds one): the report takes those cells'
records only, so the records that earlier configs left in the folder stay out of it."""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from stlmission.experiments.sweep.atomic_write import file_sha256, write_atomically

__all__ = ["SWEEP_MANIFEST", "Manifest", "ManifestError", "SweepManifest", "read_manifest",
           "read_sweep_manifest", "write_manifest", "write_sweep_manifest"]

SWEEP_MANIFEST = "sweep.json"  # the sweep's own manifest, in the output folder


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


@dataclass(frozen=True)
class SweepManifest:
    """What the last sweep into a folder runs: its ``sweep`` name and ``config_hash``,
    the ids of all its ``cells`` (finished in this session or an earlier one), and the
    start time (ISO 8601) of each of its ``sessions`` (a run, then every ``--resume``)."""

    sweep: str
    config_hash: str
    cells: frozenset[str]
    sessions: tuple[str, ...]


def write_sweep_manifest(out: Path, sweep: str, config_hash: str, cells: Iterable[str],
                         started_at: str, resume: bool) -> SweepManifest:
    """Write ``out/sweep.json`` atomically for a run starting at ``started_at``: with
    ``resume`` the sessions of the manifest already there (if it reads) come first."""
    path = Path(out) / SWEEP_MANIFEST
    sessions: tuple[str, ...] = ()
    if resume:
        try:
            sessions = read_sweep_manifest(Path(out)).sessions
        except (FileNotFoundError, ManifestError):
            sessions = ()
    ordered = list(dict.fromkeys(cells))
    manifest = SweepManifest(sweep, config_hash, frozenset(ordered), (*sessions, started_at))
    text = json.dumps({"sweep": sweep, "config_hash": config_hash,
                       "sessions": list(manifest.sessions), "cells": ordered}, indent=1)
    write_atomically(path, lambda temporary: temporary.write_text(text))
    return manifest


def read_sweep_manifest(out: Path) -> SweepManifest:
    """The sweep manifest of folder ``out``.

    Raises:
        FileNotFoundError: there is none (a folder of a sweep older than the manifest).
        ManifestError: it cannot be read or is not one.
    """
    path = Path(out) / SWEEP_MANIFEST
    try:
        raw = json.loads(path.read_text())
        cells = raw["cells"]
        sessions = raw["sessions"]
        if not isinstance(cells, list) or not isinstance(sessions, list):
            raise TypeError
        return SweepManifest(str(raw["sweep"]), str(raw["config_hash"]),
                             frozenset(str(c) for c in cells), tuple(str(s) for s in sessions))
    except FileNotFoundError:
        raise
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError) as error:
        raise ManifestError(f"the sweep manifest {path} cannot be read "
                            f"({type(error).__name__})") from None
