"""A/B: runs one benchmark command alternately in two checkouts, each with its own
``.venv``, and prints the medians and the speed ratio new/old (see README, Benchmarks)."""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class Side:
    """One checkout and the figures [s] its runs gave."""

    label: str
    root: Path
    values: tuple[float, ...] = ()

    @property
    def median(self) -> float:
        return statistics.median(self.values)


def command_in(root: Path, command: list[str]) -> list[str]:
    """``command`` with a leading ``python`` replaced by the checkout's own interpreter."""
    if command and command[0] in ("python", "python3"):
        return [str(root / ".venv" / "bin" / "python"), *command[1:]]
    return command


def metric(figures: Any, key: str) -> float:
    """The number at dotted ``key`` of ``figures`` (``rows.0.total_s``); a ``*`` part sums
    over every item of a list (``rows.*.total_s``)."""
    head, _, rest = key.partition(".")
    if head == "*":
        return sum(metric(item, rest) if rest else float(item) for item in figures)
    value = figures[int(head)] if isinstance(figures, list) else figures[head]
    return metric(value, rest) if rest else float(value)


def measure(root: Path, command: list[str], results: str | None, key: str | None) -> float:
    """One run of ``command`` in ``root``: its wall-clock time [s], or the figure ``key``
    of the JSON file ``results`` (relative to ``root``) it wrote."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["PATH"] = f"{root / '.venv' / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    env["VIRTUAL_ENV"] = str(root / ".venv")
    started = time.perf_counter()
    subprocess.run(command_in(root, command), cwd=root, env=env, check=True,
                   stdout=subprocess.DEVNULL)
    elapsed = time.perf_counter() - started
    if key is None:
        return elapsed
    return metric(json.loads((root / str(results)).read_text()), key)


def compare(old: Path, new: Path, command: list[str], runs: int, results: str | None = None,
            key: str | None = None, warmup: int = 0) -> tuple[Side, Side]:
    """``runs`` measurements per checkout, alternating old-new, new-old, ... so that a
    change of the machine's load hits both alike; ``warmup`` untimed runs of each first."""
    for _ in range(warmup):
        for root in (old, new):
            measure(root, command, results, key)
    values: dict[Path, list[float]] = {old: [], new: []}
    for index in range(runs):
        for root in (old, new) if index % 2 == 0 else (new, old):
            values[root].append(measure(root, command, results, key))
            print(f"  {'old' if root == old else 'new'} run {index + 1}: "
                  f"{values[root][-1]:.4g} s", flush=True)
    return Side("old", old, tuple(values[old])), Side("new", new, tuple(values[new]))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0],
        usage="%(prog)s --old DIR [--new DIR] [options] -- COMMAND ...")
    parser.add_argument("--old", type=Path, required=True, help="the baseline checkout")
    parser.add_argument("--new", type=Path, default=Path.cwd(),
                        help="the checkout under test (default: the current directory)")
    parser.add_argument("--runs", type=int, default=5, help="timed runs per checkout")
    parser.add_argument("--warmup", type=int, default=0, help="untimed runs per checkout")
    parser.add_argument("--results", help="the JSON file the command writes, relative to "
                        "each checkout (e.g. benchmarks/results/robustness.json)")
    parser.add_argument("--metric", help="the figure [s] of --results to compare (dotted: "
                        "batch_median_s, rows.0.total_s, rows.*.total_s); default: the "
                        "command's wall-clock time")
    parser.add_argument("--out", type=Path, help="also write the figures to this JSON file")
    parser.add_argument("command", nargs=argparse.REMAINDER,
                        help="the benchmark command; a leading `python` is each checkout's")
    arguments = parser.parse_args(argv)
    command = arguments.command[1:] if arguments.command[:1] == ["--"] else arguments.command
    if not command:
        parser.error("give the benchmark command after --")
    if (arguments.metric is None) != (arguments.results is None):
        parser.error("--metric and --results go together")
    load_before = os.getloadavg()[0]
    old, new = compare(arguments.old.resolve(), arguments.new.resolve(), command,
                       arguments.runs, arguments.results, arguments.metric, arguments.warmup)
    what = arguments.metric or "wall-clock"
    for side in (old, new):
        print(f"{side.label} ({side.root}): median {what} {side.median:.4g} s of "
              f"{', '.join(f'{v:.4g}' for v in side.values)}")
    ratio = old.median / new.median
    load = (load_before, os.getloadavg()[0])
    print(f"speed new/old = {ratio:.3f}  (old median / new median; >= 1: new is no slower)")
    # above the core count other work shared the machine: the ratio is noisier
    print(f"load average (1 min) before {load[0]:.1f}, after {load[1]:.1f}, "
          f"on {os.cpu_count()} cores")
    if arguments.out:
        arguments.out.parent.mkdir(parents=True, exist_ok=True)
        arguments.out.write_text(json.dumps({
            "command": command, "metric": what, "runs": arguments.runs,
            "old": {"root": str(old.root), "values": old.values, "median": old.median},
            "new": {"root": str(new.root), "values": new.values, "median": new.median},
            "speed_ratio_new_over_old": ratio, "load_average_before_after": load},
            indent=2) + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
