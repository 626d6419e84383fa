"""`stlmission simulate`: fly a plan in closed loop with disturbances and the replanner."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import pandas as pd

from stlmission.compiler.vehicles.articulated import ArticulatedVehicle
from stlmission.compiler.vehicles.multirotor import Vehicle
from stlmission.experiments.cli.main import EXIT_CODES, UsageError, parse_overrides
from stlmission.experiments.cli.plan import check_rerun_file
from stlmission.experiments.risk.plan_folder import check_plan_mission, read_plan_source
from stlmission.experiments.trajectory_grid import on_mission_grid
from stlmission.experiments.trajectory_io import read_trajectory, write_table_atomic
from stlmission.mission import Mission, load_mission
from stlmission.runtime.config import RuntimeConfigError, load_runtime_config
from stlmission.runtime.disturbance_families import random_gusts
from stlmission.runtime.disturbances import (
    DisturbanceError,
    Disturbances,
    disturbances_from_table,
    load_disturbances,
)
from stlmission.runtime.joint_reference import joint_columns
from stlmission.runtime.reference import input_columns, state_columns
from stlmission.runtime.simulate import simulate, summary_json


def register(subparsers) -> None:
    """Add the ``simulate`` subcommand."""
    command = subparsers.add_parser(
        "simulate", help="fly a plan in closed loop with disturbances and replanning",
        epilog=EXIT_CODES, formatter_class=argparse.RawDescriptionHelpFormatter)
    command.add_argument("mission", type=Path)
    command.add_argument("--plan", type=Path, required=True, metavar="DIR",
                         help="a plan directory (trajectory.parquet) or a trajectory file")
    command.add_argument("--disturbance", type=Path, action="append", metavar="FILE",
                         help="a disturbance file (TOML, see specs/disturbances/); repeatable")
    command.add_argument("--gust", action="append", metavar="FX,FY,FZ,START,DURATION",
                         help="a gust [N, N, N, s, s] in the world frame; repeatable")
    command.add_argument("--random-gusts", type=int, default=0, metavar="COUNT",
                         help="add COUNT random gusts drawn with --seed")
    command.add_argument("--seed", type=int, default=0,
                         help="random seed (>= 0) of --random-gusts and the flight's random draws")
    command.add_argument("--config", type=Path, metavar="FILE",
                         help="runtime config (default specs/runtime.toml)")
    command.add_argument("--set", action="append", metavar="NAME=VALUE",
                         help="override a mission param, e.g. --set approach=left "
                              "(as in check, plan and risk)")
    command.add_argument("--runtime", action="append", metavar="SECTION.KEY=VALUE",
                         help="override a runtime setting, e.g. --runtime replanner.t_c=0.2")
    # removed: its name clashed with --set of the other commands; the error points at both
    command.add_argument("--param", action="append", help=argparse.SUPPRESS)
    command.add_argument("--no-replan", action="store_true",
                         help="monitor only: log triggers, never replan")
    command.add_argument("--allow-mismatch", action="store_true",
                         help="fly a plan folder made for other params or another mission "
                         "text (default: an error naming the differing params)")
    command.add_argument("--no-figures", action="store_true")
    command.add_argument("--out", type=Path, default=Path("simulate_out"), metavar="DIR")
    command.add_argument("--rerun", type=Path, default=None, metavar="FILE.rrd",
                         help="also write the flight as a Rerun recording for the 3-D viewer "
                              "(pip install 'stlmission[viewer]')")
    command.set_defaults(run=run_simulate)


def _gust(text: str) -> Disturbances:
    """A ``--gust`` as a disturbance file's ``[[gust]]`` table, checked the same way."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 5:
        raise UsageError(f"--gust expects 5 numbers FX,FY,FZ,START,DURATION, got '{text}'")
    table = {"gust": [{"force": values[0:3], "start": values[3], "duration": values[4]}]}
    return disturbances_from_table(table, f"--gust {text}")


def _mission_overrides(args: argparse.Namespace) -> dict[str, str]:
    """``--set`` mission params; ``--param`` (removed) and a dotted runtime key given to
    ``--set`` are errors pointing at the right flag."""
    if args.param:
        raise UsageError(f"--param {args.param[0]}: that flag was removed; mission params are "
                         "--set NAME=VALUE (as in check, plan and risk), runtime settings "
                         "--runtime SECTION.KEY=VALUE")
    overrides = parse_overrides(args.set)
    for name in overrides:
        if "." in name:
            raise UsageError(f"--set {name}: mission params have no "
                             f"dots; a runtime setting is --runtime {name}=VALUE")
    return overrides


