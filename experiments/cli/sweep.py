"""`stlmission sweep CONFIG` and `stlmission report FOLDER`."""

from __future__ import annotations

import argparse
import itertools
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from stlmission.experiments.cli.main import EXIT_CODES, UsageError

_SHOWN_FAILURES = 10  # failed cells listed at the end of a sweep
DRY_RUN_SHOWN = 200  # cells --dry-run lists (it counts them all without building them)


def register(subparsers) -> None:
    """Add the ``sweep`` and ``report`` subcommands."""
    sweep = subparsers.add_parser(
        "sweep", help="run a sweep config on a process pool or a Dask cluster",
        epilog=EXIT_CODES, formatter_class=argparse.RawDescriptionHelpFormatter)
    sweep.add_argument("config", type=Path, help="a sweep config (.toml)")
    sweep.add_argument("--dry-run", action="store_true",
                       help=f"print the number of cells and the first {DRY_RUN_SHOWN}, and stop")
    sweep.add_argument("--workers", type=int, default=None, metavar="N",
                       help="local worker processes (default: CPU count; 0: in this process)")
    where = sweep.add_mutually_exclusive_group()
    where.add_argument("--cluster", metavar="ADDRESS",
                       help="an existing Dask scheduler, e.g. tcp://10.0.0.5:8786")
    where.add_argument("--local-cluster", type=int, metavar="N",
                       help="start a Dask LocalCluster of N workers")
    tls = sweep.add_argument_group(
        "TLS for --cluster", "a shared scheduler runs pickled tasks: connect only to one you "
        "trust, over tls:// with these (distributed.security.Security)")
    tls.add_argument("--tls-ca-file", type=Path, metavar="PEM",
                     help="the certificate authority that signed the scheduler's certificate")
    tls.add_argument("--tls-cert", type=Path, metavar="PEM", help="this client's certificate")
    tls.add_argument("--tls-key", type=Path, metavar="PEM",
                     help="this client's private key (default: in --tls-cert)")
    sweep.add_argument("--resume", action="store_true",
                       help="skip cells whose results are already in the output folder")
    sweep.add_argument("--retry-failed", action="store_true",
                       help="with --resume: run failed cells again")
    sweep.add_argument("--out", type=Path, default=None, metavar="DIR",
                       help="output folder (default: the config's [sweep] output)")
    sweep.add_argument("--no-report", action="store_true",
                       help="do not write report.html at the end")
    sweep.add_argument("--no-progress", action="store_true", help="no progress bar")
    sweep.set_defaults(run=run_sweep_command)

    report = subparsers.add_parser("report", help="an HTML report of a sweep's results",
                                   epilog=EXIT_CODES,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)
    report.add_argument("folder", type=Path, help="a sweep output folder")
    report.add_argument("--output", type=Path, default=None, metavar="FILE",
                        help="the HTML file, or a folder for report.html in it "
                             "(default: FOLDER/report.html)")
    report.set_defaults(run=run_report_command)


def run_sweep_command(args: argparse.Namespace) -> int:
    """Expand, then (unless --dry-run) run the cells and write the report."""
    from stlmission.experiments.sweep.config import (
        count_cells,
        expand_cells,
        iter_cells,
        load_sweep_config,
    )
    from stlmission.experiments.sweep.executors import cluster_security, make_executor
    from stlmission.experiments.sweep.run import run_sweep

    config = load_sweep_config(args.config)
    security = _security(args, cluster_security)
    if args.dry_run:
        total = count_cells(config)
        out = (args.out or config.output).resolve()
        print(f"sweep {config.name}  (config {args.config}, hash {config.config_hash})")
        _say_code(config.stages)
        print(f"{total} cells -> {out}")
        for cell in itertools.islice(iter_cells(config, args.out), DRY_RUN_SHOWN):
            print(cell.describe())
        if total > DRY_RUN_SHOWN:
            print(f"... and {total - DRY_RUN_SHOWN} more cells")
        return 0
    cells = expand_cells(config, args.out)
    out = Path(cells[0].output) if cells else (args.out or config.output)
    if args.retry_failed and not args.resume:
        raise UsageError("--retry-failed needs --resume")
    if args.workers is not None and args.workers < 0:
        raise UsageError("--workers must be >= 0")
    if args.local_cluster is not None and args.local_cluster < 1:
        raise UsageError("--local-cluster needs at least 1 worker")
    _check_output_folder(out)
    _say_code(config.stages)
    try:
        executor = make_executor(args.workers, args.cluster, args.local_cluster, security)
    except (OSError, ValueError) as error:
        raise UsageError(f"cannot start the executor: {error}") from None
    started = time.perf_counter()
    try:
        with executor:
            result = run_sweep(cells, out, executor, resume=args.resume,
                               retry_failed=args.retry_failed,
                               progress=not args.no_progress and sys.stderr.isatty())
    except KeyboardInterrupt as interrupt:
        done = getattr(interrupt, "sweep_result", None)
        finished = 0 if done is None else done.saved
        print(f"stlmission: interrupted after {finished} cells of this run; finished cells "
              f"are saved in {out}; run again with --resume", file=sys.stderr)
        return 130
    ran = len(result.rows)
    recomputed = (f", {result.recomputed} recomputed after a failed content check"
                  if result.recomputed else "")
    print(f"sweep {config.name}: {ran} cells run, {result.failed} failed, "
          f"{result.skipped} skipped as finished{recomputed}; results in {out}")
    print(_time_line(result.rows, time.perf_counter() - started))
    failed = [row for row in result.rows if row.get("status") != "ok"]
    for row in failed[:_SHOWN_FAILURES]:
        print(f"  cell {row.get('run_id')} ({row.get('part', 'all')}): {row.get('status')} "
              f"at {row.get('stage')}: {row.get('error')}")
    if len(failed) > _SHOWN_FAILURES:
        print(f"  ... and {len(failed) - _SHOWN_FAILURES} more failed cells "
              f"(see the runs records: status, stage, error)")
    if not args.no_report:
        _report(out, None)
    return 0 if result.failed == 0 else 1


