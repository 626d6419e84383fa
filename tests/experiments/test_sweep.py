"""Sweep configs, execution (process pool and a real Dask LocalCluster), resume after
SIGKILL, failing cells, records and the report.

The planner and the simulator are the stand-ins of ``tests/support/sweep_standins.py``
(``StandInStages``: PLANNER STAND-IN and SIMULATOR STAND-IN); the risk analysis, the
plan cache, Parquet and the executors are real.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from stlmission.experiments.cli.main import main
from stlmission.experiments.risk import defaults as risk_defaults
from stlmission.experiments.sweep import records, stages
from stlmission.experiments.sweep.config import (
    SweepConfigError,
    expand_cells,
    load_sweep_config,
)
from stlmission.experiments.sweep.executors import DaskExecutor, ProcessPoolExecutor, SerialExecutor
from stlmission.experiments.sweep.report import write_report
from stlmission.experiments.sweep.run import run_sweep
from stlmission.mission import load_mission
from stlmission.runtime.disturbance_families import FAMILIES
from tests.support.paths import ROOT, SPECS
from tests.support.sweep_records import comparable_records

MISSION = ROOT / "specs" / "handover.stl"
STANDINS = ROOT / "tests" / "support" / "sweep_standins.py"
PYTHON = sys.executable


def write_config(tmp_path: Path, body: str = "", *, name: str = "t", seeds: str = "[0]",
                 params: str = 'approach = ["left", "front"]',
                 plan: str = "energy_weight = [0.0, 0.5]",
                 risk: str = 'samples = 300\nposition_variances = [0.125, 0.75]',
                 flights: str | None = 'families = [{kind = "gust", runs = 2}]') -> Path:
    text = f"""[sweep]
name = "{name}"
missions = ["{MISSION}"]
output = "out"
seeds = {seeds}
stages = "{STANDINS}:StandInStages"

[params]
{params}

[plan]
{plan}

[risk]
{risk}
"""
    if flights is not None:
        text += f"\n[flights]\n{flights}\n"
    path = tmp_path / f"{name}.toml"
    path.write_text(text + body)
    return path


# ------------------------------------------------------------------------------- configs


def test_expansion_is_product_times_zip_times_seeds(tmp_path: Path) -> None:
    path = write_config(tmp_path, seeds="{start = 3, count = 2}", body="""
