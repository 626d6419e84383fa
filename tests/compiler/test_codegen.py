"""Generated C: the first build of a library says so on stderr, a cached one is silent, and
a build clears what killed builds left."""

import os
import re
import sys
import threading
import time

import casadi

from stlmission.compiler.vehicles.codegen import ABANDONED_AFTER, compiled_library

FLAGS = ("-shared", "-fPIC", "-O0")
PROGRESS_DEADLINE = 120.0  # [s] ends a hang only: the first progress line comes in 0.02 s


def _square() -> list[casadi.Function]:
    x = casadi.SX.sym("x")
    return [casadi.Function("square", [x], [x * x])]


def test_a_first_build_prints_a_line_before_and_its_time_after(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("STLMISSION_CACHE", str(tmp_path))
    monkeypatch.delenv("STLMISSION_NO_COMPILE", raising=False)
    library = compiled_library("square", _square, "square-v1", "planner", FLAGS)
    assert library is not None and library.parent == tmp_path / "planner"
    lines = capsys.readouterr().err.splitlines()
    assert lines[0] == ("stlmission: compiling the vehicle's dynamics (once per machine, "
                        "about a minute) ...")
    assert re.fullmatch(r"stlmission: compiled the vehicle's dynamics in \d+ s "
                        rf"\(cached in {re.escape(str(tmp_path / 'planner'))}\)", lines[-1])
    # a build slower than PROGRESS_PERIOD (15 s; a loaded machine) has progress lines
    assert all(line.startswith("stlmission: still compiling ") for line in lines[1:-1])
    assert casadi.external("square", str(library))(3.0) == 9.0

    assert compiled_library("square", _square, "square-v1", "planner", FLAGS) == library
    assert capsys.readouterr().err == ""


class RecordedStderr:
    """A stand-in for sys.stderr that keeps what is written and sets `progressed` once a
    "still compiling" line is complete; ``slow_after`` [s]: each write of the final
    "compiled" line then takes that long (a slow terminal or pipe)."""

    def __init__(self, slow_after: float = 0.0):
        self.text = ""
        self.progressed = threading.Event()
        self.slow_after = slow_after

    def write(self, text: str) -> int:
        self.text += text
        if re.search(r"still compiling .*\n", self.text):
            self.progressed.set()
        if self.slow_after and text.startswith("stlmission: compiled"):
            time.sleep(self.slow_after)  # releases the GIL: a ticker may write meanwhile
        return len(text)

    def flush(self) -> None:
        pass


def test_a_long_build_says_it_is_still_compiling(tmp_path, monkeypatch):
    monkeypatch.setenv("STLMISSION_CACHE", str(tmp_path))
    monkeypatch.delenv("STLMISSION_NO_COMPILE", raising=False)
    monkeypatch.setattr("stlmission.compiler.vehicles.codegen.PROGRESS_PERIOD", 0.02)
    stderr = RecordedStderr()
    monkeypatch.setattr(sys, "stderr", stderr)

    def slow_square() -> list[casadi.Function]:
        # the derivatives' construction lasts until the ticker has spoken (a sleep of a
        # few periods was not enough on a loaded machine); the deadline only ends a hang
        assert stderr.progressed.wait(PROGRESS_DEADLINE), "no progress line"
        return _square()

    assert compiled_library("square", slow_square, "square-v2", "replanner", FLAGS)
    lines = stderr.text.splitlines()
    assert lines[0].startswith("stlmission: compiling the recovery problem (once per machine")
    assert lines[1:-1]
    for line in lines[1:-1]:
        assert re.fullmatch(r"stlmission: still compiling the recovery problem \(\d+ s\)",
                            line)
    assert lines[-1].startswith("stlmission: compiled the recovery problem in ")


def test_no_progress_line_follows_the_compiled_line(tmp_path, monkeypatch):
    # the ticker stops before the last line is written: with stderr slow to take that
    # line (10 periods), a ticker still running would write after it
    monkeypatch.setenv("STLMISSION_CACHE", str(tmp_path))
    monkeypatch.delenv("STLMISSION_NO_COMPILE", raising=False)
    monkeypatch.setattr("stlmission.compiler.vehicles.codegen.PROGRESS_PERIOD", 0.02)
    stderr = RecordedStderr(slow_after=0.2)
    monkeypatch.setattr(sys, "stderr", stderr)
    assert compiled_library("square", _square, "square-v3", "planner", FLAGS)
    lines = stderr.text.splitlines()
    assert lines[-1].startswith("stlmission: compiled the vehicle's dynamics in ")
    assert sum(line.startswith("stlmission: compiled") for line in lines) == 1


def test_a_build_removes_the_scratch_folders_that_killed_builds_left(tmp_path, monkeypatch):
    """A build killed by SIGKILL or SIGTERM leaves its scratch folder in the cache; the next
    build deletes those untouched for an hour and leaves a running build's alone."""
    monkeypatch.setenv("STLMISSION_CACHE", str(tmp_path))
    monkeypatch.delenv("STLMISSION_NO_COMPILE", raising=False)
    cache = tmp_path / "planner"
    cache.mkdir()
    long_ago = time.time() - 2 * ABANDONED_AFTER
    for name in ("build-old", "tmp7__3uhas", "build-running"):
        (cache / name).mkdir()
        (cache / name / "square.c").write_text("int x;")
    for name in ("build-old", "tmp7__3uhas"):
        os.utime(cache / name, (long_ago, long_ago))
    library = compiled_library("square", _square, "square-v2", "planner", FLAGS)
    assert library is not None
    assert sorted(p.name for p in cache.iterdir()) == ["build-running", library.name]
