"""Benchmark: stlpy's seven scenarios planned by stlmission and by stlpy's solvers in one
run, both scored by stlmission's exact evaluator (needs ``.[bench]``; see README,
Benchmarks)."""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import statistics
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmarks.figures import RESULTS, Checks, finish
from stlmission.compiler.vehicles.kinematic import KinematicVehicle
from stlmission.mission import load_mission

ROOT = Path(__file__).resolve().parents[1]
SPECS = ROOT / "specs" / "benchmarks"
OUT = RESULTS / "stlpy.json"
BOUND_TOLERANCE = 1e-6


@dataclass(frozen=True)
class Scenario:
    """One stlpy scenario: its mission file and how stlpy builds it (examples/*.py)."""

    name: str
    x0: tuple[float, ...]
    samples: int  # stlpy's T: samples of its trajectory
    state_cost: tuple[float, ...]  # diagonal of stlpy's Q
    input_cost: tuple[float, ...]  # diagonal of stlpy's R

    def stlpy_scenario(self) -> Any:
        from stlpy import benchmarks as b

        if self.name == "reach_avoid":
            return b.ReachAvoid((7, 8, 8, 9), (3, 5, 4, 6), self.samples)
        if self.name == "either_or":
            return b.EitherOr((7, 8, 8, 9), (1, 2, 6, 7), (7, 8, 4.5, 5.5), (3, 5, 4, 6),
                              self.samples, 5)
        if self.name == "narrow_passage":
            return b.NarrowPassage(self.samples)
        if self.name == "random_multitarget":
            return b.RandomMultitarget(1, 5, 2, self.samples, seed=0)
        if self.name == "door_puzzle":
            return b.DoorPuzzle(self.samples, 2)
        if self.name == "stepping_stones":
            return b.SteppingStones(15, self.samples, seed=1)
        if self.name == "nonlinear_reach_avoid":
            return b.NonlinearReachAvoid((7.5, 8.5), 0.75, (3.5, 5), 1.5, self.samples)
        raise ValueError(self.name)


SCENARIOS = (
    Scenario("reach_avoid", (1.0, 2.0, 0, 0), 15, (0, 0, 0.1, 0.1), (0.1, 0.1)),
    Scenario("either_or", (2.0, 2.0, 0, 0), 20, (0, 0, 0.1, 0.1), (1.0, 1.0)),
    Scenario("narrow_passage", (3.0, 3.6, 0, 0), 25, (0, 0, 0.1, 0.1), (0.1, 0.1)),
    Scenario("random_multitarget", (5.0, 2.0, 0, 0), 25, (0, 0, 1e-3, 1e-3), (1e-3, 1e-3)),
    Scenario("door_puzzle", (6.0, 1.0, 0, 0), 30, (0, 0, 0, 0), (0, 0)),
    Scenario("stepping_stones", (2.0, 1.3, 0, 0), 20, (0, 0, 0, 0), (0, 0)),
    Scenario("nonlinear_reach_avoid", (1.0, 2.0, 0), 20, (0, 0, 0), (1e-3, 1e-3)),
)


def stlmission_row(scenario: Scenario, repeats: int) -> dict[str, Any]:
    mission = load_mission(SPECS / f"{scenario.name}.stl")
    plans = [mission.plan() for _ in range(repeats)]
    plan = plans[-1]
    return {"scenario": scenario.name, "tool": "stlmission", "solver": "exact (MILP + NLP)",
            "robustness": plan.robustness, "reported_robustness": plan.optimizer_robustness,
            "solve_s": statistics.median(p.total_time for p in plans),
            "iterations": plan.iterations, "status": plan.status, "bounds_kept": True,
            "success": bool(plan.success and plan.robustness > 0),
            "global_optimum": plan.global_optimum, "milp_robustness": plan.guess_robustness}


def stlpy_solvers() -> dict[str, type]:
    """The stlpy solver classes that import here, by name.

    stlpy 0.3.0's ``stlpy/solvers/__init__.py`` imports every solver and fails on
    ``pydrake.solvers.branch_and_bound`` with a recent Drake; registering the two solver
    packages as bare packages (their ``__path__`` only, without running that ``__init__``)
    lets each solver module import on its own. Its Drake smooth solver imports
    ``pydrake.solvers.all``, which recent Drake folded into ``pydrake.solvers``: aliased.
    """
    import importlib
    import sys
    import types

    import stlpy

    for package in ("stlpy.solvers", "stlpy.solvers.drake"):
        if package not in sys.modules:
            module = types.ModuleType(package)
            module.__path__ = [str(Path(stlpy.__file__).parent / package.split(".", 1)[1]
                                   .replace(".", "/"))]
            sys.modules[package] = module
    with contextlib.suppress(ImportError):
        import pydrake.solvers

        sys.modules.setdefault("pydrake.solvers.all", pydrake.solvers)
    solvers = {}
    wanted = {"scipy gradient (SLSQP)": ("stlpy.solvers.scipy.gradient_solver",
                                         "ScipyGradientSolver"),
              "drake smooth": ("stlpy.solvers.drake.drake_smooth", "DrakeSmoothSolver")}
    for name, (module_name, class_name) in wanted.items():
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                solvers[name] = getattr(importlib.import_module(module_name), class_name)
        except ImportError as error:
            print(f"stlpy {name}: not available here ({error})")
    return solvers


