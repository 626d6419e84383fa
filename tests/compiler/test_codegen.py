"""Generated C: the first build of a library says so on stderr, a cached one is silent."""

import re

import casadi

from stlmission.compiler.vehicles.codegen import compiled_library

FLAGS = ("-shared", "-fPIC", "-O0")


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
    assert all(line.startswith("stlmission: still compiling ") for line in lines[2:])
    assert casadi.external("square", str(library))(3.0) == 9.0

    assert compiled_library("square", _square, "square-v1", "planner", FLAGS) == library
    assert capsys.readouterr().err == ""


def test_a_long_build_says_it_is_still_compiling(tmp_path, monkeypatch, capsys):
    import time

    monkeypatch.setenv("STLMISSION_CACHE", str(tmp_path))
    monkeypatch.delenv("STLMISSION_NO_COMPILE", raising=False)
    monkeypatch.setattr("stlmission.compiler.vehicles.codegen.PROGRESS_PERIOD", 0.02)

    def slow_square() -> list[casadi.Function]:
        time.sleep(0.3)  # stands for the derivatives' construction
        return _square()

    assert compiled_library("square", slow_square, "square-v2", "replanner", FLAGS)
    lines = capsys.readouterr().err.splitlines()
    assert lines[0].startswith("stlmission: compiling the recovery problem (once per machine")
    assert re.fullmatch(r"stlmission: still compiling the recovery problem \(\d+ s\)",
                        lines[1])
    assert lines[-1].startswith("stlmission: compiled the recovery problem in ")
