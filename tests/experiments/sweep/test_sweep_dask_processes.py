"""A Dask cluster of separate processes gets the same cells: the quick sweep (real
planner, risk analysis and simulator) against ``dask scheduler`` and two ``dask worker``
processes writes the same records as the process pool (times, hosts and cache hits
aside)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pandas as pd
import pytest

from stlmission.experiments.cli.main import main
from stlmission.experiments.sweep.config import expand_cells, load_sweep_config
from stlmission.experiments.sweep.executors import DaskExecutor, ProcessPoolExecutor
from stlmission.experiments.sweep.run import run_sweep
from tests.support.dask_processes import dask_processes
from tests.support.paths import ROOT
from tests.support.sweep_records import comparable_records

QUICK = ROOT / "specs" / "sweeps" / "quick.toml"


@pytest.mark.slow
def test_quick_sweep_on_separate_dask_processes_equals_the_process_pool(
        tmp_path: Path, capsys) -> None:
    config = load_sweep_config(QUICK)
    pool_out, dask_out = tmp_path / "pool", tmp_path / "dask"
    pool_cells = expand_cells(config, pool_out)
    with ProcessPoolExecutor(2) as executor:
        assert run_sweep(pool_cells, pool_out, executor, progress=False).failed == 0
    # the same plans (read from the pool's cache): the cluster runs the same cells
    dask_cells = [replace(cell, plan_cache=pool_cells[0].plan_cache)
                  for cell in expand_cells(config, dask_out)]
    assert [c.cell_id for c in dask_cells] == [c.cell_id for c in pool_cells]
    with dask_processes(2, tmp_path / "cluster") as address:
        with DaskExecutor(address=address) as executor:
            assert executor.workers == 2
            result = run_sweep(dask_cells, dask_out, executor, progress=False)
        assert result.failed == 0
        workers = {row["worker"] for row in result.rows}
        assert len(workers) == 2  # both worker processes ran cells
        # and the CLI's --cluster: every cell finished already, so all are skipped
        code = main(["sweep", str(QUICK), "--out", str(dask_out), "--cluster", address,
                     "--resume", "--no-progress", "--no-report"])
    assert code == 0
    assert f"0 cells run, 0 failed, {len(dask_cells)} skipped" in capsys.readouterr().out
    pool, dask = comparable_records(pool_out), comparable_records(dask_out)
    assert set(pool) == set(dask) and {"runs", "plans", "risk", "flights"} <= set(pool)
    for kind in pool:
        pd.testing.assert_frame_equal(pool[kind], dask[kind], check_like=True, obj=kind)
