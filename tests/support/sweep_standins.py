"""Stand-ins for the stages whose APIs may not exist yet, used by the sweep tests and the
sweep benchmark (``[sweep] stages = ".../support/sweep_standins.py:StandInStages"``).

`StandInStages` replaces only two stages, `PlannerStandIn` only the first; everything
else is real:

* ``solve`` -- **PLANNER STAND-IN** (for ``Mission.plan``): no IPOPT; a piecewise-linear
  trajectory through fixed waypoints of the handover geometry, scored by the real exact
  robustness. Options: ``energy_weight`` (shortens the stop, so w changes the plan and
  its energy), ``sleep`` [s] (make a cell slow), ``fail = true`` (the "solver" reports
  failure), ``crash = true`` (the planner raises).
* ``fly`` -- **SIMULATOR STAND-IN** (for ``runtime.simulate.simulate``): draws the
  flight's disturbances with the real `stlmission.runtime.disturbances` families, then
  returns the plan's samples with a seeded offset and seeded replanning events.

The risk stage (`analyse_risk`), the plan cache, the records (Parquet) and the executors
(process pool, Dask) are the real ones.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from types import SimpleNamespace
from typing import Any

import numpy as np
import pandas as pd

from stlmission.experiments.risk.analysis import piecewise_linear_trajectory
from stlmission.experiments.sweep.cells import FlightSpec
from stlmission.experiments.sweep.stages import FlightOutcome, Stages
from stlmission.mission import Mission

__all__ = ["PlannerStandIn", "StandInStages"]


class PlannerStandIn(Stages):
    """Real stages except the planner (module docstring): risk and flights are real."""

    def solve(self, mission: Mission, options: Mapping[str, Any]) -> Any:
        if options.get("sleep"):
            time.sleep(float(options["sleep"]))
        if options.get("crash"):
            raise RuntimeError("stand-in planner crashed on purpose")
        weight = float(options.get("energy_weight", 0.5))
        stop = 9.0 - 2.0 * weight
        waypoints = [(-1.8, 0.0, 1.0), (-1.8, 1.6, 1.2), (1.5, 1.6, 1.2), (1.5, 1.6, 1.2),
                     (1.0, 1.0, 1.0), (1.0, 1.0, 1.0)]
        times = [0.0, 2.0, 4.0, stop, stop + 3.0, mission.ir.steps * mission.ir.step]
        trajectory = piecewise_linear_trajectory(
            waypoints, times, mission.ir.step, mission.ir.steps * mission.ir.step,
            rotor_count=mission.ir.rotor_count)
        if mission.vehicle_path is not None:  # hover rotor forces, for the simulator
            from stlmission.compiler.vehicles.multirotor import hover_forces, load_vehicle

            forces = hover_forces(load_vehicle(mission.vehicle_path))
            for j, force in enumerate(np.asarray(forces, dtype=float), start=1):
                trajectory[f"xi_{j}"] = force
        speed2 = (trajectory[["v_x", "v_y", "v_z"]] ** 2).sum(axis=1)
        failed = bool(options.get("fail"))
        return SimpleNamespace(
            trajectory=trajectory,
            summary=pd.DataFrame([{"energy": float(speed2.sum() + stop),
                                   "iterations": 0}]),
            robustness=float(mission.robustness(trajectory)),
            status="Maximum_Iterations_Exceeded" if failed else "Solve_Succeeded",
            success=not failed,
            solve_time=0.001,
        )


class StandInStages(PlannerStandIn):
    """Real stages except the planner and the simulator (module docstring)."""

    def fly(self, mission: Mission, trajectory: pd.DataFrame, flight: FlightSpec, seed: int,
            config: Any) -> FlightOutcome:
        self.disturbances(mission, flight, seed)  # the real family draw (runtime)
        rng = np.random.default_rng(seed)
        flown = trajectory[["t", "p_x", "p_y", "p_z"]].copy()
        flown[["p_x", "p_y", "p_z"]] += rng.normal(0.0, 0.02, (len(flown), 3))
        events = int(rng.integers(1, 4))
        replans = pd.DataFrame({
            "time": np.sort(rng.uniform(0.0, float(flown["t"].iloc[-1]), events)),
            "reason": "deviation",
            "solve_time": rng.uniform(0.005, 0.05, events),
            "status": "ok",
            "fallback": False,
        })
        return FlightOutcome(flown, replans)
