"""The re-plans of a closed-loop risk analysis: for each sampled pose, the mission
re-planned warm from the nominal plan with the samples before the observation time fixed,
scored exactly against that pose; on worker processes that build the mission's problem
once, with results that do not depend on their number."""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from stlmission.compiler.compiled import CompiledMission
from stlmission.compiler.planning.planner import meets_kappa
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.experiments.risk.causes import Diagnosis, continuation_bound, diagnose
from stlmission.experiments.risk.warm_plan import PoseReplanner, ReplanRequest

# Threads per worker: the pool's workers share the machine's cores.
_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
WORKER_PRELOAD = ("stlmission.experiments.risk.replans",)


@dataclass(frozen=True)
class PoseReplan:
    """One sample's re-plan: closed-loop robustness (exact, against the sampled pose),
    whether it verified at kappa, why it violates (`causes.Diagnosis`), the planner's
    message, its solve time [s], trajectory, the CPU time [s] of the whole re-plan
    and diagnosis in its process (every thread; a measure the machine's load does not
    inflate, unlike the wall clock), and the planner's warm start (`Plan.guess`: which
    re-plan ran, e.g. "..., held after 3.1 s" for a windowed one; "" when kept)."""

    sample: int
    robustness: float
    success: bool
    diagnosis: Diagnosis
    message: str
    solve_time: float
    trajectory: pd.DataFrame
    cpu_time: float = 0.0
    guess: str = ""


# This process's re-planner (built once per worker by `_start_worker`).
_REPLANNER: list[PoseReplanner] = []


def _start_worker(request: ReplanRequest) -> None:
    _REPLANNER[:] = [PoseReplanner(request)]


def _replan_one(task: tuple[int, np.ndarray, np.ndarray]) -> PoseReplan:
    sample, position, rotation = task
    started = time.process_time()
    pose = FramePose(np.asarray(position, float), np.asarray(rotation, float))
    replanner = _REPLANNER[0]
    frames = {replanner.request.frame: pose}
    bound = continuation_bound(replanner.mission, frames, replanner.prefix)
    plan = replanner.solve(pose, bound)
    diagnosis = diagnose(replanner.mission, float(plan.robustness), frames, replanner.prefix,
                         replanner.planner_options, bound)
    return PoseReplan(sample, float(plan.robustness), bool(plan.success), diagnosis,
                      str(plan.message), float(plan.solve_time), plan.trajectory,
                      time.process_time() - started, str(plan.guess))


KEPT_MESSAGE = "kept: the plan verifies at kappa in this pose"
HOPELESS_MESSAGE = ("kept: no continuation of the fixed samples satisfies the mission in "
                    "this pose")


def kept_plan(sample: int, robustness: float, bound: float, kappa: float,
              trajectory: pd.DataFrame) -> PoseReplan:
    """The plan itself for a pose where nothing is re-planned: its exact ``robustness``
    there already reaches ``kappa``, or ``bound`` (the continuation bound of its fixed
    samples there) is <= 0, so no re-plan could satisfy the mission (start_violates)."""
    if meets_kappa(robustness, kappa):
        return PoseReplan(sample, float(robustness), True, Diagnosis("", float(bound)),
                          KEPT_MESSAGE, 0.0, trajectory)
    if bound > 0.0:
        raise ValueError(f"sample {sample}: a plan below kappa with a satisfiable "
                         f"continuation (bound {bound:.4f}) is re-planned, not kept")
    return PoseReplan(sample, float(robustness), False,
                      Diagnosis("start_violates", float(bound)),
                      f"{HOPELESS_MESSAGE} (bound {bound:.4f})", 0.0, trajectory)


def replan_poses(request: ReplanRequest, poses: FramePose, workers: int = 2,
                 progress: bool = False, mission: CompiledMission | None = None,
                 kept: Mapping[int, PoseReplan] | None = None,
                 on_replan: Callable[[PoseReplan], None] | None = None) -> list[PoseReplan]:
    """Re-plan for each of the K poses of ``request.frame`` (position (K, 3) [m],
    rotation (K, 3, 3), frame to world) on ``workers`` processes (1: in this process,
    with ``mission`` if given instead of loading the request's), except the samples in
    ``kept`` (sample -> its `kept_plan`); in sample order. ``on_replan`` is called with
    each result as it comes (the kept ones first), e.g. to log a long run's progress."""
    kept = dict(kept or {})
    for replan in kept.values():
        if on_replan is not None:
            on_replan(replan)
    tasks = [(k, poses.position[k], poses.rotation[k]) for k in range(poses.position.shape[0])
             if k not in kept]
    replanned = _replanned(request, tasks, workers, progress, mission) if tasks else iter(())
    results = []
    for replan in replanned:
        if on_replan is not None:
            on_replan(replan)
        results.append(replan)
    return sorted([*results, *kept.values()], key=lambda r: r.sample)


def _replanned(request: ReplanRequest, tasks: list[tuple[int, np.ndarray, np.ndarray]],
               workers: int, progress: bool, mission: CompiledMission | None
               ) -> Iterator[PoseReplan]:
    if workers <= 1:
        _REPLANNER[:] = [PoseReplanner(request, mission)]
        yield from _tracked(map(_replan_one, tasks), len(tasks), progress)
        return
    for name in _THREAD_VARIABLES:
        os.environ.setdefault(name, "1")
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(list(WORKER_PRELOAD))
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=context,
                                initializer=_start_worker, initargs=(request,)) as pool:
        # one pose per task: a re-plan takes seconds to minutes, so sending a pose costs
        # nothing beside it, and no worker waits at the end behind a chunk of slow poses
        yield from _tracked(pool.map(_replan_one, tasks, chunksize=1), len(tasks), progress)


def _tracked(results: Iterator[PoseReplan], total: int, progress: bool
             ) -> Iterator[PoseReplan]:
    from tqdm import tqdm

    yield from tqdm(results, total=total, unit="re-plan", disable=not progress,
                    dynamic_ncols=True)


def replans_table(replans: Sequence[PoseReplan], level: str) -> pd.DataFrame:
    """Every re-planned trajectory, one row per sample and time (replans.parquet)."""
    tables = [r.trajectory.assign(level=level, sample=r.sample) for r in replans]
    return pd.concat(tables, ignore_index=True)