[[zip]]
T_vr = ["5 s", "4 s", "3 s"]
T_ap = ["4 s", "5 s", "6 s"]
""")
    cells = expand_cells(load_sweep_config(path))
    assert len(cells) == 2 * 3 * 2 * 2  # approach x zip group x w x seeds
    combos = {(c.params_dict["approach"], c.params_dict["T_vr"], c.params_dict["T_ap"],
               c.plan_options_dict["energy_weight"], c.seed) for c in cells}
    assert len(combos) == len(cells)
    assert {(c.params_dict["T_vr"], c.params_dict["T_ap"]) for c in cells} == {
        ("5 s", "4 s"), ("4 s", "5 s"), ("3 s", "6 s")}  # zipped, not crossed
    assert {c.seed for c in cells} == {3, 4}
    assert len({c.cell_id for c in cells}) == len(cells)
    assert [c.index for c in cells] == list(range(len(cells)))
    # the same config expands to the same ids (resume depends on it)
    assert [c.cell_id for c in expand_cells(load_sweep_config(path))] == [
        c.cell_id for c in cells]
    assert cells[0].param_names == ("approach", "T_vr", "T_ap")


def test_cell_ids_ignore_unrelated_config_changes(tmp_path: Path) -> None:
    first = expand_cells(load_sweep_config(write_config(tmp_path, name="a")))
    second = expand_cells(load_sweep_config(write_config(
        tmp_path, name="a", params='approach = ["left", "front", "above"]')))
    assert {c.cell_id for c in first} < {c.cell_id for c in second}


def test_editing_the_vehicle_file_makes_the_cells_run_again(tmp_path: Path) -> None:
    # a finished cell is skipped on resume by its id: an edited vehicle must not be
    # mistaken for the one the cell was flown with
    mission_dir = tmp_path / "m"
    (mission_dir / "vehicles").mkdir(parents=True)
    shipped = (SPECS / "vehicles" / "tilted_hexarotor.toml").read_text()
    (mission_dir / "vehicles" / "tilted_hexarotor.toml").write_text(shipped)
    mission = mission_dir / "handover.stl"
    mission.write_text((SPECS / "handover.stl").read_text())
    config = tmp_path / "c.toml"
    config.write_text(f'[sweep]\nname = "c"\nmissions = ["{mission}"]\n')
    before = [c.cell_id for c in expand_cells(load_sweep_config(config))]
    assert before == [c.cell_id for c in expand_cells(load_sweep_config(config))]
    (mission_dir / "vehicles" / "tilted_hexarotor.toml").write_text(
        shipped.replace("mass = 2.25 ", "mass = 2.5 "))
    after = [c.cell_id for c in expand_cells(load_sweep_config(config))]
    assert len(after) == len(before) and not set(after) & set(before)


@pytest.mark.parametrize(("body", "line", "key", "words"), [
    ("[sweep]\nmissions = [\"{m}\"]\n[risk]\nsamples = -3\n", 4, "risk.samples",
     "positive integer"),
    ("[sweep]\nmissions = [\"nowhere.stl\"]\n", 2, "sweep.missions", "does not exist"),
    ("[sweep]\nmissions = [\"{m}\"]\n\n[params]\napproach = []\n", 5, "params.approach",
     "empty list"),
    ("[sweep]\nmissions = [\"{m}\"]\n[[zip]]\na = [1, 2]\nb = [1, 2, 3]\n", 5, "zip.0.b",
     "equal lengths"),
    ("[sweep]\nmissions = [\"{m}\"]\n[risk]\nbetas = [0.5, 1.5]\n", 4, "risk.betas",
     "strictly between 0 and 1"),
    ("[sweep]\nmissions = [\"{m}\"]\ncolour = 3\n", 3, "sweep.colour", "unknown key"),
    ("[sweep]\nmissions = [\"{m}\"]\n\n\n[plan]\nenergy_weight = [-1]\n", 6,
     "plan.energy_weight", "non-negative"),
    ("[sweep]\nmissions = [\"{m}\"]\n[flights]\nfamilies = [{{kind = \"hail\"}}]\n", 4,
     "flights.families.0.kind", "not a disturbance family"),
    ("[sweep]\nmissions = [\"{m}\"\n", 2, "", "not valid TOML"),
    ("[sweep]\nname = x y\nmissions = []\n", 2, "", "not valid TOML"),
    ("[sweep]\nmissions = [\"{m}\"]\n[risk]\nlevels = \"everything\"\n", 4, "risk.levels",
     "not a level set"),

    # a line separator in a comment is not a new line (TOML's lines, and an editor's)
    ("# notes\u2028more\n[sweep]\nmissions = [\"{m}\"]\n[risk]\nsamples = -3\n", 5,
     "risk.samples", "positive integer"),
])
def test_config_errors_name_file_line_and_key(tmp_path: Path, body: str, line: int, key: str,
                                              words: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(body.format(m=MISSION))
    with pytest.raises(SweepConfigError) as caught:
        load_sweep_config(path)
    error = caught.value
    assert error.span is not None and error.span.file == str(path)
    assert error.span.line == line, str(error)
    assert key in error.message and words in error.message
    assert str(error).startswith(f"{path}:{line}:")


def test_config_error_through_the_cli(tmp_path: Path, capsys) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(f'[sweep]\nmissions = ["{MISSION}"]\n[risk]\nsamples = 0\n')
    assert main(["sweep", str(path), "--dry-run"]) == 2
    err = capsys.readouterr().err
    assert f"{path}:4:1: error: risk.samples" in err
    assert "samples = 0" in err and "^" in err


def test_dry_run_prints_the_cells(tmp_path: Path, capsys) -> None:
    path = write_config(tmp_path)
    assert main(["sweep", str(path), "--dry-run"]) == 0
    out = capsys.readouterr().out
    cells = expand_cells(load_sweep_config(path))
    assert f"{len(cells)} cells" in out
    for cell in cells:
        assert cell.cell_id in out
    assert "approach=front" in out and "energy_weight=0.5" in out
    assert not (tmp_path / "out").exists()


def test_shipped_configs_expand(capsys) -> None:
    paper = expand_cells(load_sweep_config(ROOT / "specs" / "sweeps" / "paper.toml"))
    assert len(paper) == 12 * (1 + 50)  # a plan + risk cell and 50 flight cells per plan
    plans = [c for c in paper if c.part == "plan"]
    assert paper[:12] == plans  # plans first
    assert {(c.params_dict["approach"], c.plan_options_dict["energy_weight"],
             c.plan_options_dict["method"]) for c in plans} == {
        (a, w, m) for a in ("left", "front", "above") for w in (0.0, 0.5)
        for m in ("exact", "smooth")}
    assert all(c.risk.samples == 15000 and c.risk.levels == "paper" and c.risk.smooth
               for c in plans)
    flights = [c.flights.flights[0] for c in paper if c.part != "plan"]
    assert len(flights) == 600 and {f.family for f in flights} == {"gust"}
    assert len({f.ordinal for f in flights}) == 50
    quick = expand_cells(load_sweep_config(ROOT / "specs" / "sweeps" / "quick.toml"))
    assert len(quick) == 1 + 3 and quick[0].risk.samples == 2000
    assert main(["sweep", str(ROOT / "specs" / "sweeps" / "quick.toml"), "--dry-run"]) == 0


def test_flight_settings_parse_runtime_overrides(tmp_path: Path) -> None:
    runtime = tmp_path / "runtime.toml"
    runtime.write_text((ROOT / "runtime" / "runtime.toml").read_text())
    path = write_config(tmp_path, flights=f"""runtime_config = "{runtime}"
