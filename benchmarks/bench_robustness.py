"""Benchmark: exact robustness on K perturbed 171-sample flights, of the handover formula and
of a wide until (issue 17): vectorised against a per-trace loop, against the previous
windows (`previous_windows`) alternating in the same run, and against RTAMT per trace when
it is installed (see README, Benchmarks)."""

from __future__ import annotations

import argparse
import importlib.metadata
import importlib.util
import os
import statistics
import time
from pathlib import Path

import numpy as np
import pandas as pd

from benchmarks.figures import RESULTS, Checks, finish
from benchmarks.previous_windows import DoublingExact, RecursionExact, previous_robustness
from stlmission.compiler import ir
from stlmission.compiler.language.frontend import compile_text, parse_formula
from stlmission.compiler.semantics.algebras import EXACT
from stlmission.compiler.semantics.robustness import robustness
from stlmission.mission import Mission, load_mission

ROOT = Path(__file__).resolve().parents[1]
OUT = RESULTS / "robustness.json"
HANDOVER = ROOT / "specs" / "handover.stl"
# issue 17's formula: an until whose right side is an eventually-always, on the handover's
# predicates; 6 + 6 + 5 s look exactly 17 s ahead
WIDE_UNTIL = "spec := approach until[0 s, 6 s] (eventually[0 s, 6 s] always[0 s, 5 s] ho)\n"
# today's, and the previous windows in the previous walk (every subformula on every sample)
IMPLEMENTATIONS = {"blocks": EXACT, "doubling": DoublingExact(), "recursion": RecursionExact()}


def random_trajectories(base: pd.DataFrame, count: int, seed: int, amplitude: float = 0.2
                        ) -> dict[str, np.ndarray]:
    """``count`` perturbed copies of ``base``: each column but `t` (the grid, the same for
    all) plus a random smooth offset of ``amplitude`` times the column's spread (its
    standard deviation + 0.05)."""
    rng = np.random.default_rng(seed)
    t = base["t"].to_numpy()
    phase = rng.uniform(0, 2 * np.pi, (count, 1))
    out = {}
    for column in base.columns:
        values = base[column].to_numpy()
        scale = amplitude * (np.std(values) + 0.05)
        wave = scale * rng.standard_normal((count, 1)) * np.sin(0.4 * t + phase)
        out[column] = values[None, :] + (0.0 if column == "t" else wave)
    return out


def wide_until_mission() -> Mission:
    """The handover mission with its spec replaced by issue 17's wide until."""
    text = HANDOVER.read_text()
    return Mission(compile_text(text[: text.index("spec :=")] + WIDE_UNTIL, str(HANDOVER)))


def compare(missions: dict[str, Mission], batch: dict[str, np.ndarray], repeats: int
            ) -> tuple[dict, float]:
    """Each formula under each implementation, alternating (the order rotates every
    repeat): medians [s], the speed of today's over each previous one, and the largest
    difference from today's values."""
    times = {(f, i): [] for f in missions for i in IMPLEMENTATIONS}
    cpu = {(f, i): [] for f in missions for i in IMPLEMENTATIONS}
    values = {}
    names = list(IMPLEMENTATIONS)
    for repeat in range(repeats):
        order = names[repeat % len(names):] + names[: repeat % len(names)]
        for formula, mission in missions.items():
            for name in order:
                start, start_cpu = time.perf_counter(), time.process_time()
                values[formula, name] = (
                    mission.robustness(batch) if name == "blocks"
                    else previous_robustness(mission, batch, IMPLEMENTATIONS[name]))
                times[formula, name].append(time.perf_counter() - start)
                cpu[formula, name].append(time.process_time() - start_cpu)
    figures, difference = {}, 0.0
    for formula in missions:
        medians = {name: statistics.median(times[formula, name]) for name in names}
        cpu_medians = {name: statistics.median(cpu[formula, name]) for name in names}
        figures[formula] = {
            **{f"{name}_median_s": medians[name] for name in names},
            **{f"{name}_cpu_median_s": cpu_medians[name] for name in names},
            **{f"{name}_times_s": times[formula, name] for name in names},
            "speed_vs_doubling": medians["doubling"] / medians["blocks"],
            "speed_vs_recursion": medians["recursion"] / medians["blocks"],
            "cpu_speed_vs_doubling": cpu_medians["doubling"] / cpu_medians["blocks"],
            "cpu_speed_vs_recursion": cpu_medians["recursion"] / cpu_medians["blocks"],
        }
        for name in names:
            difference = max(difference, float(np.max(np.abs(
                values[formula, name] - values[formula, "blocks"]))))
    return figures, difference