def _time_line(rows: list[dict[str, Any]], wall: float) -> str:
    """The run's wall time [s] (executor start to last result) and its cells' time by
    stage, summed over the workers (`stage_times`)."""
    import pandas as pd

    from stlmission.experiments.sweep.stage_times import duration, stage_split, stage_table

    line = f"time: {duration(wall)} wall"
    timed = [row for row in rows if "wall_time" in row]
    if timed:
        runs = pd.DataFrame(timed)
        workers = runs["worker"].nunique() if "worker" in runs else 0
        table, _ = stage_table(runs)
        line += (f" on {workers} worker{'s' if workers != 1 else ''}; by stage (summed over "
                 f"the cells): {stage_split(table)}")
    return line


def _check_output_folder(out: Path) -> None:
    """The output folder must be a folder this process can write into."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise UsageError(f"cannot create the output folder '{out}': "
                         f"{error.strerror or error}") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise UsageError(f"cannot write into the output folder '{out}'")


def _say_code(stages: str | None) -> None:
    """A config that names its own stages runs that code in every worker: say so."""
    if stages is None:
        return
    location = stages.rpartition(":")[0]
    what = f"the file {location}" if location.endswith(".py") else f"the module {location}"
    print(f"note: this config runs code from {what} (stages = \"{stages}\"); run only "
          f"configs you trust")


def _security(args: argparse.Namespace, cluster_security: Callable[..., Any]) -> Any:
    """The TLS settings of ``--cluster`` (None without ``--tls-*``)."""
    given = [args.tls_ca_file, args.tls_cert, args.tls_key]
    if not any(given):
        return None
    if args.cluster is None:
        raise UsageError("--tls-ca-file, --tls-cert and --tls-key are for --cluster "
                         "tls://HOST:PORT")
    if not args.cluster.startswith("tls://"):
        raise UsageError(f"with --tls-* options the scheduler address must start with "
                         f"tls://, not '{args.cluster}'")
    if args.tls_ca_file is None or args.tls_cert is None:
        raise UsageError("TLS needs both --tls-ca-file and --tls-cert (and --tls-key unless "
                         "the key is in the certificate file)")
    for path in given:
        if path is not None and not path.is_file():
            raise UsageError(f"TLS file '{path}' does not exist")
    return cluster_security(args.tls_ca_file, args.tls_cert, args.tls_key)


def run_report_command(args: argparse.Namespace) -> int:
    """Write the HTML report of a sweep folder."""
    if not (args.folder / "runs").is_dir() and not any(
            (args.folder / kind).is_dir() for kind in ("plans", "risk", "flights")):
        raise UsageError(f"'{args.folder}' holds no sweep results (no runs/ folder)")
    _report(args.folder, args.output)
    return 0


def _report(folder: Path, output: Path | None) -> None:
    """Write the report and print its path (and how many record files were skipped)."""
    from stlmission.experiments.sweep.report import write_report

    skipped: list[str] = []

    def warn(line: str) -> None:
        skipped.append(line)
        print(line, file=sys.stderr)

    try:
        path = write_report(folder, output, warn)
    except OSError as error:
        raise UsageError(f"cannot write the report to '{output or folder}': "
                         f"{error.strerror or error}") from None
    note = f" ({len(skipped)} unreadable record files skipped)" if skipped else ""
    print(f"report: {path}{note}")
