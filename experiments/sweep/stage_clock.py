"""The time a cell spends in each of its stages: wall [s] (``time.perf_counter``) and CPU
[s] of the worker process (``time.process_time``, every thread of it), per stage name,
as the runs record's ``<stage>_time`` and ``<stage>_cpu_time`` columns."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["CELL_STAGES", "StageClock", "stage_columns"]

# the stages a cell times, in the order it runs them ("records": writing its Parquet files)
CELL_STAGES: tuple[str, ...] = ("load", "plan", "risk", "flights", "records")


def stage_columns() -> tuple[str, ...]:
    """The runs columns of the stage times: ``<stage>_time`` and ``<stage>_cpu_time``."""
    return tuple(f"{stage}{suffix}" for stage in CELL_STAGES
                 for suffix in ("_time", "_cpu_time"))


class StageClock:
    """Adds up the wall and CPU time of each stage a cell runs (``with clock("plan"):``);
    a stage the cell never ran reads 0."""

    def __init__(self) -> None:
        self._wall = dict.fromkeys(CELL_STAGES, 0.0)
        self._cpu = dict.fromkeys(CELL_STAGES, 0.0)

    @contextmanager
    def __call__(self, stage: str) -> Iterator[None]:
        if stage not in self._wall:
            raise ValueError(f"unknown stage '{stage}'; stages are {', '.join(CELL_STAGES)}")
        wall, cpu = time.perf_counter(), time.process_time()
        try:
            yield
        finally:  # a stage that raised still took its time
            self._wall[stage] += time.perf_counter() - wall
            self._cpu[stage] += time.process_time() - cpu

    def columns(self) -> dict[str, float]:
        """``<stage>_time`` and ``<stage>_cpu_time`` [s] of every stage."""
        return {f"{stage}{suffix}": times[stage] for stage in CELL_STAGES
                for suffix, times in (("_time", self._wall), ("_cpu_time", self._cpu))}