def rtamt_per_trace(mission: Mission, batch: dict[str, np.ndarray], count: int,
                    ours: np.ndarray) -> dict:
    """RTAMT's discrete-time offline monitor on ``count`` traces of the wide until, given the
    predicate traces (computed by our evaluator, untimed: RTAMT times only the temporal
    operators): seconds per trace and the traces whose value at t = 0 differs from ours."""
    import rtamt

    formula = mission.formula
    assert isinstance(formula, ir.Until) and isinstance(formula.rhs, ir.Eventually)
    always = formula.rhs.arg
    assert isinstance(always, ir.Always)
    subset = {k: v[:count] for k, v in batch.items()}
    lhs = mission.robustness(subset, formula=formula.lhs, trace=True)
    rhs = mission.robustness(subset, formula=always.arg, trace=True)
    spec = rtamt.StlDiscreteTimeSpecification()
    spec.declare_var("a", "float")
    spec.declare_var("h", "float")
    u, e, g = formula.interval, formula.rhs.interval, always.interval
    # RTAMT's until takes the min of its left side over [t, t') (ours: [t, t']), so the
    # right side also carries the left one
    spec.spec = (f"a until[{u.lo},{u.hi}] (a and (eventually[{e.lo},{e.hi}] "
                 f"always[{g.lo},{g.hi}] h))")
    spec.parse()
    samples = list(range(lhs.shape[1]))
    elapsed, elapsed_cpu, mismatches = 0.0, 0.0, 0
    for k in range(count):
        dataset = {"time": samples, "a": lhs[k].tolist(), "h": rhs[k].tolist()}
        start, start_cpu = time.perf_counter(), time.process_time()
        value = spec.evaluate(dataset)[0][1]
        elapsed += time.perf_counter() - start
        elapsed_cpu += time.process_time() - start_cpu
        mismatches += int(abs(value - ours[k]) > 1e-12)
    temporal = temporal_part(formula, mission.robustness(batch, formula=formula.lhs, trace=True),
                             mission.robustness(batch, formula=always.arg, trace=True), ours)
    return {"version": importlib.metadata.version("rtamt"), "traces": count,
            "per_trace_s": elapsed / count, "per_trace_cpu_s": elapsed_cpu / count,
            "mismatches": mismatches, **temporal}


def temporal_part(formula: ir.Until, lhs: np.ndarray, rhs: np.ndarray, ours: np.ndarray,
                  repeats: int = 5) -> dict:
    """Our evaluator given what RTAMT is given: the temporal operators of the wide until on
    the K predicate traces as plain signals (median wall and CPU time of ``repeats`` [s]),
    and whether its values equal the whole evaluation's."""
    e, g = formula.rhs.interval, formula.rhs.arg.interval
    plain = parse_formula(f"(a >= 0) until[{formula.interval.lo} s, {formula.interval.hi} s] "
                          f"(eventually[{e.lo} s, {e.hi} s] always[{g.lo} s, {g.hi} s] (h >= 0))",
                          ["a", "h"])
    walls, cpus = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        values = robustness(plain, {"a": lhs, "h": rhs})
        walls.append(time.perf_counter() - start)
        cpus.append(time.process_time() - start_cpu)
    return {"temporal_median_s": statistics.median(walls),
            "temporal_cpu_median_s": statistics.median(cpus),
            "temporal_equals_whole": bool(np.array_equal(values, ours))}


