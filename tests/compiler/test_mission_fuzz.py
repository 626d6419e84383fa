"""Fuzzing the front end with mutations of the shipped missions (issue 16).

Random edits of `specs/*.stl`, `specs/examples/*.stl` and `specs/benchmarks/*.stl`
(lines deleted, duplicated or swapped; numbers replaced by 0, -1, 1e309, nan or huge
ones; names replaced; characters or bytes inserted; the text truncated; the formula
nested deep) go through the loading paths of every command (`compile_text`, the bytes
of a file, `stlmission check`). The promise: a compiled mission (whose canonical text
compiles back to it), or a `MissionError` whose span lies inside the text with one plain
sentence; never another exception.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.language.errors import MissionError, MissionErrors
from stlmission.compiler.language.frontend import compile_text
from stlmission.compiler.language.source_files import decode_source
from stlmission.compiler.language.unparse import unparse
from stlmission.experiments.cli.main import main
from tests.support.paths import SPECS

SHIPPED = sorted([*SPECS.glob("*.stl"), *SPECS.glob("examples/*.stl"),
                  *SPECS.glob("benchmarks/*.stl")])
TEXTS = {path: path.read_text() for path in SHIPPED}

NUMBER = re.compile(r"(?<![A-Za-z_0-9.])[0-9]+(\.[0-9]*)?([eE][-+]?[0-9]+)?")
NAME = re.compile(r"[A-Za-z_][A-Za-z_0-9]*")
ODD_NUMBERS = ["0", "-1", "1e309", "nan", "inf", "1e308", "1e-320", "99999999999999999999",
               "1e300", "0.0000001", "-0", "1e6"]
ODD_NAMES = ["x", "spec", "critical", "energy", "robustness", "position", "m", "s", "not",
             "always", "G", "inf", "nan", "_", "a" * 60]
ODD_TEXT = ["(", ")", "[", "]", "{", "}", ",", ":=", "=", "->", "and", "not", "\n", "#", '"',
            "\t", "\x00", "\x01", "\u00e9", "\u202e", "\ufeff", "1e309", "..", "^", "/", "*"]


# --------------------------------------------------------------------------- mutations


@st.composite
def mutation(draw, text: str) -> str:
    """One random edit of ``text``."""
    lines = text.split("\n")
    kind = draw(st.sampled_from(["delete", "duplicate", "swap", "number", "name", "insert",
                                 "truncate", "nest"]))
    where = draw(st.integers(0, max(len(lines) - 1, 0)))
    if kind == "delete" and lines:
        del lines[where]
    elif kind == "duplicate" and lines:
        lines.insert(where, lines[where])
    elif kind == "swap" and lines:
        other = draw(st.integers(0, len(lines) - 1))
        lines[where], lines[other] = lines[other], lines[where]
    elif kind in {"number", "name"}:
        pattern = NUMBER if kind == "number" else NAME
        matches = list(pattern.finditer(text))
        if matches:
            match = draw(st.sampled_from(matches))
            replacement = draw(st.sampled_from(ODD_NUMBERS if kind == "number" else
                                               ODD_NAMES + [m.group() for m in matches[:40]]))
            return text[:match.start()] + replacement + text[match.end():]
    elif kind == "insert":
        at = draw(st.integers(0, len(text)))
        piece = draw(st.one_of(st.sampled_from(ODD_TEXT), st.text(max_size=8)))
        return text[:at] + piece + text[at:]
    elif kind == "truncate":
        return text[:draw(st.integers(0, len(text)))]
    elif kind == "nest":
        levels = draw(st.integers(0, 400))
        operator = draw(st.sampled_from(["not (", "next (", "always[0 s, 0.1 s] (", "("]))
        return re.sub(r"(?m)^spec\s*:=", "spec := " + operator * levels, text, count=1) \
            .replace("\nplan", ")" * levels + "\nplan", 1) if "\nplan" in text else text
    return "\n".join(lines)


@st.composite
def mutated_mission(draw) -> tuple[Path, str]:
    """A shipped mission's path and its text after one to three random edits."""
    path = draw(st.sampled_from(SHIPPED))
    text = TEXTS[path]
    for _ in range(draw(st.integers(1, 3))):
        text = draw(mutation(text))
    return path, text


