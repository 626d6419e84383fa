"""Every benchmark at a small size (run with -m benchmark): its own correctness checks ran
and held, and it wrote its results file with the documented keys. No wall-clock limits:
the machine is shared."""

from __future__ import annotations

import importlib
import importlib.util
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest


@dataclass(frozen=True)
class Case:
    """One benchmark: its module, its small-size arguments, the checks it must have run,
    the keys its results file documents, and the optional packages it needs."""

    name: str
    arguments: dict[str, Any]
    checks: tuple[str, ...]
    keys: tuple[str, ...]
    needs: tuple[str, ...] = field(default=())


CASES = (
    # RTAMT is left out here (rtamt_traces=0): whether it is installed would change the checks
    Case("robustness", {"samples": 400, "repeats": 1, "loop_subset": 20, "rtamt_traces": 0},
         ("batch_equals_loop", "implementations_agree"),
         ("samples", "batch_median_s", "loop_extrapolated_s", "speedup",
          "satisfied_fraction", "formulas", "rtamt")),
    Case("risk", {"samples": 400, "repeats": 2, "loop_subset": 20},
         ("vectorised_equals_loop", "tables_equal_across_runs"),
         ("levels", "samples_per_level", "vectorised_median_s", "peak_traced_memory_mib",
          "one_by_one_extrapolated_s", "speedup", "violation_probability")),
    Case("planner", {"repeats": 1, "smooth": False, "approaches": ("left",)},
         ("exact_verified_at_least_kappa", "successful_verified_at_least_kappa",
          "exact_commands_exit_0"),
         ("start_up_s", "rows")),
    # the exact method only at the small size: the smooth plans take up to a minute each
    Case("energy_weight", {"methods": ("exact",)},
         ("exact_plans_verified_at_least_kappa", "figures_finite"),
         ("tie_break_weight", "rows")),
    # the harsher gust family, so that at two runs the replanner is triggered (seed 0)
    Case("replanner", {"runs": 2, "worker_runs": 2,
                       "overrides": {"random_gusts.force_min": "20",
                                     "random_gusts.force_max": "30"}},
         ("plan_verified", "every_trigger_recovered", "no_collision"),
         ("triggered_runs", "recovered_runs", "runs_with_collision", "solve_time_median_s",
          "solve_time_max_s", "baseline", "worker", "per_run")),
    Case("replan", {"repeats": 1},
         ("every_prefix_kept", "verification_is_against_the_new_pose",
          "scratch_plans_verified"),
         ("scratch_median_s", "resolve_median_s", "resolve_max_s", "resolve_median_ratio",
          "resolve_max_ratio", "verified_fraction", "sweep_cell_ratio", "rows")),
    Case("sweep", {"cells": 2, "samples": 200, "repeats": 1, "light_cells": 2,
                   "burn": 100_000},
         ("risk_records_written", "risk_records_equal_across_executors"),
         ("time_1_worker", "time_2_workers", "ratio", "machine_parallel_ratio",
          "time_2_dask", "overhead_per_cell_pool", "overhead_per_cell_dask")),
    Case("urdf", {"repeats": 1, "command": False},
         ("same_rigid_body", "plans_verified_at_least_kappa"),
         ("load_s", "plan_s", "plan_ratio", "load_ratio")),
    Case("verification", {"repeats": 1},
         ("handover_confirmed_by_a_doubling", "arm_confirmed_by_a_doubling"),
         ("missions", "replan_wall_s", "replan_median_ratio_on_to_off")),
    Case("arm", {"repeats": 1, "locked": False}, ("plans_verified_at_least_kappa",),
         ("plan_wall_s", "plan_cpu_s", "wall_ratio", "cpu_ratio", "pair_ratios",
          "pair_ratio_median", "iterations")),
    Case("arm_convergence", {"perturbations": ("z_head=1.45 m",)},
         ("shipped_weight_plans_verified",), ("weights", "summary", "plans")),
    Case("stlpy", {"names": ["reach_avoid"]}, ("stlmission_verified_positive",),
         ("rows", "verdicts"), needs=("stlpy",)),
)


@pytest.mark.benchmark
@pytest.mark.parametrize("case", CASES, ids=[case.name for case in CASES])
def test_benchmark_checks_hold_and_results_are_written(case: Case, tmp_path: Path) -> None:
    for package in case.needs:
        if importlib.util.find_spec(package) is None:
            pytest.skip(f"bench_{case.name} needs {package}: pip install -e '.[bench]'")
    module = importlib.import_module(f"benchmarks.bench_{case.name}")
    out = tmp_path / f"{case.name}.json"

    returned = module.run(**case.arguments, out=out)

    written = json.loads(out.read_text())
    assert written["checks"] == {name: True for name in case.checks}
    assert set(case.keys) <= set(written)
    assert returned["checks"] == written["checks"]
