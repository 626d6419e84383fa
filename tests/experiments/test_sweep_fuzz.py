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
    assert total > 0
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


# ------------------------------------------------------------------------- record files


@pytest.fixture(scope="module")
def finished_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A one-cell sweep's output folder (stand-in planner, real risk and Parquet)."""
    from stlmission.experiments.sweep.config import expand_cells
    from stlmission.experiments.sweep.executors import SerialExecutor
    from stlmission.experiments.sweep.run import run_sweep
    from tests.experiments.test_sweep import write_config

    folder = tmp_path_factory.mktemp("finished")
    cells = expand_cells(load_sweep_config(write_config(
        folder, params='approach = "left"', plan="energy_weight = 0.5", flights=None)))
    run_sweep(cells, Path(cells[0].output), SerialExecutor(), progress=False)
    return Path(cells[0].output)


@st.composite
def damaged_bytes(draw: st.DrawFn, content: bytes) -> bytes:
    """``content`` truncated, with bytes overwritten, or with bytes inserted."""
    kind = draw(st.sampled_from(["truncate", "overwrite", "insert"]))
    at = draw(st.integers(0, len(content) - 1))
    if kind == "truncate":
        return content[:at]
    noise = draw(st.binary(min_size=1, max_size=16))
    if kind == "overwrite":
        return content[:at] + noise + content[at + len(noise):]
    return content[:at] + noise + content[at:]


@settings(max_examples=40, deadline=None, derandomize=True, suppress_health_check=_HEALTH)
@given(data=st.data())
def test_a_damaged_record_file_is_skipped_by_name_or_read(finished_folder: Path,
                                                          tmp_path: Path, data) -> None:
    _check_damaged(finished_folder, tmp_path, data)


@pytest.mark.slow
@settings(max_examples=1000, deadline=None, suppress_health_check=_HEALTH)
@given(data=st.data())
def test_damaged_record_files_many_examples(finished_folder: Path, tmp_path: Path,
                                            data) -> None:
    _check_damaged(finished_folder, tmp_path, data)


def _check_damaged(finished_folder: Path, tmp_path: Path, data) -> None:
    """Without its manifest only the Parquet reader can tell: a damaged file is skipped
    with its name, or (a change in bytes Parquet does not check) read; never an
    exception. With the manifest every change is caught."""
    import shutil

    from stlmission.experiments.sweep import records

    out = tmp_path / "copy"
    shutil.rmtree(out, ignore_errors=True)
    shutil.copytree(finished_folder, out)
    (target,) = (out / "risk").glob("*/*.parquet")
    original = target.read_bytes()
    damaged = data.draw(damaged_bytes(original))
    target.write_bytes(damaged)
    skipped: list[tuple[Path, str]] = []
    frame = records.read_records(out, "risk", on_skipped=lambda p, r: skipped.append((p, r)))
    if damaged != original:
        assert [path for path, _ in skipped] == [target]
        assert frame is None
    shutil.rmtree(out / records.MANIFESTS)
    skipped.clear()
    frame = records.read_records(out, "risk", on_skipped=lambda p, r: skipped.append((p, r)))
    assert (frame is None) == bool(skipped)
    assert [path for path, _ in skipped] in ([], [target])