def stlpy_rows(scenario: Scenario, repeats: int) -> list[dict[str, Any]]:
    mission = load_mission(SPECS / f"{scenario.name}.stl")
    vehicle = mission.compiled.vehicle
    built = scenario.stlpy_scenario()
    spec, system = built.GetSpecification(), built.GetSystem()
    rows = []
    for name, solver_class in stlpy_solvers().items():
        times, result = [], None
        for _ in range(repeats):
            # timed from building the program, as stlmission's time includes its build
            started = time.perf_counter()
            with contextlib.redirect_stdout(io.StringIO()):
                solver = solver_class(spec, system, np.array(scenario.x0), scenario.samples,
                                      verbose=False)
                if name.startswith("drake"):
                    solver.AddControlBounds(vehicle.input_lower, vehicle.input_upper)
                    solver.AddStateBounds(vehicle.state_lower, vehicle.state_upper)
                solver.AddQuadraticCost(np.diag(scenario.state_cost),
                                        np.diag(scenario.input_cost))
                result = solver.Solve()
            times.append(time.perf_counter() - started)
        x, u, reported = result[0], result[1], result[2]
        row = {"scenario": scenario.name, "tool": "stlpy", "solver": name,
               "solve_s": statistics.median(times), "iterations": None,
               "reported_robustness": float(reported) if reported is not None else math.nan,
               "global_optimum": False, "milp_robustness": math.nan}
        if x is None:
            row.update(robustness=-math.inf, status="no solution", bounds_kept=False,
                       success=False)
        else:
            table = _table(vehicle, x, u, mission.ir.step)
            exact = float(mission.robustness(table))
            kept = bool(np.all(x >= vehicle.state_lower[:, None] - BOUND_TOLERANCE)
                        and np.all(x <= vehicle.state_upper[:, None] + BOUND_TOLERANCE)
                        and np.all(u[:, :-1] >= vehicle.input_lower[:, None] - BOUND_TOLERANCE)
                        and np.all(u[:, :-1] <= vehicle.input_upper[:, None] + BOUND_TOLERANCE))
            # success asks only exact robustness > 0: the scipy solver cannot take bounds
            row.update(robustness=exact, status="returned", bounds_kept=kept,
                       success=bool(exact > 0))
        rows.append(row)
    return rows


def _table(vehicle: KinematicVehicle, x: np.ndarray, u: np.ndarray, step: float) -> pd.DataFrame:
    """stlpy's x (n, T), u (m, T) as a trajectory table of our columns."""
    table = {"t": np.arange(x.shape[1]) * step}
    table.update({c: x[i] for i, c in enumerate(vehicle.state_columns)})
    table.update({c: u[i] for i, c in enumerate(vehicle.input_columns)})
    return pd.DataFrame(table)


def warm_up() -> None:
    """One untimed solve per tool, so no timed row pays for first imports and plugins."""
    stlmission_row(SCENARIOS[0], 1)
    stlpy_rows(SCENARIOS[0], 1)


def run(names: list[str] | None = None, repeats: int = 1, out: Path = OUT
        ) -> dict[str, Any]:
    """Plans each scenario of ``names`` (default all seven) with both tools, ``repeats``
    times each (median solve time [s]); checks every stlmission plan verifies > 0."""
    warm_up()
    rows = []
    for scenario in SCENARIOS:
        if names and scenario.name not in names:
            continue
        for row in [stlmission_row(scenario, repeats), *stlpy_rows(scenario, repeats)]:
            rows.append(row)
            print(json.dumps(row))
    by_scenario = {}
    for row in rows:
        by_scenario.setdefault(row["scenario"], []).append(row)
    verdicts = {}
    for name, group in by_scenario.items():
        ours = next(r for r in group if r["tool"] == "stlmission")
        theirs = [r for r in group if r["tool"] == "stlpy" and r["success"]]
        fastest = min((r["solve_s"] for r in theirs), default=math.inf)
        verdicts[name] = {"stlmission_success": ours["success"],
                          "stlpy_fastest_success_s": fastest,
                          "no_slower_than_stlpy": ours["solve_s"] <= fastest}
    checks = Checks()
    failed = [r["scenario"] for r in rows if r["tool"] == "stlmission" and not r["success"]]
    checks.require("stlmission_verified_positive", not failed,
                   f"not verified > 0: {', '.join(failed)}")
    figures = finish(out, {"rows": rows, "verdicts": verdicts, "repeats": repeats}, checks)
    print(_summary(rows))
    for name, verdict in verdicts.items():
        print(f"{name}: stlmission {'solved' if verdict['stlmission_success'] else 'FAILED'}; "
              f"fastest successful stlpy solver {verdict['stlpy_fastest_success_s']:.3g} s; "
              f"stlmission no slower: {verdict['no_slower_than_stlpy']}")
    return figures


def _summary(rows: list[dict[str, Any]]) -> str:
    frame = pd.DataFrame(rows)[["scenario", "tool", "solver", "robustness", "solve_s",
                                "iterations", "success", "bounds_kept"]]
    return frame.to_string(index=False, float_format=lambda v: f"{v:.4g}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", help="comma-separated names (default: all seven)")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    run(args.scenarios.split(",") if args.scenarios else None, args.repeats, args.out)


if __name__ == "__main__":
    main()
