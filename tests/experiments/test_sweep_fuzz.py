"""Fuzz the sweep config's loading path: random mutations of the shipped
``specs/sweeps/*.toml`` (values -> nan, inf, huge, negative, strings, arrays, tables,
dates; keys dropped, duplicated or renamed; lines swapped; the text truncated) go through
`load_sweep_config`, the cell count and expansion, and ``stlmission sweep --dry-run``.
Each must give a `SweepConfigError` that is a located sentence, or a valid config whose
dry run succeeds: never another exception, never a traceback.

The default run is derandomized and small (a few seconds); the slow variant explores
many more examples.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stlmission.experiments.cli.main import main
from stlmission.experiments.sweep.config import (
    SweepConfigError,
    count_cells,
    iter_cells,
    load_sweep_config,
)
from tests.support.paths import ROOT

SHIPPED = sorted((ROOT / "specs" / "sweeps").glob("*.toml"))

# values a user (or a slip of the keyboard) may put anywhere
_VALUES = st.sampled_from([
    "nan", "inf", "-inf", "1e308", "-1", "0", "-0.5", "9223372036854775807", "1000000000",
    '"text"', '""', "[]", '[1, "a"]', "[[1, 2], [3]]", "{}", "{a = 1}", "true",
    "1979-05-27", "07:32:00", '"../nowhere.stl"', '["../handover.stl", 3]',
    '{start = 0, count = 100000000}', '{start = -5, count = 2}', '"left"', "0.7",
    '[{kind = "gust", runs = 0}]', '[{kind = "hail"}]', '"paper"', '"declared"',
    '"x.py:Nothing"', '"no.module:X"',
])


def _absolute(text: str) -> str:
    """The shipped configs' relative paths, made absolute (the mutated copy lives in a
    temporary folder)."""
    return text.replace('"../', f'"{ROOT}/specs/')


@st.composite
def mutated_config(draw: st.DrawFn) -> str:
    """A shipped config with one to three random mutations."""
    lines = _absolute(draw(st.sampled_from(SHIPPED)).read_text()).splitlines()
    for _ in range(draw(st.integers(1, 3))):
        keyed = [i for i, line in enumerate(lines) if "=" in line and not
                 line.lstrip().startswith("#")] or [0]
        index = draw(st.sampled_from(keyed))
        line = lines[index] if lines else ""
        key, _, _ = line.partition("=")
        kind = draw(st.sampled_from(["value", "drop", "duplicate", "rename", "swap",
                                     "truncate", "header", "raw"]))
        if kind == "value" and lines:
            lines[index] = f"{key.strip() or 'x'} = {draw(_VALUES)}"
        elif kind == "drop" and lines:
            del lines[index]
        elif kind == "duplicate" and lines:
            lines.insert(index, line)
        elif kind == "rename" and lines:
            name = draw(st.sampled_from(["sample", "seed", "mision", "levels", "zzz", "w"]))
            lines[index] = f"{name} = {line.partition('=')[2].strip() or 1}"
        elif kind == "swap" and len(lines) > 1:
            other = draw(st.integers(0, len(lines) - 1))
            lines[index], lines[other] = lines[other], lines[index]
        elif kind == "header":
            lines.insert(index, draw(st.sampled_from(
                ["[params]", "[[zip]]", "[plan]", "[risk]", "[flights]", "[sweep]",
                 "[extra]", "[[params]]", "[risk.levels]"])))
        elif kind == "raw":
            lines.insert(index, draw(st.text(
                alphabet=st.characters(codec="utf-8", exclude_categories=["Cs"]),
                max_size=30)))
        elif kind == "truncate":
            text = "\n".join(lines)
            lines = text[:draw(st.integers(0, len(text)))].splitlines()
    return "\n".join(lines) + "\n"


def _check(tmp_path: Path, text: str, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "fuzzed.toml"
    path.write_text(text)
    try:
        config = load_sweep_config(path)
    except SweepConfigError as error:
        assert error.span is not None and error.span.file == str(path)
        assert len(error.message) > 10 and "\n" not in error.message, error.message
        assert main(["sweep", str(path), "--dry-run"]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"{path}:{error.span.line}:") and "Traceback" not in err
        return
    total = count_cells(config)
    assert 0 < total
    first = list(itertools.islice(iter_cells(config, tmp_path / "out"), 5))
    assert len(first) == min(5, total)
    assert main(["sweep", str(path), "--dry-run", "--out", str(tmp_path / "out")]) == 0
    captured = capsys.readouterr()
    assert f"{total} cells" in captured.out and "Traceback" not in captured.err
    assert not (tmp_path / "out").exists()  # a dry run writes nothing


_HEALTH = [HealthCheck.function_scoped_fixture, HealthCheck.too_slow]


@settings(max_examples=150, deadline=None, derandomize=True, suppress_health_check=_HEALTH)
@given(text=mutated_config())
def test_mutated_configs_give_a_clear_error_or_a_valid_config(tmp_path: Path, capsys,
                                                              text: str) -> None:
    _check(tmp_path, text, capsys)


@pytest.mark.slow
@settings(max_examples=2000, deadline=None, suppress_health_check=_HEALTH)
@given(text=mutated_config())
def test_mutated_configs_many_examples(tmp_path: Path, capsys, text: str) -> None:
    _check(tmp_path, text, capsys)