def run(samples: int = 15_000, repeats: int = 5, loop_subset: int = 300,
        rtamt_traces: int = 20, out: Path = OUT) -> dict:
    """Times the batch (median of ``repeats``) and the loop over ``loop_subset`` traces
    (extrapolated to ``samples``) [s] on the handover; both formulas under today's and the
    previous windows (``repeats`` each, alternating); RTAMT on ``rtamt_traces`` traces of
    the wide until (0, or RTAMT not installed: skipped)."""
    mission = load_mission(HANDOVER)
    wide = wide_until_mission()
    base = pd.read_csv(ROOT / "specs" / "examples" / "handover_trajectory.csv")
    batch = random_trajectories(base, samples, seed=0)
    for warm in (mission, wide):
        warm.robustness({k: v[:10] for k, v in batch.items()})

    batch_times = []
    for _ in range(repeats):
        start = time.perf_counter()
        values = mission.robustness(batch)
        batch_times.append(time.perf_counter() - start)

    subset = min(loop_subset, samples)
    start = time.perf_counter()
    # t is one grid (1, N+1) shared by every trace
    single = [mission.robustness({k: v[i if len(v) > 1 else 0] for k, v in batch.items()})
              for i in range(subset)]
    loop_time = (time.perf_counter() - start) * samples / subset

    formulas, difference = compare({"handover": mission, "wide_until": wide}, batch, repeats)
    wide_values = wide.robustness(batch)
    rtamt = "not installed"
    if rtamt_traces and importlib.util.find_spec("rtamt") is not None:
        rtamt = rtamt_per_trace(wide, batch, min(rtamt_traces, samples), wide_values)
        per_trace = formulas["wide_until"]["blocks_median_s"] / samples
        rtamt["speed_per_trace"] = rtamt["per_trace_s"] / per_trace
        per_trace_cpu = formulas["wide_until"]["blocks_cpu_median_s"] / samples
        rtamt["cpu_speed_per_trace"] = rtamt["per_trace_cpu_s"] / per_trace_cpu
        rtamt["temporal_cpu_speed_per_trace"] = (
            rtamt["per_trace_cpu_s"] * samples / rtamt["temporal_cpu_median_s"])

    checks = Checks()
    checks.require("batch_equals_loop", np.allclose(single, values[:subset]),
                   f"largest difference {np.max(np.abs(np.subtract(single, values[:subset])))}")
    checks.require("implementations_agree", difference <= 1e-12,
                   f"largest difference {difference}")
    if isinstance(rtamt, dict):
        checks.require("rtamt_agrees", rtamt["mismatches"] == 0,
                       f"{rtamt['mismatches']} of {rtamt['traces']} traces differ")
        checks.require("temporal_part_agrees", rtamt["temporal_equals_whole"],
                       "the temporal part on the predicate traces differs from the whole")
    figures = {
        "samples": samples,
        "trajectory_samples": int(base.shape[0]),
        "batch_median_s": statistics.median(batch_times),
        "batch_times_s": batch_times,
        "loop_extrapolated_s": loop_time,
        "loop_subset": subset,
        "speedup": loop_time / statistics.median(batch_times),
        "satisfied_fraction": float(np.mean(values > 0)),
        "target_s": 0.5,
        "load_average": os.getloadavg(),
        "formulas": formulas,
        "wide_until_formula": WIDE_UNTIL.strip(),
        "wide_until_satisfied_fraction": float(np.mean(wide_values > 0)),
        "rtamt": rtamt,
        "targets": {"speed_vs_previous": 3.0, "rtamt_speed_per_trace": 6000.0},
    }
    return finish(out, figures, checks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=15_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--loop-subset", type=int, default=300)
    parser.add_argument("--rtamt-traces", type=int, default=20)
    parser.add_argument("--out", type=Path, default=OUT)
    arguments = parser.parse_args()
    result = run(arguments.samples, arguments.repeats, arguments.loop_subset,
                 arguments.rtamt_traces, arguments.out)
    print(f"exact robustness, K = {result['samples']}, {result['trajectory_samples']} samples:")
    print(f"  batch (median of {len(result['batch_times_s'])}): "
          f"{result['batch_median_s']:.3f} s   (target <= {result['target_s']} s)")
    print(f"  per-trace loop (extrapolated from {result['loop_subset']}): "
          f"{result['loop_extrapolated_s']:.1f} s   speed-up x{result['speedup']:.0f}")
    for formula, row in result["formulas"].items():
        print(f"  {formula}: blocks {row['blocks_median_s']:.3f} s, previous doubling "
              f"{row['doubling_median_s']:.3f} s (x{row['speed_vs_doubling']:.2f}), "
              f"recursion {row['recursion_median_s']:.3f} s (x{row['speed_vs_recursion']:.2f})"
              f"   (target >= x{result['targets']['speed_vs_previous']:.0f})")
        print(f"    CPU time: blocks {row['blocks_cpu_median_s']:.3f} s, doubling "
              f"x{row['cpu_speed_vs_doubling']:.2f}, recursion "
              f"x{row['cpu_speed_vs_recursion']:.2f}")
    rtamt = result["rtamt"]
    if isinstance(rtamt, dict):
        print(f"  RTAMT {rtamt['version']} on {rtamt['traces']} traces of the wide until: "
              f"{1e3 * rtamt['per_trace_s']:.0f} ms per trace, {rtamt['mismatches']} "
              f"mismatches; per trace x{rtamt['speed_per_trace']:.0f} slower than the batch"
              f"   (target >= x{result['targets']['rtamt_speed_per_trace']:.0f})")
        print(f"    CPU time: {1e3 * rtamt['per_trace_cpu_s']:.0f} ms per trace, "
              f"x{rtamt['cpu_speed_per_trace']:.0f}; like for like (our temporal operators "
              f"on the same predicate traces, {rtamt['temporal_cpu_median_s']:.3f} CPU-s): "
              f"x{rtamt['temporal_cpu_speed_per_trace']:.0f}")
    else:
        print(f"  RTAMT: {rtamt} (pip install -e '.[bench]')")
    print(f"  load average {', '.join(f'{x:.1f}' for x in result['load_average'])}")
    print(f"  written to {arguments.out}")


if __name__ == "__main__":
    main()
