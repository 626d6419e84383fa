"""The records' fixed column types: a column converts whole when it can, value by value
when its values are mixed, and both ways give the documented types and missing values
(strings and ints null, floats NaN)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pyarrow as pa

from stlmission.experiments.sweep.records import _arrow_table


def test_mixed_values_get_the_documented_types() -> None:
    frame = pd.DataFrame({
        "status": ["ok", None, np.nan, 3, True],
        "param_v_max": [0.5, "0.4 m/s", None, 2, "x"],
        "flight": pd.array(["a", None, "b", "c", "d"], dtype="string"),
        "seed": [1, None, 2, 3, 4],
        "cached": [True, None, False, True, np.nan],
        "wall_time": [1, None, "2.5", np.nan, 3.0],
    })
    table = _arrow_table(frame)
    assert table.schema.types == [pa.string(), pa.string(), pa.string(), pa.int64(),
                                  pa.bool_(), pa.float64()]
    assert table["status"].to_pylist() == ["ok", None, None, "3", "True"]
    assert table["param_v_max"].to_pylist() == ["0.5", "0.4 m/s", None, "2", "x"]
    assert table["flight"].to_pylist() == ["a", None, "b", "c", "d"]
    assert table["seed"].to_pylist() == [1, None, 2, 3, 4]
    assert table["cached"].to_pylist() == [True, None, False, True, None]
    times = table["wall_time"].to_pylist()
    assert times[0] == 1.0 and times[2] == 2.5 and times[4] == 3.0
    assert math.isnan(times[1]) and math.isnan(times[3]) and table["wall_time"].null_count == 0


def test_whole_columns_keep_their_values() -> None:
    rows = 2000  # a flight's length
    frame = pd.DataFrame({"run_id": ["c0"] * rows, "seed": np.arange(rows),
                          "cached": np.arange(rows) % 2 == 0,
                          "wall_time": np.linspace(0.0, 1.0, rows),
                          "t": np.linspace(0.0, 17.0, rows)})
    table = _arrow_table(frame)
    assert table.schema.types == [pa.string(), pa.int64(), pa.bool_(), pa.float64(),
                                  pa.float64()]
    back = table.to_pandas()
    assert (back["run_id"] == "c0").all() and back["seed"].tolist() == list(range(rows))
    np.testing.assert_array_equal(back["cached"], frame["cached"])
    np.testing.assert_array_equal(back["wall_time"], frame["wall_time"])
