"""Benchmark: sweep throughput on 1 vs 2 workers, and the per-cell overhead of Dask.

Work: ``CELLS`` (>= 8) independent cells of the handover mission (distinct seeds, so
no cell reuses another's results); each cell plans with the PLANNER STAND-IN of
``tests/support/sweep_standins.py`` (no IPOPT: the real `Mission.plan` may not be in this
build, and the stand-in keeps the planning cost out of a measurement of the executor)
and then runs the real risk analysis (`analyse_risk`) at the paper's four levels with
``SAMPLES`` realisations each, and writes every record (real Parquet). Figures:

* ``time_1_worker``, ``time_2_workers``: wall-clock of the whole sweep on a local process
  pool (executor start-up, spawning and importing included), fresh output and plan cache
  each time, median over ``REPEATS``; ``ratio = time_2 / time_1`` (target <= 0.6);
* ``time_*_warm``, ``ratio_warm``: the same cells on a pool whose workers have already
  started and imported stlmission (the cells' own work only);
* ``cpu_per_wall_*``: CPU seconds the workers got per wall-clock second (2.0 would be
  both cores): below ~1.7 with 2 workers the machine was shared and the ratio says more
  about the other load than about the sweep;
* ``machine_parallel_ratio``: the baseline, measured before and after in the same run:
  two pure-Python CPU tasks on 2 processes / on 1 (0.5 idle machine; ~1 when other
  sessions leave one core); ``ratio_over_machine_ratio`` is the sweep's ratio relative
  to it (1.0: the sweep scales as well as the machine allows);
* ``time_2_dask``: the same sweep on a 2-worker Dask LocalCluster (cluster start excluded);
* ``overhead_per_cell_pool`` / ``_dask``: wall-clock per cell of ``LIGHT_CELLS`` cells
  that do almost nothing (cached stand-in plan, no risk, no flights) on 2 workers, after
  the workers are warm; ``dask_minus_pool_per_cell`` is the extra cost of the Dask path.

Run: python -m benchmarks.bench_sweep  (writes benchmarks/results/sweep.json)
"""

from __future__ import annotations

import json
import os
import platform
import resource
import shutil
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from benchmarks.figures import write_figures
from stlmission.experiments.sweep.config import Cell, expand_cells, load_sweep_config
from stlmission.experiments.sweep.executors import DaskExecutor, ProcessPoolExecutor
from stlmission.experiments.sweep.run import run_sweep

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "sweep.json"
MISSION = ROOT / "specs" / "handover.stl"
STANDINS = ROOT / "tests" / "support" / "sweep_standins.py"
CELLS = 8
SAMPLES = 15000
LIGHT_CELLS = 24
REPEATS = 3


def _config(folder: Path, name: str, cells: int, risk: bool) -> Path:
    text = f"""[sweep]
name = "{name}"
missions = ["{MISSION}"]
output = "out"
seeds = {{start = 0, count = {cells}}}
stages = "{STANDINS}:StandInStages"

[params]
approach = "left"

[plan]
energy_weight = 0.5
"""
    if risk:
        text += f'\n[risk]\nsamples = {SAMPLES}\nlevels = "paper"\n'
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


def _cells(folder: Path, name: str, cells: int, risk: bool, out: Path) -> list[Cell]:
    return expand_cells(load_sweep_config(_config(folder, name, cells, risk)), out)


def _timed(executor: Any, cells: list[Cell], out: Path) -> float:
    started = time.perf_counter()
    result = run_sweep(cells, out, executor, progress=False)
    elapsed = time.perf_counter() - started
    if result.failed:
        raise RuntimeError(f"benchmark cells failed: {result.rows}")
    return elapsed


def _burn(n: int) -> int:
    """Pure-Python CPU work (the calibration baseline)."""
    total = 0
    for i in range(n):
        total += i * i
    return total