# --------------------------------------------------------------------------- the promise


def assert_clear(error: MissionError, file: str, text: str) -> None:
    """Each error of ``error`` is one sentence at a place inside its text."""
    for each in error.errors if isinstance(error, MissionErrors) else [error]:
        assert each.message and "\n" not in each.message, repr(each.message)
        assert each.span is not None, str(each)
        lines = (text if each.span.file == file else _file_text(each.span.file)).split("\n")
        assert 1 <= each.span.line <= len(lines), str(each)
        assert 1 <= each.span.column <= len(lines[each.span.line - 1]) + 1, str(each)


def _file_text(file: str) -> str:
    return Path(file).read_bytes().decode("utf-8", errors="replace").removeprefix("\ufeff")


def compiles_or_explains(path: Path, text: str) -> None:
    try:
        mission = compile_text(text, str(path))
    except MissionError as error:
        assert_clear(error, str(path), text)
    else:
        assert isinstance(mission, CompiledMission)
        # what compiles prints back to text that compiles to the same mission
        assert compile_text(unparse(mission.source), str(path)).source == mission.source


FUZZ = settings(deadline=None, max_examples=150, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@FUZZ
@given(mutated_mission())
def test_a_mutated_mission_compiles_or_gives_a_clear_error(case):
    compiles_or_explains(*case)


@FUZZ
@given(st.sampled_from(SHIPPED), st.binary(min_size=1, max_size=6), st.data())
def test_a_mission_file_with_stray_bytes_compiles_or_gives_a_clear_error(path, stray, data):
    raw = TEXTS[path].encode()
    at = data.draw(st.integers(0, len(raw)))
    raw = raw[:at] + stray + raw[at:]
    try:
        text = decode_source(raw, str(path))
    except MissionError as error:
        assert_clear(error, str(path), raw.decode("utf-8", errors="replace"))
        return
    compiles_or_explains(path, text)


@pytest.fixture(scope="module")
def mirror(tmp_path_factory) -> Path:
    """A folder laid out like `specs/` (its vehicle folders linked) for mutated copies."""
    root = tmp_path_factory.mktemp("specs")
    (root / "examples").mkdir()
    (root / "benchmarks").mkdir()
    (root / "vehicles").symlink_to(SPECS / "vehicles")
    (root / "benchmarks" / "vehicles").symlink_to(SPECS / "benchmarks" / "vehicles")
    return root


@settings(deadline=None, max_examples=12, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(case=mutated_mission())
def test_check_on_a_mutated_mission_exits_0_or_2_without_a_traceback(case, mirror, capsys):
    path, text = case
    copy = mirror / path.relative_to(SPECS)
    copy.write_text(text)
    code = main(["check", str(copy)])
    captured = capsys.readouterr()
    assert code in (0, 2)
    assert "Traceback" not in captured.err
    if code == 2:
        assert captured.err.startswith(str(copy)) or "error:" in captured.err.splitlines()[0]


@st.composite
def mutated_handover(draw) -> str:
    text = TEXTS[SPECS / "handover.stl"]
    for _ in range(draw(st.integers(1, 2))):
        text = draw(mutation(text))
    return text


@settings(deadline=None, max_examples=8, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(text=mutated_handover())
def test_robustness_of_a_mutated_handover_exits_0_1_or_2_without_a_traceback(
        text, mirror, capsys):
    copy = mirror / "handover.stl"
    copy.write_text(text)
    code = main(["robustness", str(copy), "--trajectory",
                 str(SPECS / "examples" / "handover_trajectory.csv")])
    captured = capsys.readouterr()
    assert code in (0, 1, 2)
    assert "Traceback" not in captured.err
    assert "nan" not in captured.out.split("\n")[0]


@pytest.mark.slow
@settings(deadline=None, max_examples=3000, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(mutated_mission())
def test_many_mutated_missions_compile_or_give_a_clear_error(case):
    compiles_or_explains(*case)