scenarios = []
families = [{{kind = "worker", runs = 2}}, {{kind = "gust"}}]
options = {{"replanner.t_c" = 0.2, monitor = {{zeta = 1}}, replanner = {{solver = "ipopt"}}}}""")
    flights = expand_cells(load_sweep_config(path))[0].flights
    assert [f.name for f in flights.flights] == ["worker000", "worker001", "gust000"]
    assert dict(flights.options) == {"replanner.t_c": "0.2", "monitor.zeta": "1",
                                     "replanner.solver": '"ipopt"'}
    assert flights.runtime_config == str(runtime)


# ----------------------------------------------------------------------------- execution


def test_failing_cells_are_rows_and_the_sweep_goes_on(tmp_path: Path) -> None:
    path = write_config(tmp_path, params='approach = ["left"]',
                        plan="fail = [false, true]\ncrash = [false, true]", flights=None)
    cells = expand_cells(load_sweep_config(path))
    out = Path(cells[0].output)
    result = run_sweep(cells, out, SerialExecutor(), progress=False)
    assert len(result.rows) == 4 and result.failed == 3
    runs = pd.read_parquet(out / "runs")
    by_status = runs.groupby("status").size().to_dict()
    assert by_status == {"ok": 1, "error": 2, "solver_failed": 1}
    errors = runs[runs["status"] == "error"]
    assert errors["error"].str.contains("RuntimeError: stand-in planner crashed").all()
    assert (errors["stage"] == "plan").all()
    failed = runs[runs["status"] == "solver_failed"]
    assert failed["error"].str.contains("Maximum_Iterations_Exceeded").all()
    # only the good cell has risk rows; the solver-failed one still has its plan row
    risk = pd.read_parquet(out / "risk")
    assert set(risk["run_id"]) == set(runs.loc[runs["status"] == "ok", "run_id"])
    plans = pd.read_parquet(out / "plans")
    assert set(plans["run_id"]) == set(runs.loc[runs["status"] != "error", "run_id"])
    assert not plans.loc[plans["status"] != "Solve_Succeeded", "success"].any()


def test_records_have_the_documented_columns(tmp_path: Path) -> None:
    path = write_config(tmp_path, params='approach = ["left"]', plan="energy_weight = 0.5")
    cells = expand_cells(load_sweep_config(path))
    out = Path(cells[0].output)
    run_sweep(cells, out, SerialExecutor(), progress=False)
    schema = (ROOT / "docs" / "sweeps.md").read_text().split("## Records", 1)[1]
    for kind in records.KINDS:
        frame = pd.read_parquet(out / kind)  # the documented way to read a dataset
        assert len(frame) > 0, kind
        for column in (*records.COMMON_COLUMNS, "param_approach"):
            assert column in frame.columns, (kind, column)
        assert (frame["run_id"] == cells[0].cell_id).all()
        assert (frame["mission"] == "handover").all()
        assert frame["mission_hash"].str.len().eq(16).all()
        assert (frame["package_version"] == __import__("stlmission").__version__).all()
        assert (frame["param_approach"] == "left").all()
        assert f"\n- `{kind}`: " in schema, kind
    for column in records.COMMON_COLUMNS:
        assert f"\n{column} " in schema, column
    risk = pd.read_parquet(out / "risk")
    assert {"level", "beta", "var", "var_lower", "var_upper", "cvar", "cvar_lower",
            "cvar_upper", "K"} <= set(risk.columns)
    assert set(risk["level"]) == {"var0.125", "var0.75"} and (risk["K"] == 300).all()
    runs = pd.read_parquet(out / "runs")
    assert {"status", "error", "stage", "wall_time", "plan_key", "risk_levels"} <= set(
        runs.columns)
    assert runs["risk_levels"].iloc[0] == 2 and runs["flights"].iloc[0] == 2
    assert set(pd.read_parquet(out / "flights")["flight"]) == {"gust000", "gust001"}


def test_plans_are_cached_across_runs_and_shared_by_seeds(tmp_path: Path) -> None:
    path = write_config(tmp_path, params='approach = ["left"]', plan="energy_weight = 0.5",
                        seeds="[0, 1, 2]", flights=None)
    cells = expand_cells(load_sweep_config(path))
    out = Path(cells[0].output)
    run_sweep(cells, out, SerialExecutor(), progress=False)
    runs = pd.read_parquet(out / "runs").sort_values("seed")
    assert runs["plan_cached"].tolist() == [False, True, True]
    assert runs["plan_key"].nunique() == 1
    assert len(list((out / "plan_cache").glob("[!.]*"))) == 1
    run_sweep(cells, out, SerialExecutor(), progress=False)  # a new run: all from the cache
    assert pd.read_parquet(out / "runs")["plan_cached"].all()
    risk = pd.read_parquet(out / "risk")
    assert len(risk) == 3 * 2 * 3  # seeds x levels x betas, no duplicates after a rerun


def test_local_cluster_gives_the_same_rows_as_the_process_pool(tmp_path: Path) -> None:
    path = write_config(tmp_path, params='approach = ["left", "front"]')
    cells = expand_cells(load_sweep_config(path))
    pool_out = tmp_path / "pool"
    dask_out = tmp_path / "dask"
    pool_cells = expand_cells(load_sweep_config(path), pool_out)
    dask_cells = expand_cells(load_sweep_config(path), dask_out)
    assert [c.cell_id for c in pool_cells] == [c.cell_id for c in cells]
    with ProcessPoolExecutor(2) as executor:
        pool = run_sweep(pool_cells, pool_out, executor, progress=False)
    with DaskExecutor(workers=2, processes=False) as executor:
        dask = run_sweep(dask_cells, dask_out, executor, progress=False)
    assert pool.failed == dask.failed == 0
    assert len(pool.rows) == len(dask.rows) == len(cells)
    left, right = comparable_records(pool_out), comparable_records(dask_out)
    assert set(left) == set(right) == set(records.KINDS)
    for kind in records.KINDS:
        pd.testing.assert_frame_equal(left[kind], right[kind], check_like=True, obj=kind)


def _runs_files(out: Path) -> dict[str, float]:
    return {p.stem: p.stat().st_mtime_ns for p in (out / "runs").glob("*/*.parquet")} if (
        out / "runs").is_dir() else {}


def _finished_runs(out: Path, cells) -> dict[str, float]:
    """The runs files of the cells that finished (their manifest written): a kill between
    a cell's runs record and its manifest leaves a cell that --resume rightly runs again."""
    files = _runs_files(out)
    return {cell.cell_id: files[cell.cell_id] for cell in cells
            if cell.cell_id in files and records.cell_state(out, cell).finished}


