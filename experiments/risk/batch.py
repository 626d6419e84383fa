"""The robustness of one fixed trajectory under a batch of frame poses, its a-priori
support over every pose, and each named predicate's margin per pose."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.normalize import intervals_to_steps
from stlmission.compiler.semantics.bounds import robustness_bounds
from stlmission.compiler.semantics.geometry import FramePose
from stlmission.compiler.semantics.margins import signed_margin, witness_uses
from stlmission.compiler.semantics.robustness import (
    EXACT,
    POSE_CHUNK,
    Request,
    Semantics,
    evaluate,
    evaluate_all,
)
from stlmission.compiler.semantics.trajectory import mission_signals
from stlmission.mission import Mission


def fixed_signals(mission: Mission, trajectory) -> dict[str, np.ndarray]:
    values, batched = mission_signals(mission, trajectory)
    if batched:
        raise ValueError("risk analysis takes one fixed trajectory, not a batch")
    return values


def batch_robustness(
    mission: Mission,
    trajectory,
    poses: Mapping[str, FramePose],
    *,
    formula: ir.Formula | None = None,
    semantics: Semantics = EXACT,
    trace: bool = False,
    signals: Mapping[str, np.ndarray] | None = None,
    chunk: int = POSE_CHUNK,
) -> np.ndarray:
    """Robustness (K,) (or traces (K, N+1) with ``trace``) of one fixed trajectory under K
    poses of some frames (each `FramePose` with (K, 3) position [m] and (K, 3, 3)
    rotation, frame to world).

    Frames not in ``poses`` keep their nominal pose. Vectorised over K by
    `robustness.evaluate` (``chunk`` poses at a time); the result equals
    `Mission.robustness` evaluated pose by pose.
    """
    values = dict(signals) if signals is not None else fixed_signals(mission, trajectory)
    formula = formula if formula is not None else mission.formula
    Ks = {np.shape(p.position)[0] for p in poses.values()}
    if len(Ks) != 1:
        raise ValueError("all sampled frames need the same number of realisations")
    return evaluate(formula, values, regions=mission.regions,
                    frames=mission.frame_poses(poses), trace=trace, semantics=semantics,
                    chunk=chunk)


def robustness_support(
    mission: Mission,
    trajectory,
    uncertain_frames: Sequence[str],
    formula: ir.Formula | None = None,
) -> tuple[float, float]:
    """Sound a-priori ``(rho_min, rho_max)`` of the exact robustness of ``trajectory`` over
    every pose of ``uncertain_frames`` (docs/risk.md, "Support of the robustness");
    entries may be infinite."""
    values = fixed_signals(mission, trajectory)
    formula = formula if formula is not None else mission.formula
    return robustness_bounds(formula, values, mission.regions, mission.frame_poses(),
                             set(uncertain_frames))


def definition_margins(
    mission: Mission, trajectory, poses: Mapping[str, FramePose], values
) -> dict[str, np.ndarray]:
    """Per-realisation margin of each named predicate: its minimum over the times the
    *nominal* plan's witness needs it (`compiler.semantics.margins`), +inf where never needed."""
    return pose_robustness(mission, poses, values, margins=witness_times(mission, values))[2]


WitnessTimes = tuple[np.ndarray, np.ndarray]


def witness_times(mission: Mission, values: Mapping[str, np.ndarray]
                  ) -> dict[str, WitnessTimes | None]:
    """For each named definition, the times (boolean over k) the nominal plan's witness
    needs it as itself and those it needs it negated (`margins.witness_uses`); None where
    it never does."""
    step = mission.step
    spec = intervals_to_steps(mission.source.spec, step)
    uses = witness_uses(spec, {k: v[:, :1] for k, v in values.items()}, mission.regions,
                        mission.frame_poses())
    out: dict[str, WitnessTimes | None] = {}
    for definition in mission.definitions:
        pair = uses.get(intervals_to_steps(definition.formula, step))
        out[definition.name] = pair if pair is not None and (pair[0].any() or pair[1].any()) \
            else None
    return out


def pose_robustness(
    mission: Mission,
    poses: Mapping[str, FramePose],
    values: Mapping[str, np.ndarray],
    *,
    smooth: Semantics | None = None,
    margins: Mapping[str, WitnessTimes | None] | None = None,
    chunk: int = POSE_CHUNK,
) -> tuple[np.ndarray, np.ndarray | None, dict[str, np.ndarray]]:
    """The exact robustness (K,) of the spec under K poses, its ``smooth`` robustness
    (None without), and each definition's margin (K,) over its ``margins`` times, in the
    sense it is needed there (`margins.signed_margin`; see `witness_times`; +inf where
    None), in one walk per chunk of poses that computes each
    predicate once for all of them."""
    step = mission.step
    requests = [Request(mission.formula)]
    if smooth is not None:
        requests.append(Request(mission.formula, smooth))
    needed = {name: mask for name, mask in (margins or {}).items() if mask is not None}
    definitions = {d.name: d for d in mission.definitions}
    requests += [Request(intervals_to_steps(definitions[name].formula, step), trace=True)
                 for name in needed]
    K = next(iter(poses.values())).position.shape[0]
    results = evaluate_all(requests, values, regions=mission.regions,
                           frames=mission.frame_poses(poses), chunk=chunk)
    traces = iter(results[2 if smooth is not None else 1:])
    out = {name: np.full(K, np.inf) if pair is None else signed_margin(next(traces), *pair)
           for name, pair in (margins or {}).items()}
    return results[0], results[1] if smooth is not None else None, out
