"""Sweeps under faults (issue 16): damaged caches and records are recomputed and said,
the report skips unreadable files by name, huge configs are refused before they are
expanded, workers die with their driver, one sweep per output folder, TLS for
``--cluster``, record file modes.

The planner and the simulator are the stand-ins of ``tests/support/sweep_standins.py``;
the plan cache, Parquet, the manifests and the process pool are real.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import psutil
import pyarrow.parquet as pq
import pytest

from stlmission.experiments.cli.main import main
from stlmission.experiments.sweep import records
from stlmission.experiments.sweep.cells import MAX_CELLS
from stlmission.experiments.sweep.config import (
    SweepConfigError,
    expand_cells,
    load_sweep_config,
)
from stlmission.experiments.sweep.executors import SerialExecutor, cluster_security
from stlmission.experiments.sweep.lock import LOCK_FILE, OutputFolderBusyError, output_lock
from stlmission.experiments.sweep.run import run_sweep
from tests.experiments.test_sweep import MISSION, PYTHON, STANDINS, write_config

ONE_CELL = {"params": 'approach = "left"', "plan": "energy_weight = 0.5", "flights": None}


def _run(path: Path, *extra: str) -> int:
    return main(["sweep", str(path), "--workers", "0", "--no-report", "--no-progress", *extra])


def _single_file(out: Path, kind: str) -> Path:
    (path,) = (out / kind).glob("*/*.parquet")
    return path


# ------------------------------------------------------------------- poisoned plan cache


def test_an_edited_cached_plan_is_recomputed_and_said(tmp_path: Path, capsys) -> None:
    path = write_config(tmp_path, **ONE_CELL)
    out = tmp_path / "out"
    assert _run(path) == 0
    first = pd.read_parquet(out / "runs")
    (entry,) = [p for p in (out / "plan_cache").iterdir() if not p.name.startswith(".")]
    trajectory = pd.read_parquet(entry / "trajectory.parquet")
    trajectory.assign(p_x=trajectory["p_x"] + 10.0).to_parquet(entry / "trajectory.parquet")
    capsys.readouterr()
    assert _run(path) == 0  # not --resume: the cell runs again and meets the cache
    captured = capsys.readouterr()
    assert f"the cached plan {entry}: trajectory.parquet does not match" in captured.err
    assert "solved it again" in captured.err
    assert "1 recomputed after a failed content check" in captured.out
    again = pd.read_parquet(out / "runs")
    assert not again["plan_cached"].iloc[0]
    assert again["plan_robustness"].iloc[0] == first["plan_robustness"].iloc[0]
    assert "does not match" in again["recomputed"].iloc[0]
    repaired = pd.read_parquet(entry / "trajectory.parquet")
    pd.testing.assert_frame_equal(repaired, trajectory)  # the true plan, not the shifted one


def test_a_cache_entry_without_its_hashes_is_not_trusted(tmp_path: Path) -> None:
    path = write_config(tmp_path, **ONE_CELL)
    cells = expand_cells(load_sweep_config(path))
    out = Path(cells[0].output)
    run_sweep(cells, out, SerialExecutor(), progress=False)
    (entry,) = [p for p in (out / "plan_cache").iterdir() if not p.name.startswith(".")]
    (entry / "manifest.json").unlink()
    lines: list[str] = []
    result = run_sweep(cells, out, SerialExecutor(), progress=False, warn=lines.append)
    assert result.recomputed == 1 and "lacks manifest.json" in lines[0]


# ------------------------------------------------------------------ damaged cell records


@pytest.mark.parametrize("damage", ["truncate", "edit", "delete"])
def test_resume_runs_a_cell_with_a_damaged_record_again(tmp_path: Path, capsys,
                                                        damage: str) -> None:
    path = write_config(tmp_path, params='approach = ["left", "front"]',
                        plan="energy_weight = 0.5", flights=None)
    out = tmp_path / "out"
    assert _run(path) == 0
    cells = expand_cells(load_sweep_config(path))
    victim = records.cell_files(out, cells[1])["risk"]
    before = pd.read_parquet(victim)
    if damage == "truncate":
        victim.write_bytes(victim.read_bytes()[:100])
    elif damage == "edit":  # a valid Parquet file with other numbers
        before.assign(var=before["var"] + 1.0).to_parquet(victim)
    else:
        victim.unlink()
    capsys.readouterr()
    assert _run(path, "--resume") == 0
    captured = capsys.readouterr()
    assert f"cell {cells[1].cell_id}: its risk record {victim}" in captured.err
    assert "running it again" in captured.err
    assert "1 cells run, 0 failed, 1 skipped as finished, 1 recomputed" in captured.out
    pd.testing.assert_frame_equal(pd.read_parquet(victim), before)
    assert all(records.cell_state(out, cell).finished for cell in cells)


def test_retry_failed_on_a_folder_with_a_corrupt_runs_file(tmp_path: Path, capsys) -> None:
    path = write_config(tmp_path, params='approach = "left"', plan="fail = [false, true]",
                        flights=None)
    out = tmp_path / "out"
    assert _run(path) == 1
    cells = expand_cells(load_sweep_config(path))
    good = records.cell_files(out, cells[0])["runs"]
    good.write_bytes(b"PAR1 not really")
    capsys.readouterr()
    assert _run(path, "--resume", "--retry-failed") == 1  # the failed cell fails again
    captured = capsys.readouterr()
    assert f"its runs record {good} does not match" in captured.err
    assert "2 cells run, 1 failed, 0 skipped" in captured.out
    assert "Traceback" not in captured.err
    runs = pd.read_parquet(out / "runs")
    assert sorted(runs["status"]) == ["ok", "solver_failed"]


# --------------------------------------------------------------------------------- report


def test_report_skips_a_corrupt_record_by_name(tmp_path: Path, capsys) -> None:
    path = write_config(tmp_path, params='approach = ["left", "front"]',
                        plan="energy_weight = 0.5", flights=None)
    out = tmp_path / "out"
    assert _run(path) == 0
    cells = expand_cells(load_sweep_config(path))
    corrupt = records.cell_files(out, cells[0])["risk"]
    corrupt.write_bytes(b"\x00" * 64)
    capsys.readouterr()
    assert main(["report", str(out)]) == 0
    captured = capsys.readouterr()
    warnings = [line for line in captured.err.splitlines() if "warning" in line]
    assert len(warnings) == 1 and str(corrupt) in warnings[0]
    assert "(1 unreadable record files skipped)" in captured.out
    text = (out / "report.html").read_text()
    assert "1 record file(s) skipped" in text and str(corrupt) in text
    assert "Risk (loss Z" in text  # the other cell's risk is still drawn


def test_report_output_folder_and_unwritable_output_leave_nothing(tmp_path: Path,
                                                                  capsys) -> None:
    path = write_config(tmp_path, **ONE_CELL)
    out = tmp_path / "out"
    assert _run(path) == 0
    target = tmp_path / "reports"
    target.mkdir()
    assert main(["report", str(out), "--output", str(target)]) == 0
    assert [p.name for p in target.iterdir()] == ["report.html"]
    assert not list(tmp_path.glob(".*tmp"))
    blocker = tmp_path / "file"
    blocker.write_text("")
    capsys.readouterr()
    assert main(["report", str(out), "--output", str(blocker / "r.html")]) == 2
    assert "cannot write the report" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["file", "out", "reports", "t.toml"])


# ------------------------------------------------------------------------ sizes and code


def test_a_huge_seed_range_is_refused_at_once(tmp_path: Path, capsys) -> None:
    path = tmp_path / "huge.toml"
    path.write_text(f'[sweep]\nmissions = ["{MISSION}"]\n'
                    f'seeds = {{start = 0, count = 100000000}}\n')
    assert main(["sweep", str(path), "--dry-run"]) == 2
    err = capsys.readouterr().err
    assert f"{path}:3:1: error: sweep.seeds: count = 100,000,000 seeds" in err
    assert f"limit of {MAX_CELLS:,}" in err


def test_a_product_over_the_limit_names_the_largest_key(tmp_path: Path) -> None:
    values = ", ".join(str(v) for v in range(1001))
    path = tmp_path / "product.toml"
    path.write_text(f'[sweep]\nmissions = ["{MISSION}"]\nseeds = {{start = 0, count = 1000}}'
                    f'\n[params]\nv = [1, 2]\n[plan]\nb = [{values}]\n')
    with pytest.raises(SweepConfigError) as caught:
        load_sweep_config(path)
    assert caught.value.span.line == 7
    assert "plan.b: the config expands to 2,002,000 cells" in caught.value.message


def test_dry_run_counts_everything_and_lists_the_first_cells(tmp_path: Path, capsys) -> None:
    path = write_config(tmp_path, seeds="{start = 0, count = 50000}", **ONE_CELL)
    assert main(["sweep", str(path), "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "50000 cells -> " in "\n".join(lines)
    cell_lines = [line for line in lines if "params: approach=left" in line]
    assert len(cell_lines) == 200
    assert lines[-1] == "... and 49800 more cells"


def test_dry_run_and_run_say_the_config_runs_code(tmp_path: Path, capsys) -> None:
    path = write_config(tmp_path, **ONE_CELL)
    assert main(["sweep", str(path), "--dry-run"]) == 0
    sentence = f"note: this config runs code from the file {STANDINS}"
    assert sentence in capsys.readouterr().out
    assert _run(path) == 0
    assert sentence in capsys.readouterr().out


@pytest.mark.parametrize(("body", "line", "key", "words"), [
    ("[params]\nv = [0.3, nan]", 4, "params.v", "nan is not a finite number"),
    ("[plan]\nenergy_weight = inf", 4, "plan.energy_weight", "inf is not a finite number"),
    ("[plan]\noptions = {tol = -inf}", 4, "plan.options.tol", "-inf is not a finite number"),
    ("[risk]\nposition_variances = [0.1, inf]", 4, "risk.position_variances",
     "not a finite"),
    ("[risk]\nsamples = \"many\"", 4, "risk.samples", "positive integer"),
    ("[risk]\nsamples = -5", 4, "risk.samples", "positive integer"),
    ("[risk]\ndelta = 1979-05-27", 4, "risk.delta", "a date or time"),
    ("extra = 1", 3, "sweep.extra", "unknown key"),
    ("[params]\nv = []", 4, "params.v", "empty list"),
    ("[flights]\nfamilies = [{kind = \"gust\", runs = -2}]", 4, "flights.families.0.runs",
     "positive integer"),
    ("[flights]\nscenarios = [\"nowhere.toml\"]", 4, "flights.scenarios", "does not exist"),
    ("[flights]\nruntime_config = \"nowhere.toml\"", 4, "flights.runtime_config",
     "does not exist"),
    ("[flights]\nfamilies = [{kind = 3}]", 4, "flights.families.0.kind", "not a disturbance"),
    ("[flights]\nfamilies = [{kind = \"gust\"}]\noptions = {monitor = {zeta = \"x\"}}", 5,
     "flights.options.monitor.zeta", 'monitor.zeta="x": expected a finite number'),
    ("[flights]\nfamilies = [{kind = \"gust\", runs = 2000000}]", 4,
     "flights.families.0.runs", "more than the limit"),
])
def test_bad_values_are_errors_at_their_key(tmp_path: Path, body: str, line: int, key: str,
                                            words: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(f'[sweep]\nmissions = ["{MISSION}"]\n{body}\n')
    with pytest.raises(SweepConfigError) as caught:
        load_sweep_config(path)
    assert caught.value.span.line == line, str(caught.value)
    assert caught.value.message.startswith(f"{key}:"), caught.value.message
    assert words in caught.value.message


def test_seed_ranges_start_at_zero_or_more(tmp_path: Path) -> None:
    path = tmp_path / "seeds.toml"
    path.write_text(f'[sweep]\nmissions = ["{MISSION}"]\nseeds = {{start = -1, count = 2}}\n')
    with pytest.raises(SweepConfigError, match="start >= 0"):
        load_sweep_config(path)


def test_a_stage_module_that_does_not_exist_is_a_config_error(tmp_path: Path) -> None:
    path = tmp_path / "stages.toml"
    path.write_text(f'[sweep]\nmissions = ["{MISSION}"]\nstages = "no_such_package.x:S"\n')
    with pytest.raises(SweepConfigError, match="no module 'no_such_package.x'"):
        load_sweep_config(path)


# ------------------------------------------------------------------------------ processes


def test_workers_exit_when_the_driver_is_killed(tmp_path: Path) -> None:
    path = write_config(tmp_path, params='approach = "left"',
                        plan="energy_weight = 0.5\nsleep = 0.4", seeds="{start = 0, count = 12}",
                        flights=None)
    out = tmp_path / "out"
    process = subprocess.Popen(
        [PYTHON, "-m", "stlmission.experiments.cli.main", "sweep", str(path), "--workers", "2",
         "--no-report", "--no-progress"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    children: list[psutil.Process] = []
    try:
        deadline = time.monotonic() + 120
        while not list((out / records.MANIFESTS).glob("*/*.json")):
            assert process.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
        children = psutil.Process(process.pid).children(recursive=True)
        assert len(children) >= 3  # the fork server and two workers (and a resource tracker)
        os.kill(process.pid, signal.SIGKILL)  # the driver alone
        process.wait()
        _, alive = psutil.wait_procs(children, timeout=5)
        assert alive == [], [p.pid for p in alive]
        finished = len(list((out / "runs").glob("*/*.parquet")))
        time.sleep(1.0)  # longer than a cell: a surviving worker would write one
        assert len(list((out / "runs").glob("*/*.parquet"))) == finished < 12
    finally:
        for child in children:
            if child.is_running():
                child.kill()
        if process.poll() is None:
            process.kill()
            process.wait()


def test_a_second_sweep_into_the_same_folder_refuses(tmp_path: Path, capsys) -> None:
    path = write_config(tmp_path, **ONE_CELL)
    out = tmp_path / "out"
    with output_lock(out, print):
        assert f"pid {os.getpid()} on " in (out / LOCK_FILE).read_text()
        assert _run(path) == 2
        err = capsys.readouterr().err
        assert f"another sweep (pid {os.getpid()} on " in err and str(out) in err
        with pytest.raises(OutputFolderBusyError):
            run_sweep(expand_cells(load_sweep_config(path)), out, SerialExecutor(),
                      progress=False)
    assert not (out / LOCK_FILE).exists()
    assert not (out / "runs").exists()  # the refused sweep wrote nothing


def test_a_stale_lock_of_a_dead_driver_is_taken_over(tmp_path: Path, capsys) -> None:
    path = write_config(tmp_path, **ONE_CELL)
    out = tmp_path / "out"
    out.mkdir()
    (out / LOCK_FILE).write_text("pid 999999 on elsewhere\n")  # no flock: its holder died
    assert _run(path) == 0
    err = capsys.readouterr().err
    assert f"took over the lock of {out} left by pid 999999 on elsewhere" in err
    assert not (out / LOCK_FILE).exists()


def test_an_output_path_that_is_a_file_is_a_usage_error(tmp_path: Path, capsys) -> None:
    path = write_config(tmp_path, **ONE_CELL)
    blocker = tmp_path / "blocker"
    blocker.write_text("")
    assert _run(path, "--out", str(blocker)) == 2
    err = capsys.readouterr().err
    assert f"cannot create the output folder '{blocker}'" in err and "Traceback" not in err
    assert blocker.read_text() == ""


# ------------------------------------------------------------------------------------ TLS


def test_tls_files_make_a_security_that_requires_encryption(tmp_path: Path) -> None:
    pem = {name: tmp_path / f"{name}.pem" for name in ("ca", "cert", "key")}
    for file in pem.values():
        file.write_text("-----BEGIN CERTIFICATE-----\n-----END CERTIFICATE-----\n")
    security = cluster_security(pem["ca"], pem["cert"], pem["key"])
    assert security.require_encryption is True
    assert security.tls_ca_file == str(pem["ca"])
    assert security.tls_client_cert == str(pem["cert"])
    assert security.tls_client_key == str(pem["key"])


@pytest.mark.parametrize(("address", "files", "words"), [
    ("tcp://127.0.0.1:8786", ("ca", "cert"), "must start with tls://"),
    ("tls://127.0.0.1:8786", ("cert",), "needs both --tls-ca-file and --tls-cert"),
    ("tls://127.0.0.1:8786", ("ca", "cert", "missing"), "does not exist"),
    (None, ("ca", "cert"), "are for --cluster"),
])
def test_tls_options_are_checked(tmp_path: Path, capsys, address: str | None,
                                 files: tuple[str, ...], words: str) -> None:
    path = write_config(tmp_path, **ONE_CELL)
    (tmp_path / "ca.pem").write_text("")
    (tmp_path / "cert.pem").write_text("")
    flags = {"ca": "--tls-ca-file", "cert": "--tls-cert", "missing": "--tls-key"}
    argv = ["sweep", str(path), "--dry-run"]
    if address is not None:
        argv += ["--cluster", address]
    for name in files:
        argv += [flags[name], str(tmp_path / f"{name}.pem")]
    assert main(argv) == 2
    assert words in capsys.readouterr().err


# ----------------------------------------------------------------------------- file modes


def test_record_files_get_the_umask_mode_not_0600(tmp_path: Path) -> None:
    path = write_config(tmp_path, **ONE_CELL)
    cells = expand_cells(load_sweep_config(path))
    out = Path(cells[0].output)
    previous = os.umask(0o022)
    try:
        run_sweep(cells, out, SerialExecutor(), progress=False)
    finally:
        os.umask(previous)
    written = [p for p in out.rglob("*") if p.is_file() and p.name != LOCK_FILE]
    assert any(p.suffix == ".parquet" for p in written)
    assert {oct(p.stat().st_mode & 0o777) for p in written} == {"0o644"}
    folders = [p for p in (out / "plan_cache").iterdir() if p.is_dir()]
    assert {oct(p.stat().st_mode & 0o777) for p in folders} == {"0o755"}
    assert pq.read_table(records.cell_files(out, cells[0])["runs"]).num_rows == 1


def test_sys_executable_is_the_venv() -> None:
    assert Path(PYTHON) == Path(sys.executable)