def machine_parallel_ratio(n: int = 10_000_000) -> float:
    """Wall-clock of two CPU-bound tasks on two processes / on one, measured now: 0.5 on
    an idle 2-core machine, ~1 when other work leaves us one core."""
    import multiprocessing

    started = time.perf_counter()
    _burn(n)
    _burn(n)
    serial = time.perf_counter() - started
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        pool.map(_burn, [10, 10])  # start both workers first
        started = time.perf_counter()
        pool.map(_burn, [n, n])
        parallel = time.perf_counter() - started
    return parallel / serial


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _pool_sweep(folder: Path, workers: int, index: int) -> tuple[float, float, float]:
    """Wall-clock [s] of one pool sweep (start-up included), the CPU seconds its workers
    used, and the wall-clock of the same cells on warm workers (spawned and imported)."""
    out = folder / f"pool{workers}_{index}"
    cells = _cells(folder, "heavy", CELLS, True, out)
    cpu = _children_cpu()
    started = time.perf_counter()
    with ProcessPoolExecutor(workers) as executor:  # leaving joins the workers
        _timed(executor, cells, out)
    wall = time.perf_counter() - started
    used = _children_cpu() - cpu
    with ProcessPoolExecutor(workers) as executor:
        _timed(executor, _cells(folder, "warmup", 2 * workers, False, folder / "warmup"),
               folder / "warmup")
        warm = _timed(executor, cells, out)
    return wall, used, warm


def _overhead(folder: Path, executor: Any, tag: str) -> float:
    """Seconds per near-empty cell on a warm executor."""
    warm = _cells(folder, f"warm{tag}", 4, False, folder / f"warm_{tag}")
    _timed(executor, warm, folder / f"warm_{tag}")  # spawn, import, fill the plan cache
    cells = _cells(folder, f"light{tag}", LIGHT_CELLS, False, folder / f"warm_{tag}")
    return _timed(executor, cells, folder / f"warm_{tag}") / LIGHT_CELLS


def run(write: bool = True) -> dict[str, Any]:
    """Measure, print nothing, return the figures (and write them to RESULTS)."""
    folder = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    try:
        load_before = os.getloadavg()
        calibration = [machine_parallel_ratio()]
        one_runs, two_runs = [], []
        for i in range(REPEATS):  # interleaved, so a change of load hits both alike
            one_runs.append(_pool_sweep(folder, 1, i))
            two_runs.append(_pool_sweep(folder, 2, i))
        calibration.append(machine_parallel_ratio())
        one = [run[0] for run in one_runs]
        two = [run[0] for run in two_runs]
        one_warm = statistics.median(run[2] for run in one_runs)
        two_warm = statistics.median(run[2] for run in two_runs)
        with DaskExecutor(workers=2) as executor:
            out = folder / "dask2"
            dask_two = _timed(executor, _cells(folder, "heavy", CELLS, True, out), out)
            dask_overhead = _overhead(folder, executor, "dask")
        with ProcessPoolExecutor(2) as executor:
            pool_overhead = _overhead(folder, executor, "pool")
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    time_1, time_2 = statistics.median(one), statistics.median(two)
    figures: dict[str, Any] = {
        "cells": CELLS,
        "samples_per_level": SAMPLES,
        "levels": 4,
        "repeats": REPEATS,
        "time_1_worker": time_1,
        "time_2_workers": time_2,
        "times_1_worker": one,
        "times_2_workers": two,
        "ratio": time_2 / time_1,
        "target_ratio": 0.6,
        "meets_target": time_2 / time_1 <= 0.6,
        "cpu_per_wall_1_worker": statistics.median(r[1] / r[0] for r in one_runs),
        "cpu_per_wall_2_workers": statistics.median(r[1] / r[0] for r in two_runs),
        "time_1_worker_warm": one_warm,
        "time_2_workers_warm": two_warm,
        "ratio_warm": two_warm / one_warm,
        "machine_parallel_ratio": calibration,
        "ratio_over_machine_ratio": (time_2 / time_1) / statistics.mean(calibration),
        "time_2_dask": dask_two,
        "light_cells": LIGHT_CELLS,
        "overhead_per_cell_pool": pool_overhead,
        "overhead_per_cell_dask": dask_overhead,
        "dask_minus_pool_per_cell": dask_overhead - pool_overhead,
        "planner": "stand-in (tests/support/sweep_standins.py), risk analysis real",
        "cpu_count": os.cpu_count(),
        "load_average_before": load_before,
        "load_average_after": os.getloadavg(),
        "machine": platform.platform(),
    }
    if write:
        write_figures(RESULTS, figures)
    return figures


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
