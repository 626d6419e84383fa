"""Random mutations of the shipped trajectory through `stlmission robustness`: a clear
error (exit 2, one `stlmission: error:` line) or a correct result (exit 0/1 with a finite
robustness), never a traceback, an internal error or a printed nan."""

import contextlib
import io
import math
import re
import tempfile
import warnings
from pathlib import Path

import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pyarrow.lib import ArrowException

from stlmission.experiments.cli.main import main
from tests.support.paths import SPECS

HANDOVER = SPECS / "handover.stl"
FLIGHT = SPECS / "examples" / "handover_trajectory.csv"
LINES = FLIGHT.read_text().splitlines()
HEADER, ROWS = LINES[0], LINES[1:]
COLUMNS = HEADER.split(",")

CELLS = st.sampled_from(["nan", "inf", "-inf", "NaN", "1e308", "-1e308", "1e309", "abc",
                         "", "0x10", "1,2", '"', "true", "1e-320", "-0", "  7 "])
SCORE = re.compile(r"robustness (\S+)  \((satisfied|VIOLATED)\)")


@st.composite
def row_mutation(draw, rows: list[str]) -> list[str]:
    kind = draw(st.sampled_from(["drop", "shuffle", "duplicate", "swap", "keep"]))
    rows = list(rows)
    if kind == "drop" and rows:
        start = draw(st.integers(0, len(rows) - 1))
        del rows[start:start + draw(st.integers(1, 60))]
    elif kind == "shuffle":
        rows = draw(st.permutations(rows))
    elif kind == "duplicate" and rows:
        index = draw(st.integers(0, len(rows) - 1))
        rows.insert(index, rows[index])
    elif kind == "swap" and len(rows) > 1:
        i, j = draw(st.integers(0, len(rows) - 1)), draw(st.integers(0, len(rows) - 1))
        rows[i], rows[j] = rows[j], rows[i]
    return rows


@st.composite
def cell_mutation(draw, rows: list[str]) -> list[str]:
    rows = list(rows)
    for _ in range(draw(st.integers(0, 3))):
        if not rows:
            break
        r = draw(st.integers(0, len(rows) - 1))
        cells = rows[r].split(",")
        c = draw(st.integers(0, len(cells) - 1))
        cells[c] = draw(CELLS)
        rows[r] = ",".join(cells)
    return rows


@st.composite
def header_mutation(draw) -> str:
    kind = draw(st.sampled_from(["keep", "rename", "drop", "garbage", "duplicate"]))
    columns = list(COLUMNS)
    index = draw(st.integers(0, len(columns) - 1))
    if kind == "rename":
        columns[index] = draw(st.sampled_from(["T", "time", "p_X", "", "x", "t "]))
    elif kind == "drop":
        del columns[index]
    elif kind == "garbage":
        return draw(st.text(min_size=0, max_size=30))
    elif kind == "duplicate":
        columns[index] = columns[(index + 1) % len(columns)]
    return ",".join(columns)


@st.composite
def trajectory_bytes(draw) -> bytes:
    rows = draw(cell_mutation(draw(row_mutation(ROWS))))
    text = "\n".join([draw(header_mutation()), *rows]) + "\n"
    data = text.encode()
    if draw(st.booleans()):  # truncated, or binary bytes spliced in
        cut = draw(st.integers(0, len(data)))
        tail = draw(st.sampled_from([b"", b"\x00\xff\xfe", bytes(range(256)), b"\r\n\r"]))
        data = data[:cut] + tail + (data[cut:] if draw(st.booleans()) else b"")
    return data


def run_robustness(path: Path) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["robustness", str(HANDOVER), "--trajectory", str(path)])
    return code, out.getvalue(), err.getvalue()


def assert_clear_error_or_correct_result(data: bytes, suffix: str = ".csv") -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / f"mutated{suffix}"
        path.write_bytes(data)
        code, out, err = run_robustness(path)
    assert "Traceback" not in out + err
    assert code in (0, 1, 2), (code, err)
    if code == 2:
        assert out == ""
        assert len(err.splitlines()) == 1 and err.startswith("stlmission: error: "), err
        return
    first = out.splitlines()[0]
    match = SCORE.fullmatch(first)
    assert match, first
    value = float(match.group(1))
    assert math.isfinite(value)
    assert (value > 0) == (code == 0) == (match.group(2) == "satisfied")
    assert "nan" not in out.lower() and "inf" not in out.lower()
    assert all(line.startswith("stlmission: note: ") for line in err.splitlines()), err


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(trajectory_bytes())
def test_a_mutated_trajectory_gets_a_clear_error_or_a_correct_result(data):
    assert_clear_error_or_correct_result(data)


@pytest.mark.slow
@settings(max_examples=1500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(trajectory_bytes())
def test_many_mutated_trajectories_get_a_clear_error_or_a_correct_result(data):
    assert_clear_error_or_correct_result(data)


@settings(max_examples=15, deadline=None)
@given(st.binary(max_size=300), st.sampled_from([".csv", ".parquet"]))
def test_arbitrary_bytes_are_a_clear_error(data, suffix):
    assert_clear_error_or_correct_result(data, suffix)


DTYPES = st.sampled_from(["keep", "float32", "str", "category", "bool", "Int64", "object",
                          "timedelta", "datetime"])


@st.composite
def trajectory_table(draw) -> pd.DataFrame:
    """A mutated table as Parquet carries it: the CSV mutations plus column types."""
    rows = draw(cell_mutation(draw(row_mutation(ROWS))))
    try:
        table = pd.read_csv(io.StringIO("\n".join([draw(header_mutation()), *rows])))
    except (ValueError, pd.errors.ParserError):
        table = pd.read_csv(FLIGHT)
    for _ in range(draw(st.integers(0, 2))):
        if table.columns.empty:
            break
        column = draw(st.sampled_from(list(table.columns)))
        dtype = draw(DTYPES)
        with contextlib.suppress(ValueError, TypeError, OverflowError), \
                warnings.catch_warnings():
            warnings.simplefilter("ignore")  # pandas' conversion warnings: not under test
            if dtype == "timedelta":
                table[column] = pd.to_timedelta(table[column], unit="s")
            elif dtype == "datetime":
                table[column] = pd.to_datetime(table[column], unit="s")
            elif dtype != "keep":
                table[column] = table[column].astype(dtype)
    return table


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(trajectory_table())
def test_a_mutated_parquet_trajectory_gets_a_clear_error_or_a_correct_result(table):
    buffer = io.BytesIO()
    try:
        with warnings.catch_warnings():  # pandas on odd column names: not under test
            warnings.simplefilter("ignore")
            table.to_parquet(buffer)
    except (ValueError, TypeError, ArrowException):  # a table Parquet cannot hold
        return
    assert_clear_error_or_correct_result(buffer.getvalue(), ".parquet")
