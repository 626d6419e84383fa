"""What a risk analysis of K realisations costs in memory and on disk, the chunk of
poses that fits a fixed memory budget, and the refusal of a request beyond the
machine's means (one sentence with the figures)."""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from stlmission.compiler.semantics.signals import TrajectoryError

# The working set of one chunk of poses: draws, rotations and the samples table.
MEMORY_BUDGET = 64 * 2**20  # [B]
# No request beyond this many realisations per level: even at 8 B each their
# statistics would need tens of GB and the evaluation hours.
MAX_SAMPLES = 10**9
# Copies of the K robustness values the statistics hold at once (values, losses,
# a sorted copy, a temporary).
STATISTICS_COPIES = 4
BYTES = 8  # one float64


class RiskRequestError(TrajectoryError):
    """A risk request the machine cannot carry out (memory, disk)."""


@dataclass(frozen=True)
class RiskCost:
    """Estimated cost of one analysis.

    Attributes:
        chunk: poses drawn and evaluated at a time under the memory budget.
        memory: peak memory [B]: one chunk's working set plus one level's statistics.
        disk: size of samples.parquet [B] (uncompressed: random floats do not compress).
    """

    chunk: int
    memory: int
    disk: int


def risk_cost(samples: int, levels: int, frames: int, kinds: int, definitions: int,
              grid: int, budget: int = MEMORY_BUDGET) -> RiskCost:
    """The cost of ``samples`` realisations per level for ``levels`` levels, ``frames``
    sampled frames, ``kinds`` semantics (exact, smooth), ``definitions`` per-predicate
    margins (each a (chunk, grid) trace while evaluated) on a grid of ``grid`` samples."""
    columns = 2 + 6 * frames + kinds + definitions  # level, sample, pose, robustness, margins
    per_pose = 2 * BYTES * (3 * 6 * frames + columns + definitions * grid)
    chunk = max(1, min(samples, budget // per_pose))
    statistics = STATISTICS_COPIES * BYTES * samples * kinds
    return RiskCost(chunk, chunk * per_pose + statistics, levels * samples * columns * BYTES)


def available_memory() -> int:
    """Memory the machine can still give [B] (MemAvailable of /proc/meminfo, else the
    physical memory)."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def check_means(samples: int, cost: RiskCost, out: Path | None) -> None:
    """Refuse (`RiskRequestError`, one sentence with the figures) a request beyond
    `MAX_SAMPLES`, beyond the available memory, or whose samples.parquet does not fit on
    the disk of ``out`` (None: nothing written)."""
    if samples > MAX_SAMPLES:
        raise RiskRequestError(
            f"--samples {samples} is more than {MAX_SAMPLES:.0e} realisations per level: "
            f"their statistics alone would need {_gb(cost.memory)} of memory and "
            f"samples.parquet {_gb(cost.disk)}")
    memory = available_memory()
    if cost.memory > memory:
        most = int(samples * memory / cost.memory)
        raise RiskRequestError(
            f"--samples {samples} needs about {_gb(cost.memory)} of memory for the "
            f"statistics, more than the {_gb(memory)} available; use at most about "
            f"--samples {most}")
    if out is not None:
        where = out if out.exists() else next(p for p in out.parents if p.exists())
        free = shutil.disk_usage(where).free
        if cost.disk > free:
            raise RiskRequestError(
                f"--samples {samples}: samples.parquet would take about {_gb(cost.disk)}, "
                f"more than the {_gb(free)} free on the disk of '{out}'")


def _gb(size: int) -> str:
    return f"{size / 1e9:.3g} GB"