def run_simulate(args: argparse.Namespace) -> int:
    """Run the flight, print events and summary, write tables and figures."""
    check_numbers(args)
    mission = load_mission(args.mission, _mission_overrides(args))
    plan_path = args.plan / "trajectory.parquet" if args.plan.is_dir() else args.plan
    if not plan_path.exists():
        raise UsageError(f"{plan_path}: no such plan; run `stlmission plan` first or give a "
                         "trajectory file")
    # a plan off the mission's grid (too short, unsorted, a gap) would be flown as if it
    # were the mission's: the shared check refuses it or resamples a finer grid; it checks
    # the columns the flight reads too (the state, and the inputs when the file has them),
    # not only the formula's: a NaN rotor force would be flown as it is
    table = _plan_table(args, mission, plan_path)
    flown: list[str] = []
    if isinstance(mission.compiled.vehicle, Vehicle | ArticulatedVehicle):
        # (a kinematic vehicle is refused by the flight itself: it has no rotors)
        n = mission.compiled.rotor_count
        inputs = input_columns(n) if set(input_columns(n)) <= set(table.columns) else []
        flown = [*state_columns(n), *inputs]
        if isinstance(mission.compiled.vehicle, ArticulatedVehicle):
            # the arm follows the plan's joint angles, rates and torques
            flown += joint_columns(tuple(j.name for j in mission.compiled.vehicle.joints))
    plan, note = on_mission_grid(table, mission.compiled, str(plan_path), flown)
    if note:
        print(f"stlmission: note: {note}", file=sys.stderr)
    check_rerun_file(args.rerun)
    try:
        config = load_runtime_config(args.config, _runtime_overrides(args.runtime))
    except RuntimeConfigError as error:
        raise UsageError(str(error)) from None
    disturbances = Disturbances()
    try:
        for path in args.disturbance or ():
            disturbances = disturbances + load_disturbances(path)
        for text in args.gust or ():
            disturbances = disturbances + _gust(text)
    except DisturbanceError as error:
        raise UsageError(str(error)) from None
    if args.random_gusts:
        disturbances = disturbances + random_gusts(args.seed, args.random_gusts,
                                                   config.random.get("gusts"))
    try:
        flight = simulate(mission.compiled, plan, disturbances, args.seed, config,
                          replan=not args.no_replan)
    except (DisturbanceError, ValueError) as error:
        raise UsageError(str(error)) from None

    print(f"{mission.name}: flew {plan_path} with {flight.summary['disturbances']}")
    for event in flight.events:
        print("  " + event.describe())
    if not flight.events:
        print("  no triggers")
    robustness = flight.summary["mission_robustness"]
    if not math.isnan(robustness):
        verdict = "satisfied" if flight.summary["mission_satisfied"] else "VIOLATED"
        print(f"  mission robustness {robustness:.4f} against where the worker really was: "
              f"{verdict}")
    if flight.summary["status"] == "diverged":
        print(f"  DIVERGED at t={flight.summary['diverged_at']:.2f} s: "
              f"{flight.summary['reason']}; the flight ends there")
    print("summary:")
    for key, value in flight.summary.items():
        text = f"{value:.4g}" if isinstance(value, float) and not math.isnan(value) else value
        print(f"  {key:<26} {text}")

    args.out.mkdir(parents=True, exist_ok=True)
    write_table_atomic(flight.table, args.out / "flight.parquet")
    write_table_atomic(flight.events_table(), args.out / "replans.parquet")
    replans = [args.out / f"mission_plan_{index}.parquet" for index in flight.mission_plans]
    for path, table in zip(replans, flight.mission_plans.values(), strict=True):
        write_table_atomic(table, path)
    (args.out / "summary.json").write_text(summary_json(flight.summary))
    if not args.no_figures:
        from stlmission.experiments.figures.flight import plot_flight, plot_solve_times

        plot_flight(flight, mission, args.out / "flight.png")
        plot_solve_times(flight.events, args.out / "solve_times.png")
    if args.rerun is not None:
        from stlmission.experiments.viewer.rerun_export import export_flight

        export_flight(mission, plan, flight, args.rerun)
    print(f"wrote {args.out}/flight.parquet, replans.parquet, summary.json"
          + "".join(f", {path.name}" for path in replans)
          + ("" if args.no_figures else ", flight.png, solve_times.png")
          + ("" if args.rerun is None else f", {args.rerun}"))
    return 1 if flight.summary["status"] == "diverged" else 0


def check_numbers(args: argparse.Namespace) -> None:
    """``--seed`` and ``--random-gusts`` in range before anything is read (`UsageError`
    naming the flag, worded as `risk` words its own)."""
    if args.seed < 0:
        raise UsageError(f"--seed must be a non-negative integer, got {args.seed}")
    if args.random_gusts < 0:
        raise UsageError(f"--random-gusts must be a non-negative integer, got "
                         f"{args.random_gusts}")


def _plan_table(args: argparse.Namespace, mission: Mission, plan_path: Path) -> pd.DataFrame:
    """The trajectory of ``--plan``: a plan folder's trajectory.parquet, checked against its
    plan.parquet (the same plan, made for this mission and params, as `risk` checks it;
    ``--allow-mismatch`` flies it anyway with a note), or a bare trajectory file as it is."""
    if not args.plan.is_dir():
        return read_trajectory(plan_path)
    source = read_plan_source(args.plan, None)
    note = check_plan_mission(source, mission.compiled, args.allow_mismatch, "fly")
    if note is not None:
        print(f"stlmission: note: {note}", file=sys.stderr)
    return source.trajectory


def _runtime_overrides(items: list[str] | None) -> dict[str, str]:
    """``--runtime SECTION.KEY=VALUE`` items as a mapping."""
    overrides: dict[str, str] = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise UsageError(f"--runtime expects section.key=value, got '{item}'")
        overrides[name.strip()] = value.strip()
    return overrides
