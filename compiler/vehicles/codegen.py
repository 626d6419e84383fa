"""Generated C for CasADi functions, compiled once with the system C compiler and cached.

The planner's dynamics derivatives (`dynamics.compiled_with_derivatives`) and the
replanner's recovery problem (`runtime.replanner`) are evaluated by compiled code instead
of CasADi's virtual machine. A library is keyed by a hash of what it computes (the
functions' serialisation, the CasADi version and the compiler flags), built in a scratch
folder and moved into place atomically, so concurrent processes (sweep workers) never load
half a file. Without a working compiler the caller gets None and a warning, and keeps the
uncompiled functions. `compile_enabled` is the one place that decides whether to compile:
the caller's flag, unless ``$STLMISSION_NO_COMPILE`` is set.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import casadi

__all__ = ["NO_COMPILE_VARIABLE", "cache_directory", "compile_enabled", "compiled_library"]

NO_COMPILE_VARIABLE = "STLMISSION_NO_COMPILE"

# What a cache kind's library computes, for the one line a first (slow) build prints.
PROGRESS_PERIOD = 15.0  # [s] between the "still compiling" lines of a build

BUILT_FOR = {"planner": "the vehicle's dynamics", "replanner": "the recovery problem"}
# a build's scratch folder older than this was left by a killed process (a build takes
# minutes at most; SIGKILL or SIGTERM skip the folder's clean-up)
ABANDONED_AFTER = 3600.0  # [s]
SCRATCH_PREFIX = "build-"


def compile_enabled(requested: bool = True) -> bool:
    """Whether to compile generated C: ``requested`` (the caller's option, e.g.
    ``PlannerOptions.compile`` or the runtime config's ``compiled_dynamics``) and
    ``$STLMISSION_NO_COMPILE`` unset or empty."""
    return bool(requested) and not os.environ.get(NO_COMPILE_VARIABLE)


def cache_directory(kind: str) -> Path:
    """``$STLMISSION_CACHE/<kind>``, else ``~/.cache/stlmission/<kind>``."""
    root = os.environ.get("STLMISSION_CACHE")
    base = Path(root) if root else Path.home() / ".cache" / "stlmission"
    return base / kind


@contextlib.contextmanager
def _progress(what: str, started: float) -> Iterator[None]:
    """A line on stderr every `PROGRESS_PERIOD` seconds while the block runs."""
    done = threading.Event()

    def tick() -> None:
        while not done.wait(PROGRESS_PERIOD):
            print(f"stlmission: still compiling {what} "
                  f"({time.perf_counter() - started:.0f} s)", file=sys.stderr, flush=True)

    ticker = threading.Thread(target=tick, name="compile-progress", daemon=True)
    ticker.start()
    try:
        yield
    finally:
        done.set()
        ticker.join()


def compiled_library(name: str, functions: Callable[[], Sequence[casadi.Function]],
                     key: str, kind: str, flags: Sequence[str], *,
                     enabled: bool = True) -> Path | None:
    """The shared library of ``functions()`` (built only when not cached; the callable
    defers costly derivative construction), cached under `cache_directory` ``kind`` by
    ``key``; None with a warning when it cannot be built. A build prints one line to
    stderr before, one every `PROGRESS_PERIOD` while it runs and one with its time [s]
    after. ``$CC`` names the compiler (gcc).
    None without a warning when `compile_enabled` ``(enabled)`` is false."""
    if not compile_enabled(enabled):
        return None
    digest = hashlib.sha256(
        (key + casadi.__version__ + " ".join(flags)).encode()).hexdigest()[:16]
    directory = cache_directory(kind)
    library = directory / f"{name}_{digest}.so"
    if library.exists():
        return library
    what = BUILT_FOR.get(kind, name)
    # a build takes about a minute: say so, or the first `plan` on a machine looks hung
    print(f"stlmission: compiling {what} (once per machine, about a minute) ...",
          file=sys.stderr, flush=True)
    started = time.perf_counter()
    with _progress(what, started):
        built = _build(name, functions, flags, directory, library)
    # after the ticker has stopped: no "still compiling" line can follow this one
    if built is not None:
        print(f"stlmission: compiled {what} in {time.perf_counter() - started:.0f} s "
              f"(cached in {directory})", file=sys.stderr, flush=True)
    return built


def remove_abandoned_builds(directory: Path, now: float | None = None) -> list[Path]:
    """Delete the scratch folders in ``directory`` that a killed build left behind (not
    modified for `ABANDONED_AFTER` seconds before ``now``, a Unix time; default the current
    time); the folders deleted. Folders named ``tmp*`` are those of builds before 0.3.3."""
    now = time.time() if now is None else now
    removed = []
    for folder in [*directory.glob(f"{SCRATCH_PREFIX}*"), *directory.glob("tmp*")]:
        try:
            abandoned = folder.is_dir() and now - folder.stat().st_mtime > ABANDONED_AFTER
        except OSError:  # removed meanwhile by another process
            continue
        if abandoned:
            shutil.rmtree(folder, ignore_errors=True)
            removed.append(folder)
    return removed


def _build(name: str, functions: Callable[[], Sequence[casadi.Function]],
           flags: Sequence[str], directory: Path, library: Path) -> Path | None:
    """Generate, compile and move the library into place (`compiled_library`)."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
        remove_abandoned_builds(directory)
        with tempfile.TemporaryDirectory(prefix=SCRATCH_PREFIX, dir=directory) as scratch:
            generator = casadi.CodeGenerator(f"{name}.c")
            for function in functions():
                generator.add(function)
            previous = os.getcwd()
            os.chdir(scratch)  # CodeGenerator writes into the working directory
            try:
                generator.generate()
            finally:
                os.chdir(previous)
            built = Path(scratch) / library.name
            subprocess.run([os.environ.get("CC", "gcc"), *flags, str(Path(scratch) / f"{name}.c"),
                            "-o", str(built)], check=True, capture_output=True)
            os.replace(built, library)  # atomic: a concurrent process never sees half
        return library
    except (OSError, subprocess.CalledProcessError, RuntimeError) as error:
        warnings.warn(f"{name} not compiled ({error}); using CasADi's virtual machine, which "
                      "is slower", RuntimeWarning, stacklevel=4)
        return None
