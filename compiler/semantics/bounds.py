"""Sound bounds of the exact robustness over every pose of some frames, or over every
continuation of a fixed prefix: the robustness walk in the interval algebra `BOUNDS` (see
docs/risk.md, "Support of the robustness")."""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping

import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.semantics.algebras import BOUNDS, EXACT
from stlmission.compiler.semantics.evaluator import Evaluator, hold
from stlmission.compiler.semantics.expressions import MonitorError
from stlmission.compiler.semantics.geometry import (
    FramePose,
    check_pose_lengths,
    deepest_margin,
    shape_faces,
)
from stlmission.compiler.walk import formula_horizon, predicates


def inradius(region: ir.Region) -> float:
    """Largest value of min_f (b_f - n_f . q) over q: the region's Chebyshev radius [m]."""
    if isinstance(region.shape, ir.Box):
        return 0.5 * float(np.min(np.subtract(region.shape.hi, region.shape.lo)))
    normals, offsets = shape_faces(region.shape)
    norms = np.linalg.norm(normals, axis=1)
    return deepest_margin(normals / norms[:, None], offsets / norms)


def robustness_bounds(
    formula: ir.Formula,
    signals: Mapping[str, np.ndarray],
    regions: Mapping[str, ir.Region],
    frames: Mapping[str, FramePose],
    uncertain: Collection[str],
) -> tuple[float, float]:
    """(lower, upper) bound at k = 0 of the exact robustness of ``formula`` (intervals in
    steps) on one trajectory's signals (width, 1, N+1), over every pose of the frames in
    ``uncertain`` (the others at ``frames``); entries may be infinite.

    ``p in R`` with R in an uncertain frame lies in [-inf, inradius(R) / scale]; every
    other predicate is known exactly, and the walk is monotone in each (NNF or not:
    negation swaps the bounds)."""
    length = next(iter(signals.values())).shape[2]
    check_pose_lengths(frames, length)
    pad = max(0, formula_horizon(formula, 1.0) - (length - 1))
    padded = {k: hold(v, pad) for k, v in signals.items()}
    atoms = {}
    for p in predicates(formula):
        if isinstance(p, ir.InRegion) and regions[p.region].frame in uncertain:
            upper = inradius(regions[p.region]) / p.scale
            atoms[p] = np.repeat([[-math.inf], [upper]], length + pad, axis=1)
    out = Evaluator(padded, regions, frames, BOUNDS, atoms).formula(formula)
    out = np.broadcast_to(out, (2, length + pad))
    return float(out[0, 0]), float(out[1, 0])


def continuation_bounds(
    formula: ir.Formula,
    signals: Mapping[str, np.ndarray],
    known: int,
    regions: Mapping[str, ir.Region],
    frames: Mapping[str, FramePose],
    length: int,
) -> tuple[float, float]:
    """(lower, upper) bound at k = 0 of the exact robustness of ``formula`` (intervals in
    steps) over every continuation of a trajectory of ``length`` samples whose first
    ``known`` samples are ``signals`` (width, 1, known): an upper bound <= 0 means no
    continuation satisfies the formula (the fixed prefix already violates it).

    Each predicate is its exact value on the known samples and, on the others, lies in
    [-inf, inradius(R) / scale] for ``p in R`` (no point is deeper in R) and in
    [-inf, +inf] otherwise; the interval walk is monotone in each (negation swaps them).
    Timed poses in ``frames`` have ``length`` samples."""
    if not 1 <= known <= length:
        raise MonitorError(f"a prefix of {known} samples of a trajectory of {length}")
    check_pose_lengths(frames, length)
    pad = max(0, formula_horizon(formula, 1.0) - (length - 1))
    held = {k: hold(v[:, :, :known], length - known + pad) for k, v in signals.items()}
    exact = Evaluator(held, regions, frames, EXACT)
    atoms = {}
    for p in predicates(formula):
        value = np.broadcast_to(exact.predicate(p), (1, length + pad))
        trace = np.repeat(value, 2, axis=0)
        trace[0, known:] = -math.inf
        trace[1, known:] = _predicate_ceiling(p, regions)
        atoms[p] = trace
    out = Evaluator(held, regions, frames, BOUNDS, atoms).formula(formula)
    out = np.broadcast_to(out, (2, length + pad))
    return float(out[0, 0]), float(out[1, 0])


def _predicate_ceiling(p: ir.Predicate, regions: Mapping[str, ir.Region]) -> float:
    """An upper bound of a predicate's robustness wherever the vehicle is."""
    if isinstance(p, ir.InRegion):
        return inradius(regions[p.region]) / p.scale
    return math.inf
