"""The executors under faults: a worker process that dies costs only its own cell (the
process pool and our own Dask LocalCluster), two sweeps of one config on one Dask cluster
are different tasks, and Ctrl-C on a cluster releases the output folder only when no cell
of the sweep runs.

The planner is the dying stand-in of ``tests/support/crashing_stages.py`` (on top of
``tests/support/sweep_standins.py``); the process pool, the Dask cluster (a
``LocalCluster`` of worker processes), the plan cache, Parquet and the manifests are real.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import psutil
import pytest

from stlmission.experiments.cli.main import main
from stlmission.experiments.sweep import records
from stlmission.experiments.sweep.config import expand_cells, load_sweep_config
from stlmission.experiments.sweep.executors import DaskExecutor, ProcessPoolExecutor
from stlmission.experiments.sweep.lock import LOCK_FILE
from stlmission.experiments.sweep.run import run_cell, run_sweep
from tests.experiments.test_sweep import STANDINS, write_config
from tests.support.crashing_stages import DIED_EXIT_CODE
from tests.support.paths import ROOT

CRASHING = ROOT / "tests" / "support" / "crashing_stages.py"
WEIGHTS = "energy_weight = [0.0, 0.25, 0.5, 0.75]"
WAIT = 120.0  # [s] the longest wait for an event (a cell started) on a busy machine


def _config(tmp_path: Path, plan: str, name: str = "t") -> Path:
    path = write_config(tmp_path, name=name, params='approach = "left"', plan=plan,
                        flights=None, risk="samples = 50\nposition_variances = [0.125]")
    path.write_text(path.read_text().replace(f"{STANDINS}:StandInStages",
                                             f"{CRASHING}:CrashingStages"))
    return path


def _wait_for(condition, what: str) -> None:
    deadline = time.monotonic() + WAIT
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


def _manifests(out: Path) -> int:
    return len(list((out / records.MANIFESTS).glob("*/*.json")))


# -------------------------------------------------------------------------- process pool


@pytest.mark.parametrize(("how", "words"), [
    ("exit", f"exit code {DIED_EXIT_CODE}"),
    ("kill", "killed by signal SIGKILL"),
])
def test_a_dead_worker_costs_only_its_own_cell(tmp_path: Path, capsys, how: str,
                                               words: str) -> None:
    log = tmp_path / "attempts"
    path = _config(tmp_path, f'{WEIGHTS}\nsleep = 0.3\ndie_at = 0.25\ndie_how = "{how}"\n'
                             f'die_log = "{log}"')
    cells = expand_cells(load_sweep_config(path))
    out = Path(cells[0].output)
    (dying,) = [c for c in cells if c.plan_options_dict["energy_weight"] == 0.25]
    with ProcessPoolExecutor(2) as executor:
        result = run_sweep(cells, out, executor, progress=False)
    rows = {row["run_id"]: row for row in result.rows}
    assert len(result.rows) == 4 and result.failed == 1
    died = rows[dying.cell_id]
    assert (died["status"], died["stage"]) == ("error", "executor")
    assert died["error"].startswith("the worker process died while running this cell (")
    assert words in died["error"] and "again when it ran once more" in died["error"]
    assert len(list(log.iterdir())) == 2  # run once more in a fresh worker, then given up
    for cell in cells:  # the others ran to the end, on their first try
        assert records.cell_state(out, cell).finished == (cell is not dying)
        if cell is not dying:
            assert rows[cell.cell_id]["status"] == "ok"
    err = capsys.readouterr().err
    assert f"cell {dying.cell_id}: its worker process died ({words}" in err
    assert "running the cell again in a fresh worker process" in err


def test_a_cell_whose_worker_died_once_runs_again_and_finishes(tmp_path: Path,
                                                               capsys) -> None:
    log = tmp_path / "attempts"
    path = _config(tmp_path, f'{WEIGHTS}\nsleep = 0.3\ndie_at = 0.5\ndie_once = true\n'
                             f'die_log = "{log}"')
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--workers", "2", "--no-report", "--no-progress"]) == 0
    captured = capsys.readouterr()
    assert "4 cells run, 0 failed, 0 skipped as finished" in captured.out
    assert f"its worker process died (exit code {DIED_EXIT_CODE}, pid " in captured.err
    assert len(list(log.iterdir())) == 2
    assert _manifests(out) == 4
    # and a resume finds every cell finished
    assert main(["sweep", str(path), "--workers", "2", "--no-report", "--no-progress",
                 "--resume"]) == 0
    assert "0 cells run, 0 failed, 4 skipped as finished" in capsys.readouterr().out


# ---------------------------------------------------------------------------------- Dask


@pytest.fixture(scope="module")
def scheduler() -> Iterator[str]:
    """A small LocalCluster of worker processes that the executors connect to by address,
    as to a cluster someone else started."""
    from distributed import LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=None)
    try:
        yield cluster.scheduler_address
    finally:
        cluster.close()


def test_two_sweeps_of_one_config_on_one_cluster_both_write(tmp_path: Path,
                                                            scheduler: str) -> None:
    config = load_sweep_config(_config(tmp_path, "energy_weight = [0.0, 0.5]\nsleep = 0.5"))
    first_out, second_out = tmp_path / "first", tmp_path / "second"
    first_cells, second_cells = expand_cells(config, first_out), expand_cells(config,
                                                                               second_out)
    assert [c.cell_id for c in first_cells] == [c.cell_id for c in second_cells]
    with DaskExecutor(address=scheduler) as first, DaskExecutor(address=scheduler) as second:
        handles = first.submit_all(run_cell, first_cells)  # still held
        result = run_sweep(second_cells, second_out, second, progress=False)
        assert result.failed == 0 and len(result.rows) == 2
        first_rows = list(first.completed(handles))
    assert [row["status"] for row in first_rows] == ["ok", "ok"]
    assert _manifests(first_out) == 2
    assert _manifests(second_out) == 2  # it ran its own cells, not the first sweep's
    for cell in second_cells:
        assert records.cell_state(second_out, cell).finished


def test_ctrl_c_on_a_cluster_releases_the_folder_after_the_running_cell(
        tmp_path: Path, capsys, scheduler: str) -> None:
    started = tmp_path / "started"
    cells = expand_cells(load_sweep_config(_config(
        tmp_path, f'energy_weight = 0.5\nsleep = 4\nstarted = "{started}"')))
    out = Path(cells[0].output)
    observed: dict[str, bool] = {}

    def interrupt() -> None:
        _wait_for(lambda: started.is_dir() and any(started.iterdir()), "the cell to start")
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C while the cell sleeps in its planner

    with DaskExecutor(address=scheduler) as executor:
        thread = threading.Thread(target=interrupt, daemon=True)
        thread.start()
        with pytest.raises(KeyboardInterrupt) as caught:
            run_sweep(cells, out, executor, progress=False)
        observed["lock"] = (out / LOCK_FILE).exists()
        # the cell that finished during the wait is counted as saved (the CLI says so)
        observed["saved"] = caught.value.sweep_result.saved
        observed["finished"] = records.cell_state(out, cells[0]).finished
        thread.join()
    assert observed == {"lock": False, "finished": True, "saved": 1}  # nothing runs after
    err = capsys.readouterr().err
    assert f"waiting for 1 running cell(s) to finish on the cluster before releasing {out}" in err
    assert "the running cells finished" in err


def test_ctrl_c_wait_has_a_limit_and_says_where_cells_may_still_write(
        tmp_path: Path, capsys, scheduler: str) -> None:
    started = tmp_path / "started"
    cells = expand_cells(load_sweep_config(_config(
        tmp_path, f'energy_weight = 0.5\nsleep = 4\nstarted = "{started}"')))
    out = Path(cells[0].output)
    with DaskExecutor(address=scheduler, stop_timeout=0.5) as executor:
        executor.submit_all(run_cell, cells)
        _wait_for(lambda: started.is_dir() and any(started.iterdir()), "the cell to start")
        begun = time.monotonic()
        executor.cancel()
        assert time.monotonic() - begun < 3.5  # it gave up waiting
        assert not records.cell_state(out, cells[0]).finished
        err = capsys.readouterr().err
        assert "after 0.5 s: 1 cell(s) still running on the cluster may write into " \
               f"{out} after this sweep stopped; let them finish before --resume" in err
        # leave the cluster idle for the next test: the cell ends on its own
        _wait_for(lambda: records.cell_state(out, cells[0]).finished, "the cell to end")


def test_ctrl_c_on_our_own_local_cluster_stops_its_workers(tmp_path: Path) -> None:
    started = tmp_path / "started"
    cells = expand_cells(load_sweep_config(_config(
        tmp_path, f'energy_weight = 0.5\nsleep = 60\nstarted = "{started}"')))
    out = Path(cells[0].output)
    with DaskExecutor(workers=1) as executor:
        executor.submit_all(run_cell, cells)
        _wait_for(lambda: started.is_dir() and any(started.iterdir()), "the cell to start")
        (marker,) = started.iterdir()  # named <weight>-<pid of the worker running the cell>
        workers = [psutil.Process(int(marker.name.rpartition("-")[2]))]
        assert workers[0].pid != os.getpid()
        begun = time.monotonic()
        executor.cancel()
        assert time.monotonic() - begun < 30  # not the cell's 60 s
        _, alive = psutil.wait_procs(workers, timeout=10)
        assert alive == [], [p.pid for p in alive]
    assert not records.cell_state(out, cells[0]).finished


def test_a_dead_dask_worker_costs_only_its_own_cell(tmp_path: Path) -> None:
    """On our own LocalCluster, as on the process pool: the dying cell runs once more on a
    fresh worker, then its row says the workers died; the other cells finish. (One whose
    result the dying worker still held runs again, as Dask recomputes a lost result.)"""
    log, started = tmp_path / "attempts", tmp_path / "started"
    path = _config(tmp_path, f'{WEIGHTS}\nsleep = 0.3\ndie_at = 0.25\ndie_log = "{log}"\n'
                             f'started = "{started}"')
    cells = expand_cells(load_sweep_config(path))
    out = Path(cells[0].output)
    (dying,) = [c for c in cells if c.plan_options_dict["energy_weight"] == 0.25]
    with DaskExecutor(workers=2) as executor:
        result = run_sweep(cells, out, executor, progress=False)
    rows = {row["run_id"]: row for row in result.rows}
    assert len(result.rows) == 4 and result.failed == 1
    died = rows[dying.cell_id]
    assert (died["status"], died["stage"]) == ("error", "executor")
    assert died["error"].startswith("the worker process died while running this cell, on "
                                    "each of the 2 workers that ran it (Dask's KilledWorker")
    assert len(list(log.iterdir())) == 2
    for cell in cells:
        assert records.cell_state(out, cell).finished == (cell is not dying)
        if cell is not dying:
            assert rows[cell.cell_id]["status"] == "ok"
    # the dying cell started on two different worker processes (markers <weight>-<pid>)
    pids = {m.name.rpartition("-")[2] for m in started.iterdir() if m.name.startswith("0.25-")}
    assert len(pids) == 2
