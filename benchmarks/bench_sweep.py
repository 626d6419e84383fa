"""Benchmark: sweep throughput on 1 vs 2 workers (local process pool, and Dask), and the
per-cell overhead of each executor; stand-in planner, real risk analysis (see README,
Benchmarks).

Two more benchmarks on the real stages (planner, risk, simulator), each from a cold plan
cache (a fresh output folder) and the compiled-code cache as it is:

* ``--dask-processes``: the quick sweep (``specs/sweeps/quick.toml``: one plan) and its
  two-plan version (``quick_two.toml``) on a Dask cluster of separate processes (``dask
  scheduler`` + 1, then 2, ``dask worker``): wall time of each and the speed-up, and that
  both wrote the same records;
* ``--by-stage CONFIG``: ``stlmission sweep CONFIG --workers 2``: wall time and its split
  by stage (from the runs records); with ``--baseline CHECKOUT`` the same command of
  another checkout (its ``.venv``) in the same run, e.g. 2df25d0's (whose records split
  the time by kind of cell only).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import statistics
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from benchmarks.figures import RESULTS, Checks, finish
from stlmission.experiments.risk.defaults import SAMPLES
from stlmission.experiments.sweep.config import Cell, expand_cells, load_sweep_config
from stlmission.experiments.sweep.executors import DaskExecutor, ProcessPoolExecutor
from stlmission.experiments.sweep.records import read_records
from stlmission.experiments.sweep.run import run_sweep

ROOT = Path(__file__).resolve().parents[1]
OUT = RESULTS / "sweep.json"
MISSION = ROOT / "specs" / "handover.stl"
STANDINS = ROOT / "tests" / "support" / "sweep_standins.py"

@dataclass(frozen=True)
class Size:
    """How much work: ``cells`` heavy cells with ``samples`` poses per risk level, timed
    ``repeats`` times per worker count; ``light_cells`` near-empty cells per overhead."""

    cells: int = 8
    samples: int = SAMPLES
    repeats: int = 3
    light_cells: int = 24
    burn: int = 10_000_000  # pure-Python loop length of the machine calibration


# the columns of a risk record that depend on the run (where and when), not the result
RUN_COLUMNS = ("worker", "started_at", "wall_time", "run_id", "created_at")


def _config(folder: Path, name: str, cells: int, samples: int | None) -> Path:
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
    if samples is not None:
        text += f'\n[risk]\nsamples = {samples}\nlevels = "paper"\n'
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


def _cells(folder: Path, name: str, cells: int, samples: int | None, out: Path
           ) -> list[Cell]:
    return expand_cells(load_sweep_config(_config(folder, name, cells, samples)), out)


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


def _risk_records(out: Path) -> pd.DataFrame:
    """The risk records under ``out`` without the run-dependent columns, in a fixed order."""
    frame = read_records(out, "risk")
    if frame is None:
        return pd.DataFrame()
    frame = frame.drop(columns=[c for c in RUN_COLUMNS if c in frame.columns])
    return frame.sort_values(list(frame.columns)).reset_index(drop=True)


def _pool_sweep(folder: Path, size: Size, workers: int, index: int
                ) -> tuple[float, float, float, pd.DataFrame]:
    """Wall-clock [s] of one pool sweep (start-up included), the CPU seconds its workers
    used, the wall-clock of the same cells on warm workers (spawned and imported), and
    the risk records it wrote."""
    out = folder / f"pool{workers}_{index}"
    cells = _cells(folder, "heavy", size.cells, size.samples, out)
    cpu = _children_cpu()
    started = time.perf_counter()
    with ProcessPoolExecutor(workers) as executor:  # leaving joins the workers
        _timed(executor, cells, out)
    wall = time.perf_counter() - started
    used = _children_cpu() - cpu
    records = _risk_records(out)
    with ProcessPoolExecutor(workers) as executor:
        _timed(executor, _cells(folder, "warmup", 2 * workers, None, folder / "warmup"),
               folder / "warmup")
        warm = _timed(executor, cells, out)
    return wall, used, warm, records


def _overhead(folder: Path, executor: Any, tag: str, light_cells: int) -> float:
    """Seconds per near-empty cell on a warm executor."""
    warm = _cells(folder, f"warm{tag}", 4, None, folder / f"warm_{tag}")
    _timed(executor, warm, folder / f"warm_{tag}")  # spawn, import, fill the plan cache
    cells = _cells(folder, f"light{tag}", light_cells, None, folder / f"warm_{tag}")
    return _timed(executor, cells, folder / f"warm_{tag}") / light_cells


def run(cells: int = Size.cells, samples: int = Size.samples, repeats: int = Size.repeats,
        light_cells: int = Size.light_cells, burn: int = Size.burn, out: Path = OUT
        ) -> dict[str, Any]:
    """Measures and returns the figures (times in s) for the work of `Size`; checks every
    sweep wrote the same risk records whatever the executor and worker count."""
    size = Size(cells, samples, repeats, light_cells, burn)
    folder = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    try:
        load_before = os.getloadavg()
        calibration = [machine_parallel_ratio(size.burn)]
        one_runs, two_runs = [], []
        for i in range(size.repeats):  # interleaved, so a change of load hits both alike
            one_runs.append(_pool_sweep(folder, size, 1, i))
            two_runs.append(_pool_sweep(folder, size, 2, i))
        calibration.append(machine_parallel_ratio(size.burn))
        one = [run[0] for run in one_runs]
        two = [run[0] for run in two_runs]
        one_warm = statistics.median(run[2] for run in one_runs)
        two_warm = statistics.median(run[2] for run in two_runs)
        with DaskExecutor(workers=2) as executor:
            dask_out = folder / "dask2"
            dask_two = _timed(executor, _cells(folder, "heavy", size.cells, size.samples,
                                               dask_out), dask_out)
            dask_records = _risk_records(dask_out)
            dask_overhead = _overhead(folder, executor, "dask", size.light_cells)
        with ProcessPoolExecutor(2) as executor:
            pool_overhead = _overhead(folder, executor, "pool", size.light_cells)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    reference = one_runs[0][3]
    records = [run[3] for run in one_runs + two_runs] + [dask_records]
    checks = Checks()
    checks.require("risk_records_written", len(reference) > 0, "no risk records")
    checks.require("risk_records_equal_across_executors",
                   all(r.equals(reference) for r in records),
                   "the sweeps wrote different risk records")
    time_1, time_2 = statistics.median(one), statistics.median(two)
    figures: dict[str, Any] = {
        "cells": size.cells,
        "samples_per_level": size.samples,
        "levels": 4,
        "repeats": size.repeats,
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
        "light_cells": size.light_cells,
        "overhead_per_cell_pool": pool_overhead,
        "overhead_per_cell_dask": dask_overhead,
        "dask_minus_pool_per_cell": dask_overhead - pool_overhead,
        "planner": "stand-in (tests/support/sweep_standins.py), risk analysis real",
        "cpu_count": os.cpu_count(),
        "load_average_before": load_before,
        "load_average_after": os.getloadavg(),
        "machine": platform.platform(),
    }
    return finish(out, figures, checks)


QUICK = ROOT / "specs" / "sweeps" / "quick.toml"
QUICK_TWO = ROOT / "specs" / "sweeps" / "quick_two.toml"  # two plans
DASK_OUT = RESULTS / "sweep_dask_processes.json"
STAGES_OUT = RESULTS / "sweep_by_stage.json"


def _stage_figures(out: Path) -> dict[str, Any]:
    """The sweep's wall time (first cell start to last end) and the cells' time by stage
    [s], from the runs records under ``out``."""
    from stlmission.experiments.sweep.stage_times import stage_table

    runs = read_records(out, "runs")
    plans = read_records(out, "plans")
    table, wall = stage_table(runs, plans)
    return {"cells": len(runs), "failed": int((runs["status"] != "ok").sum()),
            "cells_wall_time": wall,
            "by_stage": {row.stage: {"cells": int(row.cells), "total_s": row.total_s,
                                     "cpu_s": row.cpu_s, "share_percent": row.share}
                         for row in table.itertuples()}}


def run_dask_processes(configs: tuple[Path, ...] = (QUICK, QUICK_TWO), out: Path = DASK_OUT
                       ) -> dict[str, Any]:
    """Each sweep of ``configs`` on separate Dask processes with 1, then 2, workers."""
    from stlmission.experiments.sweep.executors import DaskExecutor
    from tests.support.dask_processes import dask_processes

    folder = Path(tempfile.mkdtemp(prefix="bench_sweep_dask_"))
    figures: dict[str, Any] = {"load_average_before": os.getloadavg()}
    checks = Checks()
    try:
        for config in configs:
            name = config.stem
            outputs = {}
            for workers in (1, 2):
                sweep_out = folder / f"{name}_dask{workers}"
                cells = expand_cells(load_sweep_config(config), sweep_out)  # cold plan cache
                with dask_processes(workers, folder / f"{name}_cluster{workers}") as address, \
                        DaskExecutor(address=address) as executor:
                    figures[f"{name}_time_{workers}_dask_workers"] = _timed(
                        executor, cells, sweep_out)
                figures[f"{name}_stages_{workers}_dask_workers"] = _stage_figures(sweep_out)
                outputs[workers] = _comparable(sweep_out)
            figures[f"{name}_speed_up_2_over_1"] = (figures[f"{name}_time_1_dask_workers"]
                                                    / figures[f"{name}_time_2_dask_workers"])
            differing = [kind for kind in outputs[1]
                         if not outputs[1][kind].equals(outputs[2].get(kind))]
            checks.require(f"{name}_same_records_on_1_and_2_workers", not differing,
                           f"1 and 2 workers wrote different {', '.join(differing)} records")
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    figures.update(load_average_after=os.getloadavg(), cpu_count=os.cpu_count(),
                   machine=platform.platform())
    return finish(out, figures, checks)


def _comparable(out: Path) -> dict[str, pd.DataFrame]:
    """The records under ``out`` without the columns that differ between runs."""
    from stlmission.experiments.sweep.records import KINDS, TIMING_COLUMNS

    frames = {}
    for kind in KINDS:
        frame = read_records(out, kind)
        if frame is not None:
            frame = frame.drop(columns=[c for c in TIMING_COLUMNS if c in frame])
            frames[kind] = frame.sort_values(list(frame.columns)).reset_index(drop=True)
    return frames


def run_by_stage(config: Path, baseline: Path | None = None, workers: int = 2,
                 out: Path = STAGES_OUT) -> dict[str, Any]:
    """``stlmission sweep CONFIG --workers N`` of this checkout (and of ``baseline``'s),
    each into a fresh output folder: wall time of the command and the split by stage."""
    import subprocess
    import sys

    folder = Path(tempfile.mkdtemp(prefix="bench_sweep_stages_"))
    figures: dict[str, Any] = {"config": str(config), "workers": workers}
    commands = {"this": [sys.executable, "-m", "stlmission.experiments.cli.main"]}
    if baseline is not None:
        commands["baseline"] = [str(baseline / ".venv" / "bin" / "stlmission")]
    try:
        for name, command in commands.items():
            sweep_out = folder / name
            load = os.getloadavg()
            started = time.perf_counter()
            result = subprocess.run([*command, "sweep", str(config), "--workers",
                                     str(workers), "--out", str(sweep_out), "--no-progress"],
                                    capture_output=True, text=True, check=False)
            figures[name] = {"wall_time": time.perf_counter() - started,
                             "exit_code": result.returncode, "load_average_before": load,
                             "load_average_after": os.getloadavg(),
                             "last_lines": result.stdout.splitlines()[-4:],
                             **_stage_figures(sweep_out)}
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    if baseline is not None:
        figures["baseline_checkout"] = str(baseline)
        figures["speed_up_over_baseline"] = (figures["baseline"]["wall_time"]
                                             / figures["this"]["wall_time"])
    figures.update(cpu_count=os.cpu_count(), machine=platform.platform())
    checks = Checks()
    for name in commands:
        checks.require(f"{name}_sweep_ok", figures[name]["exit_code"] == 0
                       and figures[name]["failed"] == 0, str(figures[name]["last_lines"]))
    return finish(out, figures, checks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells", type=int, default=Size.cells)
    parser.add_argument("--samples", type=int, default=Size.samples)
    parser.add_argument("--repeats", type=int, default=Size.repeats)
    parser.add_argument("--light-cells", type=int, default=Size.light_cells)
    parser.add_argument("--dask-processes", action="store_true",
                        help="the quick sweep on 1 vs 2 separate Dask worker processes")
    parser.add_argument("--by-stage", type=Path, metavar="CONFIG",
                        help="a sweep config's wall time and split by stage, --workers 2")
    parser.add_argument("--baseline", type=Path, metavar="CHECKOUT",
                        help="with --by-stage: the same command of another checkout")
    parser.add_argument("--out", type=Path, default=None)
    arguments = parser.parse_args()
    if arguments.dask_processes:
        figures = run_dask_processes(out=arguments.out or DASK_OUT)
    elif arguments.by_stage is not None:
        figures = run_by_stage(arguments.by_stage, arguments.baseline,
                               out=arguments.out or STAGES_OUT)
    else:
        figures = run(arguments.cells, arguments.samples, arguments.repeats,
                      arguments.light_cells, out=arguments.out or OUT)
    print(json.dumps(figures, indent=2, default=float))


if __name__ == "__main__":
    main()