def test_resume_after_sigkill_loses_nothing_and_duplicates_nothing(tmp_path: Path) -> None:
    path = write_config(tmp_path, params='approach = ["left", "front"]',
                        plan="energy_weight = [0.0, 0.5]\nsleep = 0.6", seeds="[0, 1]")
    cells = expand_cells(load_sweep_config(path))
    out = Path(cells[0].output)
    command = [PYTHON, "-m", "stlmission.experiments.cli.main", "sweep", str(path), "--workers",
               "1", "--no-report", "--no-progress"]
    process = subprocess.Popen(command, start_new_session=True, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while len(_finished_runs(out, cells)) < 2 and time.monotonic() < deadline:
            assert process.poll() is None, process.communicate()
            time.sleep(0.05)
    finally:
        os.killpg(process.pid, signal.SIGKILL)  # the driver and its worker
        process.wait()
    before = _finished_runs(out, cells)
    assert 2 <= len(before) < len(cells)
    finished = comparable_records(out)
    resumed = subprocess.run([*command, "--resume"], capture_output=True, text=True,
                             timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert f"{len(before)} skipped" in resumed.stdout
    after = _finished_runs(out, cells)
    assert set(after) == {c.cell_id for c in cells}
    assert all(after[k] == v for k, v in before.items())  # finished cells were not rerun
    final = comparable_records(out)
    for kind in records.KINDS:
        frame = final[kind]
        keys = [c for c in ("run_id", "level", "beta", "semantics", "sample", "flight", "t",
                            "time") if c in frame.columns]
        assert not frame.duplicated(keys).any(), kind
        old = finished[kind]
        kept = frame[frame["run_id"].isin(before)].reset_index(drop=True)
        old = old[old["run_id"].isin(before)].reset_index(drop=True)
        pd.testing.assert_frame_equal(kept, old, obj=kind)
    assert len(final["runs"]) == len(cells)
    assert not list(out.rglob("*.tmp")) or all(p.name.startswith(".") for p in out.rglob("*.tmp"))


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_stops_cleanly_and_resume_finishes(tmp_path: Path) -> None:
    path = write_config(tmp_path, params='approach = ["left", "front"]',
                        plan="energy_weight = [0.0, 0.5]\nsleep = 0.8", flights=None)
    cells = expand_cells(load_sweep_config(path))
    out = Path(cells[0].output)
    command = [PYTHON, "-m", "stlmission.experiments.cli.main", "sweep", str(path), "--workers",
               "1", "--no-report", "--no-progress"]
    # Ctrl-C as in a terminal: a job started in the background of a script (CI, nohup)
    # inherits SIGINT ignored, and Python then keeps ignoring it (the sweep ran to the end)
    process = subprocess.Popen(command, start_new_session=True, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, preexec_fn=_default_sigint)
    deadline = time.monotonic() + 120
    while len(_runs_files(out)) < 1 and time.monotonic() < deadline:
        assert process.poll() is None, process.communicate()
        time.sleep(0.05)
    assert _runs_files(out), "no cell finished in 120 s"
    # 3 cells of >= 0.8 s each are still to run: the interrupt lands mid-sweep
    assert process.poll() is None, "the sweep ended before Ctrl-C"
    os.killpg(process.pid, signal.SIGINT)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130, err
    assert "interrupted" in err and "--resume" in err and "Traceback" not in err
    resumed = subprocess.run([*command, "--resume"], capture_output=True, text=True,
                             timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert len(pd.read_parquet(out / "runs")) == len(cells)


def test_cli_on_a_local_dask_cluster(tmp_path: Path, capsys) -> None:
    path = write_config(tmp_path, params='approach = "left"', flights=None)
    assert main(["sweep", str(path), "--local-cluster", "1", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "2 cells run, 0 failed" in out and "report: " in out
    assert main(["sweep", str(path), "--resume", "--workers", "0", "--no-report"]) == 0
    assert "0 cells run, 0 failed, 2 skipped" in capsys.readouterr().out


# -------------------------------------------------------------------------------- report


def test_report_is_written_from_the_parquet_files(tmp_path: Path, capsys) -> None:
    path = write_config(tmp_path, params='approach = ["left", "front"]')
    cells = expand_cells(load_sweep_config(path))
    out = Path(cells[0].output)
    run_sweep(cells, out, SerialExecutor(), progress=False)
    (out / "plan_cache").rename(tmp_path / "elsewhere")  # the report needs only records
    assert main(["report", str(out)]) == 0
    assert str(out / "report.html") in capsys.readouterr().out
    text = (out / "report.html").read_text()
    for heading in ("Runs", "Plans", "Energy comparison", "Risk", "Robustness under",
                    "Trajectories", "Replanning times"):
        assert heading in text, heading
    assert text.count("data:image/png;base64,") >= 6
    assert "could not draw" not in text
    custom = write_report(out, tmp_path / "r" / "custom.html")
    assert custom.is_file()


def test_report_of_an_empty_folder_is_a_usage_error(tmp_path: Path, capsys) -> None:
    assert main(["report", str(tmp_path)]) == 2
    assert "no sweep results" in capsys.readouterr().err


# ------------------------------------------------------------- the real stages, when built


@pytest.mark.slow
def test_real_simulator_flights_are_recorded(tmp_path: Path) -> None:
    """PLANNER STAND-IN, real risk analysis, real `runtime.simulate` with a real gust."""
    # 24 N toward the region behind the worker at 0.3 s: more than the force observer
    # rejects before rho_hat_crit drops, so the monitor triggers a recovery
    gust = tmp_path / "push.toml"
    gust.write_text("[[gust]]\nforce = [24.0, 0.0, 0.0]\nstart = 0.3\nduration = 1.0\n")
    path = write_config(tmp_path, params='approach = "left"', plan="energy_weight = 0.5",
                        flights=f'scenarios = ["{gust}"]')
    text = path.read_text().replace(":StandInStages", ":PlannerStandIn")
    path.write_text(text)
    cells = expand_cells(load_sweep_config(path))
    out = Path(cells[0].output)
    result = run_sweep(cells, out, SerialExecutor(), progress=False)
    assert result.failed == 0, result.rows
    flights = pd.read_parquet(out / "flights")
    replans = pd.read_parquet(out / "replans")
    assert {"t", "p_x", "ref_p_x", "rho_hat", "flight", "flight_seed"} <= set(flights.columns)
    assert {"time", "reason", "solve_time", "status", "fallback"} <= set(replans.columns)
    assert (flights["flight"] == "push").all() and len(replans) > 0
    # the flight's outcome rides on its rows: it completed, and how the mission fared
    assert (flights["status"] == "completed").all()
    assert flights["mission_robustness"].nunique() == 1
    assert np.isfinite(flights["mission_robustness"]).all()
    assert "Replanning times" in write_report(out).read_text()


@pytest.mark.slow
def test_quick_config_end_to_end_with_the_real_stages(tmp_path: Path) -> None:
    """The README's main command on the real planner (IPOPT), risk analysis and
    simulator, on two workers."""
    pytest.importorskip("stlmission.compiler.planning.planner")
    pytest.importorskip("stlmission.runtime.simulate")
    out = tmp_path / "quick"
    result = subprocess.run(
        [PYTHON, "-m", "stlmission.experiments.cli.main", "sweep",
         str(ROOT / "specs" / "sweeps" / "quick.toml"), "--out", str(out), "--workers", "2"],
        capture_output=True, text=True, timeout=1800)
    assert result.returncode == 0, result.stdout + result.stderr
    assert f"report: {out / 'report.html'}" in result.stdout
    runs = pd.read_parquet(out / "runs")
    assert (runs["status"] == "ok").all(), runs[["status", "error"]]
    # replans only where a flight triggered: quick.toml's random gusts (12-20 N) are
    # rejected by the force observer, so its flights fly without a recovery
    for kind in (k for k in records.KINDS if k != "replans"):
        assert len(pd.read_parquet(out / kind)) > 0, kind
    flights = pd.read_parquet(out / "flights")
    assert not (out / "replans").exists() or len(pd.read_parquet(out / "replans")) > 0
    # every configured flight of every cell is in the table
    assert flights.groupby(["run_id", "flight_seed"]).ngroups == int(runs["flights"].sum())


def test_task_granularity_gives_the_same_rows_in_more_cells(tmp_path: Path) -> None:
    """One cell per flight (for clusters): same records as one cell per plan, the plan
    solved once (the others read it from the cache under its lock)."""
    body = 'approach = ["left", "front"]'
    whole = write_config(tmp_path, name="whole", params=body)
    split = tmp_path / "split.toml"
    split.write_text(whole.read_text().replace('name = "whole"',
                                               'name = "whole"\ngranularity = "task"'))
    cells_whole = expand_cells(load_sweep_config(whole), tmp_path / "a")
    cells_split = expand_cells(load_sweep_config(split), tmp_path / "b")
    assert len(cells_whole) == 4 and len(cells_split) == 4 * (1 + 2)
    assert {c.part for c in cells_split} == {"plan", "flight:gust000", "flight:gust001"}
    with DaskExecutor(workers=2, processes=False) as executor:
        assert run_sweep(cells_split, tmp_path / "b", executor, progress=False).failed == 0
    run_sweep(cells_whole, tmp_path / "a", SerialExecutor(), progress=False)
    a, b = comparable_records(tmp_path / "a"), comparable_records(tmp_path / "b")
    for kind in ("plans", "trajectories", "risk", "samples", "flights", "replans"):
        left = a[kind].drop(columns=["run_id", "config_hash"])
        right = b[kind].drop(columns=["run_id", "config_hash"])
        keys = [c for c in ("param_approach", "energy_weight", "level", "beta", "sample",
                            "flight", "t", "time") if c in left.columns]
        pd.testing.assert_frame_equal(left.sort_values(keys).reset_index(drop=True),
                                      right.sort_values(keys).reset_index(drop=True),
                                      check_like=True, obj=kind)
    assert len(list((tmp_path / "b" / "plan_cache").glob("[!.]*"))) == 4


def test_a_failed_plan_is_solved_once_and_fails_its_flight_cells(tmp_path: Path) -> None:
    path = write_config(tmp_path, params='approach = "left"', plan="fail = true",
                        body="", flights='families = [{kind = "gust", runs = 3}]')
    path.write_text(path.read_text().replace('name = "t"', 'name = "t"\ngranularity = "task"'))
    cells = expand_cells(load_sweep_config(path))
    out = Path(cells[0].output)
    result = run_sweep(cells, out, SerialExecutor(), progress=False)
    assert result.failed == 4
    runs = pd.read_parquet(out / "runs")
    assert (runs["status"] == "solver_failed").all()
    assert runs.sort_values("part")["plan_cached"].tolist() == [True, True, True, False]
    assert len(pd.read_parquet(out / "plans")) == 1  # the plan cell's row only
    assert not (out / "flights").exists()


@pytest.mark.slow
def test_real_planner_plans_are_cached_by_content(tmp_path: Path) -> None:
    """Real `Stages` (IPOPT) on the small reach-avoid mission: solved once, then read."""
    from stlmission.experiments.sweep.stages import Stages

    stages = Stages()
    mission = stages.load(str(ROOT / "specs" / "examples" / "reach_avoid.stl"), {})
    first = stages.plan(mission, {"energy_weight": 0.1}, tmp_path)
    assert first.success and not first.cached and first.robustness > 0
    again = stages.plan(stages.load(str(ROOT / "specs" / "examples" / "reach_avoid.stl"), {}),
                        {"energy_weight": 0.1}, tmp_path)
    assert again.cached and again.key == first.key
    pd.testing.assert_frame_equal(again.trajectory, first.trajectory)
    assert again.robustness == first.robustness


def test_plan_options_table_reaches_the_cell_and_the_plan_key(tmp_path: Path) -> None:
    plain = expand_cells(load_sweep_config(write_config(tmp_path, name="a")))
    tuned = expand_cells(load_sweep_config(write_config(
        tmp_path, name="b", plan="energy_weight = [0.0, 0.5]\noptions = {nlp_substeps = 3}")))
    assert len(tuned) == len(plain)
    assert tuned[0].plan_options_dict == {"energy_weight": 0.0,
                                          "options": {"nlp_substeps": 3}}
    mission = load_mission(MISSION)
    keys = {stages.plan_key(mission, cell.plan_options_dict) for cell in plain}
    tuned_keys = {stages.plan_key(mission, cell.plan_options_dict) for cell in tuned}
    assert len(tuned_keys) == len(keys) == 2 and not keys & tuned_keys
    assert not {c.cell_id for c in plain} & {c.cell_id for c in tuned}


def test_plan_options_must_be_a_table(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(f'[sweep]\nmissions = ["{MISSION}"]\n[plan]\noptions = 3\n')
    with pytest.raises(SweepConfigError) as caught:
        load_sweep_config(path)
    assert caught.value.span.line == 4 and "plan.options" in caught.value.message


def test_risk_defaults_are_the_shared_ones(tmp_path: Path) -> None:
    cells = expand_cells(load_sweep_config(write_config(tmp_path, risk="levels = \"paper\"")))
    assert (cells[0].risk.samples, cells[0].risk.betas, cells[0].risk.delta) == (
        risk_defaults.SAMPLES, risk_defaults.BETAS, risk_defaults.DELTA)


def test_sweep_families_are_the_runtime_families(tmp_path: Path) -> None:
    runs = ", ".join(f'{{kind = "{name}", runs = 1}}' for name in FAMILIES)
    cells = expand_cells(load_sweep_config(write_config(
        tmp_path, flights=f"families = [{runs}]")))
    assert [f.family for f in cells[0].flights.flights] == list(FAMILIES)
