"""Recovery solves under the paper's triggers and under ours, on gusts aimed to trigger.

Issue 15, part 6: seeded gusts aimed at the planned handover's critical boundary where its
margin is smallest (`AimedGusts`), flown with ``lookahead = 0`` (the paper's checks only:
deviation > zeta or rho_hat_crit < kappa_crit every T_e) and with the shipped
predicted-margin lookahead, the same seeds, until each set has at least N recovery solves
(see README, Benchmarks).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from benchmarks.bench_replanner import lateral_authority
from benchmarks.figures import RESULTS, Checks, finish
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.mission import load_mission
from stlmission.runtime.config import RuntimeConfig, load_runtime_config
from stlmission.runtime.disturbances import Disturbances, Gust
from stlmission.runtime.monitor import CriticalSet
from stlmission.runtime.replanner import RecoveryProblem, RecoveryResult
from stlmission.runtime.simulate import Event, Flight, recovery_problem, simulate

ROOT = Path(__file__).resolve().parents[1]
OUT = RESULTS / "recovery.json"
# the paper's triggers raise these reasons only; "predicted" is ours (lookahead > 0)
PAPER_REASONS = frozenset({"deviation", "robustness", "deviation+robustness", "resume"})
GRADIENT_STEP = 1e-3  # [m] central differences of rho_hat_crit (piecewise linear in position)
CLOCKS = ("cpu", "wall")


class ClockedProblem:
    """A recovery problem whose every solve is timed twice: the CPU time [s] of the whole
    ``solve`` call (``time.process_time``: setting the problem up and solving it, what it
    takes on a core of its own) and its wall-clock time. With ``clock = "cpu"`` the result
    carries the CPU time as ``solve_time``, so the flight judges the budget t_c on it
    rather than on a wall clock that a shared machine stretches; ``"wall"`` leaves the
    runtime's own wall-clock time of the solver call (as ``stlmission simulate``).

    Args:
        problem: The built recovery problem.
        clock: "cpu" or "wall".
    """

    def __init__(self, problem: RecoveryProblem, clock: str):
        if clock not in CLOCKS:
            raise ValueError(f"clock: expected one of {list(CLOCKS)}, got {clock!r}")
        self.problem = problem
        self.clock = clock
        self.timings: list[tuple[float, float, float]] = []  # (cpu, wall, solver wall) [s]

    def forget(self) -> None:
        """Starts a new flight: the next solve is warm-started from the plan."""
        self.problem.forget()

    def solve(self, *arguments: Any, **keywords: Any) -> RecoveryResult:
        """`RecoveryProblem.solve`, timed (see the class docstring)."""
        cpu, wall = time.process_time(), time.perf_counter()
        result = self.problem.solve(*arguments, **keywords)
        cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
        self.timings.append((cpu, wall, result.solve_time))
        return dataclasses.replace(result, solve_time=cpu) if self.clock == "cpu" else result


@dataclass(frozen=True)
class AimedGusts:
    """The ranges of the aimed gust family: up to ``count`` step gusts per seed.

    Each gust has a *target*: one of the monitor's check times (multiples of T_e after the
    plan's start) at which the plan's own rho_hat_crit is at most ``margin_max`` [m], at
    least ``separation`` [s] from the other gusts' targets (so that each gust meets a
    vehicle back on its plan). It pushes from the plan's position there toward the nearest
    critical boundary (the horizontal part of -grad rho_hat_crit, turned by at most
    ``spread`` [rad]) with a force in [``force_min``, ``force_max``] [N], starting ``lead``
    [s] before the target (the tracking error peaks about 0.5 s after a step gust's onset)
    and lasting ``duration`` [s]. The forces stay below the vehicle's steady lateral
    authority (35.5 N tilted by up to 1 rad, `lateral_authority`): every gust can be
    rejected by some controller.
    """

    count: int = 3
    separation: float = 4.0
    force_min: float = 28.0
    force_max: float = 34.0
    lead_min: float = 0.4
    lead_max: float = 0.8
    duration_min: float = 1.0
    duration_max: float = 2.5
    margin_max: float = 0.8
    spread: float = 0.35


def plan_positions(plan: pd.DataFrame, times: np.ndarray) -> np.ndarray:
    """The plan's positions [m] at ``times`` [s], (len(times), 3), linearly interpolated."""
    t = plan["t"].to_numpy(dtype=float)
    return np.column_stack([np.interp(times, t, plan[c].to_numpy(dtype=float))
                            for c in ("p_x", "p_y", "p_z")])


def target_times(plan: pd.DataFrame, critical: CriticalSet, frames: dict[str, FramePose],
                 period: float, margin_max: float) -> np.ndarray:
    """The check times [s] (every ``period`` after the plan's start, to its end) at which
    the plan's rho_hat_crit is at most ``margin_max`` [m]."""
    start, end = float(plan["t"].iloc[0]), float(plan["t"].iloc[-1])
    checks = start + period * np.arange(1, math.floor((end - start) / period + 1e-9) + 1)
    margins = critical.margins_along(plan_positions(plan, checks), frames)
    return checks[margins <= margin_max]


def toward_boundary(position: np.ndarray, critical: CriticalSet,
                    frames: dict[str, FramePose]) -> np.ndarray:
    """The horizontal unit vector along which rho_hat_crit falls fastest at ``position``."""
    gradient = np.zeros(3)
    for axis in range(2):
        step = np.zeros(3)
        step[axis] = GRADIENT_STEP
        gradient[axis] = (critical.margin(position + step, frames)
                          - critical.margin(position - step, frames)) / (2 * GRADIENT_STEP)
    norm = float(np.linalg.norm(gradient))
    if norm == 0.0:
        raise ValueError(f"rho_hat_crit is flat horizontally at {position.tolist()}")
    return -gradient / norm


def aimed_gusts(seed: int, plan: pd.DataFrame, critical: CriticalSet,
                frames: dict[str, FramePose], period: float,
                ranges: AimedGusts = AimedGusts()) -> Disturbances:
    """Seed ``seed`` of the aimed gust family (`AimedGusts`) on ``plan``; ``period`` is the
    monitor's T_e [s].

    Raises:
        ValueError: The plan's margin never comes down to ``ranges.margin_max``.
    """
    candidates = target_times(plan, critical, frames, period, ranges.margin_max)
    if not candidates.size:
        raise ValueError(f"the plan's rho_hat_crit never falls to {ranges.margin_max} m at a "
                         "check: no gust can be aimed")
    rng = np.random.default_rng(seed)
    targets: list[float] = []
    for candidate in rng.permutation(candidates):
        if len(targets) < ranges.count and all(
                abs(candidate - t) >= ranges.separation for t in targets):
            targets.append(float(candidate))
    gusts = []
    for target in sorted(targets):
        normal = toward_boundary(plan_positions(plan, np.array([target]))[0], critical, frames)
        turn = rng.uniform(-ranges.spread, ranges.spread)
        cos, sin = math.cos(turn), math.sin(turn)
        force = rng.uniform(ranges.force_min, ranges.force_max) * np.array(
            [cos * normal[0] - sin * normal[1], sin * normal[0] + cos * normal[1]])
        start = max(0.0, target - rng.uniform(ranges.lead_min, ranges.lead_max))
        gusts.append(Gust((float(force[0]), float(force[1]), 0.0), round(start, 6),
                          float(rng.uniform(ranges.duration_min, ranges.duration_max))))
    return Disturbances(gusts=gusts, sources=[
        f"aimed_gusts(seed={seed}, targets={', '.join(f'{t:g}' for t in sorted(targets))} s)"])


def solve_row(seed: int, event: Event, timing: tuple[float, float, float], flight: Flight,
              critical: CriticalSet, frames: dict[str, FramePose], config: RuntimeConfig
              ) -> dict[str, Any]:
    """One recovery solve: its trigger, its times [ms] (``solve_time_ms`` on the clock the
    flight judged the budget by, and the CPU, wall and solver-call wall times of
    `ClockedProblem`), and whether its plan keeps kappa_crit (verified rho_hat_crit of the
    recovery trajectory: from its first step, and from the end of the margin ramp on)."""
    kappa = config.monitor.kappa_crit
    after_ramp = math.nan
    if not event.fallback:
        segment = flight.recoveries[event.index]
        later = segment.times >= event.t_start + config.replanner.margin_ramp_time - 1e-9
        after_ramp = float(critical.margins_along(segment.states[later, 0:3], frames).min())
    return {
        "seed": seed, "time_s": event.time, "reason": event.reason,
        "rho_hat_at_trigger": event.rho_hat_before,
        "rho_hat_predicted_start": event.rho_hat_predicted,
        "plan_margin": event.rho_hat_after, "plan_margin_after_ramp": after_ramp,
        "solve_time_ms": 1e3 * event.solve_time, "cpu_ms": 1e3 * timing[0],
        "wall_ms": 1e3 * timing[1], "solver_wall_ms": 1e3 * timing[2],
        "iterations": event.iterations,
        "status": event.status, "fallback": event.fallback,
        "solver_failed": not event.success,
        "keeps_kappa": bool(not event.fallback and event.rho_hat_after >= kappa - 1e-6),
        "keeps_kappa_after_ramp": bool(not event.fallback and after_ramp >= kappa - 1e-6),
    }


def gust_ends_in_recovery(gusts: list[Gust], events: list[Event]) -> bool:
    """A gust stopped while a recovery (planned against the force of its trigger) was
    being flown."""
    return any(not e.fallback and e.t_start <= gust.start + gust.duration < e.t_reconnect
               for gust in gusts for e in events)


@dataclass(frozen=True)
class Settings:
    """What both sets share: recovery solves to collect per set, the most flights per set,
    runtime overrides, the budget's clock (`ClockedProblem`) and the gust family."""

    solves: int = 50
    max_flights: int = 400
    overrides: tuple[tuple[str, str], ...] = ()
    clock: str = "cpu"
    ranges: AimedGusts = AimedGusts()

    def config(self, lookahead: float | None) -> RuntimeConfig:
        """The runtime config with the overrides and, unless None, this lookahead [s]."""
        config = load_runtime_config(overrides=dict(self.overrides))
        return config if lookahead is None else config.replace(monitor={"lookahead": lookahead})


def first_intrusion(table: pd.DataFrame) -> tuple[float | None, str]:
    """The time [s] of a flight's first recorded sample with rho_hat_crit < 0 and the
    reference it was tracking then ("nominal", "recovery" or "fallback"); (None, "")
    when it never intruded."""
    inside = table["rho_hat"].to_numpy() < 0.0
    if not inside.any():
        return None, ""
    first = int(np.argmax(inside))
    return float(table["t"].iloc[first]), str(table["segment"].iloc[first])


def fly_set(label: str, plan: pd.DataFrame, lookahead: float | None,
            settings: Settings) -> dict[str, Any]:
    """Flies seeds 0, 1, ... of the aimed family on ``plan`` with the monitor's
    ``lookahead`` [s] (None: the configured one) until at least ``settings.solves``
    recovery solves are collected (or ``settings.max_flights`` flights); the set's
    figures, one row per flight and one per solve. Runs in a worker process too."""
    mission = load_mission(ROOT / "specs" / "handover.stl")
    config = settings.config(lookahead)
    problem = ClockedProblem(recovery_problem(mission.compiled, config), settings.clock)
    critical, frames = CriticalSet.from_mission(mission.compiled), mission.frame_poses()
    kappa = config.monitor.kappa_crit
    ranges, solves, max_flights = settings.ranges, settings.solves, settings.max_flights
    flights: list[dict[str, Any]] = []
    rows: list[dict[str, Any]] = []
    seed = 0
    while len(rows) < solves and seed < max_flights:
        gusts = aimed_gusts(seed, plan, critical, frames, config.monitor.T_e, ranges)
        first = len(problem.timings)
        flight = simulate(mission.compiled, plan, gusts, seed, config,
                          replanner=problem)  # type: ignore[arg-type]  # a timed RecoveryProblem
        events = [e for e in flight.events if e.kind == "recovery" and e.status != "monitor only"]
        timings = problem.timings[first:]
        if len(timings) != len(events):
            raise AssertionError(f"seed {seed}: {len(events)} recovery events but "
                                 f"{len(timings)} solves timed")
        rows += [solve_row(seed, e, timing, flight, critical, frames, config)
                 for e, timing in zip(events, timings, strict=True)]
        summary = flight.summary
        time_in, segment_in = first_intrusion(flight.table)
        flights.append({
            "seed": seed,
            "gust_forces_n": [float(np.linalg.norm(g.force)) for g in gusts.gusts],
            "gust_directions_deg": [math.degrees(math.atan2(g.force[1], g.force[0]))
                                    for g in gusts.gusts],
            "gust_starts_s": [g.start for g in gusts.gusts],
            "gust_durations_s": [g.duration for g in gusts.gusts],
            "solves": len(events), "fallbacks": sum(e.fallback for e in events),
            "status": summary["status"], "min_rho_hat": summary["min_rho_hat"],
            "collisions": summary["collisions"],
            "mission_robustness": summary["mission_robustness"],
            "gust_ends_in_recovery": gust_ends_in_recovery(gusts.gusts, events),
            "intrusion_time_s": time_in, "intrusion_segment": segment_in,
        })
        times = " ".join(f"{1e3 * e.solve_time:.0f}" for e in events)
        pushes = ", ".join(f"{np.linalg.norm(g.force):.1f} N at {g.start:.2f} s for "
                           f"{g.duration:.2f} s" for g in gusts.gusts)
        print(f"{label:>5} seed {seed:3d}: {pushes}: {len(events)} solves "
              f"({flights[-1]['fallbacks']} fallbacks) [{times}] ms, min rho_hat "
              f"{summary['min_rho_hat']:.3f} m, {summary['status']}", flush=True)
        seed += 1
    return {**set_figures(flights, rows, kappa), "flights_per_run": flights,
            "solves_per_run": rows}


def set_figures(flights: list[dict[str, Any]], rows: list[dict[str, Any]], kappa: float
                ) -> dict[str, Any]:
    """The figures of one set: solve-time percentiles [ms], how many recovery plans keep
    kappa_crit [m], fallbacks, intrusions (flights whose flown rho_hat_crit went below 0),
    collisions (entries into rho_hat_crit < 0) and diverged flights."""
    times = np.array([r["solve_time_ms"] for r in rows])
    clocks = {clock: np.array([r[f"{clock}_ms"] for r in rows])
              for clock in ("cpu", "wall", "solver_wall")}
    solved = [r for r in rows if not r["fallback"]]
    triggered = [f for f in flights if f["solves"]]
    reasons: dict[str, int] = {}
    for r in rows:
        reasons[r["reason"]] = reasons.get(r["reason"], 0) + 1
    return {
        "flights": len(flights),
        "triggered_flights": len(triggered),
        "solves": len(rows),
        "solve_time_median_ms": float(np.median(times)) if times.size else None,
        "solve_time_p90_ms": float(np.percentile(times, 90)) if times.size else None,
        "solve_time_max_ms": float(times.max()) if times.size else None,
        **{f"{clock}_{name}_ms": (float(figure(values)) if values.size else None)
           for clock, values in clocks.items()
           for name, figure in (("median", np.median), ("p90", lambda v: np.percentile(v, 90)),
                                ("max", np.max))},
        "iterations_median": float(np.median([r["iterations"] for r in rows])) if rows else None,
        "reasons": reasons,
        "rho_hat_at_trigger_median": (float(np.median([r["rho_hat_at_trigger"] for r in rows]))
                                      if rows else None),
        "starting_below_kappa": sum(r["rho_hat_predicted_start"] < kappa for r in rows),
        "recoveries": len(solved),
        "keeps_kappa": sum(r["keeps_kappa"] for r in solved),
        "keeps_kappa_after_ramp": sum(r["keeps_kappa_after_ramp"] for r in solved),
        "fallbacks": sum(r["fallback"] for r in rows),
        "fallbacks_solver_failed": sum(r["fallback"] and r["solver_failed"] for r in rows),
        "intrusions": sum(f["min_rho_hat"] < 0.0 for f in flights),
        "intrusions_without_trigger": sum(f["min_rho_hat"] < 0.0 and not f["solves"]
                                          for f in flights),
        # which reference the vehicle followed when it first crossed: "nominal" means no
        # recovery had started yet (the push was faster than T_e + t_c)
        "intrusions_while_tracking": {kind: sum(f["intrusion_segment"] == kind
                                                for f in flights)
                                      for kind in ("nominal", "recovery", "fallback")},
        "flights_below_kappa": sum(f["min_rho_hat"] < kappa for f in flights),
        "collisions": int(sum(f["collisions"] for f in flights)),
        "diverged": sum(f["status"] != "completed" for f in flights),
        "gust_ended_in_recovery": sum(f["gust_ends_in_recovery"] for f in flights),
        "intrusions_when_gust_ended_in_recovery": sum(
            f["gust_ends_in_recovery"] and f["min_rho_hat"] < 0.0 for f in flights),
        "min_rho_hat": float(min(f["min_rho_hat"] for f in flights)) if flights else None,
        "missions_satisfied": sum(bool(f["mission_robustness"] > 0.0) for f in flights),
    }


def same_seeds(sets: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The sets on the seeds both flew (the same gusts): per set, flights with an
    intrusion, collisions, missions satisfied, and the median and least of the flights'
    least rho_hat_crit [m]."""
    count = min(len(figures["flights_per_run"]) for figures in sets.values())
    out: dict[str, Any] = {"flights": count}
    for name, figures in sets.items():
        flights = figures["flights_per_run"][:count]
        least = np.array([f["min_rho_hat"] for f in flights])
        out[name] = {
            "intrusions": int(np.sum(least < 0.0)),
            "collisions": int(sum(f["collisions"] for f in flights)),
            "missions_satisfied": sum(bool(f["mission_robustness"] > 0.0) for f in flights),
            "min_rho_hat_median": float(np.median(least)) if count else None,
            "min_rho_hat": float(least.min()) if count else None,
            "solves": sum(f["solves"] for f in flights),
        }
    return out


def run(solves: int = 50, out: Path = OUT, max_flights: int = 400,
        overrides: dict[str, str] | None = None, clock: str = "cpu", workers: int = 1,
        ranges: AimedGusts = AimedGusts()) -> dict[str, Any]:
    """Flies the aimed family under the paper's triggers (lookahead 0) and under ours (the
    configured lookahead), each until ``solves`` recovery solves, and writes ``out``;
    ``clock`` is the one the budget t_c is judged by (`ClockedProblem`); ``workers`` = 2
    flies the two sets in two processes at once.
    Checks: the plan verifies, each set collected its solves, and the paper's set
    triggered on the paper's conditions only."""
    settings = Settings(solves, max_flights, tuple(sorted((overrides or {}).items())), clock,
                        ranges)
    mission = load_mission(ROOT / "specs" / "handover.stl")
    ours = settings.config(None)
    planned = mission.plan()
    lookaheads = {"paper": 0.0, "ours": None}
    load_before = os.getloadavg()
    if workers > 1:
        with ProcessPoolExecutor(min(workers, len(lookaheads))) as pool:
            futures = {name: pool.submit(fly_set, name, planned.trajectory, lookahead,
                                         settings)
                       for name, lookahead in lookaheads.items()}
            sets = {name: future.result() for name, future in futures.items()}
    else:
        sets = {name: fly_set(name, planned.trajectory, lookahead, settings)
                for name, lookahead in lookaheads.items()}
    result = {
        "solves_wanted": solves,
        "plan": "Mission.plan()",
        "plan_robustness": planned.robustness,
        "overrides": dict(overrides or {}),
        "lookahead_ours_s": ours.monitor.lookahead,
        "kappa_crit": ours.monitor.kappa_crit,
        "zeta": ours.monitor.zeta,
        "T_e": ours.monitor.T_e,
        "t_c": ours.replanner.t_c,
        "solver": ours.replanner.solver,
        "clock": clock,
        "workers": workers,
        "family": asdict(ranges),
        "lateral_authority_n": lateral_authority(mission.compiled.vehicle),
        "load_average_before": list(load_before),
        "load_average_after": list(os.getloadavg()),
        "machine": platform.platform(),
        **sets,
        "same_seeds": same_seeds(sets),
    }
    checks = Checks()
    checks.require("plan_verified", planned.success, planned.message)
    for name, figures in sets.items():
        checks.require(f"{name}_solves_collected", figures["solves"] >= solves,
                       f"{figures['solves']} solves in {figures['flights']} flights")
    foreign = sorted({r["reason"] for r in sets["paper"]["solves_per_run"]} - PAPER_REASONS)
    checks.require("paper_set_triggers_on_paper_conditions_only", not foreign,
                   f"reasons {foreign}")
    print(summary_table(sets))
    print("same seeds:", json.dumps(result["same_seeds"]))
    print(json.dumps({name: {k: v for k, v in figures.items() if not k.endswith("_per_run")}
                      for name, figures in sets.items()}, indent=2))
    return finish(out, result, checks)


def summary_table(sets: dict[str, dict[str, Any]]) -> str:
    """The two sets side by side, one line each (Markdown): solve times [ms] as CPU time
    and as wall-clock time of the whole solve call."""
    lines = ["| triggers | flights (triggered) | solves | CPU median / p90 / max [ms] | "
             "wall median / p90 / max [ms] | plans keep kappa_crit (after the ramp) | "
             "fallbacks | intrusions | collisions | diverged |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, f in sets.items():
        timing = {clock: (f"{f[f'{clock}_median_ms']:.0f} / {f[f'{clock}_p90_ms']:.0f} / "
                          f"{f[f'{clock}_max_ms']:.0f}" if f["solves"] else "-")
                  for clock in ("cpu", "wall")}
        lines.append(f"| {name} | {f['flights']} ({f['triggered_flights']}) | {f['solves']} | "
                     f"{timing['cpu']} | {timing['wall']} | {f['keeps_kappa']} "
                     f"({f['keeps_kappa_after_ramp']}) of {f['recoveries']} | "
                     f"{f['fallbacks']} | {f['intrusions']} | {f['collisions']} | "
                     f"{f['diverged']} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--solves", type=int, default=50,
                        help="recovery solves to collect per set (paper's triggers, ours)")
    parser.add_argument("--max-flights", type=int, default=400,
                        help="stop a set after this many flights even if short of solves")
    parser.add_argument("--runtime", action="append", default=[], metavar="KEY=VALUE",
                        help="override a runtime config entry (as `stlmission simulate "
                             "--runtime`); the paper's set sets monitor.lookahead=0 on top")
    parser.add_argument("--clock", choices=CLOCKS, default="cpu",
                        help="judge the budget t_c on the solve's CPU time (default: a "
                             "shared machine stretches wall-clock time) or on wall-clock "
                             "time, as `stlmission simulate` does")
    parser.add_argument("--family", action="append", default=[], metavar="KEY=VALUE",
                        help="override a range of the aimed gust family (AimedGusts), e.g. "
                             "duration_min=4")
    parser.add_argument("--workers", type=int, default=1,
                        help="2: fly the two sets in two processes at once")
    parser.add_argument("--out", type=Path, default=OUT)
    arguments = parser.parse_args()
    settings = dict(item.split("=", 1) for item in arguments.runtime)
    try:
        ranges = family_ranges(dict(item.partition("=")[::2] for item in arguments.family))
    except ValueError as error:
        parser.error(str(error))
    run(arguments.solves, arguments.out, arguments.max_flights, settings, arguments.clock,
        arguments.workers, ranges)


def family_ranges(overrides: dict[str, str]) -> AimedGusts:
    """`AimedGusts` with ``overrides`` (field name -> number as text).

    Raises:
        ValueError: A name is no field, a value no number, or a ``*_min`` above its
            ``*_max``.
    """
    fields = {f.name: f.type for f in dataclasses.fields(AimedGusts)}
    changes: dict[str, float | int] = {}
    for key, text in overrides.items():
        if key not in fields:
            raise ValueError(f"--family {key}: no such range; ranges are {', '.join(fields)}")
        try:
            changes[key] = int(text) if fields[key] == "int" else float(text)
        except ValueError:
            raise ValueError(f"--family {key}={text}: expected a number") from None
    ranges = dataclasses.replace(AimedGusts(), **changes)
    for name in ("force", "lead", "duration"):
        low, high = getattr(ranges, f"{name}_min"), getattr(ranges, f"{name}_max")
        if low > high:
            raise ValueError(f"--family: {name}_min ({low:g}) is above {name}_max ({high:g})")
    return ranges


if __name__ == "__main__":
    main()
