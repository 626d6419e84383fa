"""Robustness of STL formulas over sampled signals, vectorised over a batch of traces or of
frame poses: the public entry points of the walk in `evaluator`, in the exact (`EXACT`) or
the smooth (`SmoothSemantics`) algebra of `algebras`."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.semantics.algebras import (
    EXACT,
    ExactSemantics,
    Semantics,
    SmoothSemantics,
)
from stlmission.compiler.semantics.evaluator import Evaluator, hold
from stlmission.compiler.semantics.expressions import MonitorError
from stlmission.compiler.semantics.geometry import FramePose, check_pose_lengths
from stlmission.compiler.semantics.signal_table import signal_shapes
from stlmission.compiler.walk import formula_horizon

__all__ = ["EXACT", "ExactSemantics", "MonitorError", "Request", "Semantics",
           "SmoothSemantics", "evaluate", "evaluate_all", "robustness"]

# Poses evaluated per chunk: bounds the working memory (~ chunk x samples x 8 B per live
# trace) without a per-pose loop.
POSE_CHUNK = 256
# Trace elements per chunk of a batch of trajectories (2 MiB per trace): each operator's
# passes then stay in the cache instead of streaming the whole batch from memory.
TRACE_CHUNK = 1 << 18


def robustness(
    formula: ir.Formula,
    signals: Mapping[str, np.ndarray],
    *,
    regions: Mapping[str, ir.Region] | None = None,
    frames: Mapping[str, FramePose] | None = None,
    trace: bool = False,
    semantics: Semantics = EXACT,
) -> float | np.ndarray:
    """Robustness of ``formula`` (intervals in steps) on sampled signals.

    Args:
        formula: an IR formula whose intervals are `StepInterval` (see `normalize`).
        signals: name -> samples, shape (N+1,) or (K, N+1) for a scalar signal, or
            (K, N+1, width) for a vector signal (position, rotor speeds...).
        regions: the regions the formula's `in region` predicates name.
        frames: the pose of each named frame; a pose may carry a batch of K poses, or be
            timed (a pose per sample, as many as the signals have; see `FramePose`).
        trace: return the robustness at every k = 0..N, not only at k = 0.
        semantics: `EXACT` (default) or `SmoothSemantics(lambda)`.

    Returns:
        A float (one trace, k = 0), an array (K,) for a batch, or with ``trace`` the
        arrays (N+1,) or (K, N+1).
    """
    batched = any(np.ndim(v) >= 2 for v in signals.values())
    values = {name: _as_signal(name, v) for name, v in signals.items()}
    out = evaluate(formula, values, regions=regions, frames=frames, trace=trace,
                   semantics=semantics)
    if not batched and out.shape[0] == 1:
        out = out[0]
    if not trace and np.ndim(out) == 0:
        return float(out)
    return out


def evaluate(
    formula: ir.Formula,
    signals: Mapping[str, np.ndarray],
    *,
    regions: Mapping[str, ir.Region] | None = None,
    frames: Mapping[str, FramePose] | None = None,
    trace: bool = False,
    semantics: Semantics = EXACT,
    chunk: int | None = None,
) -> np.ndarray:
    """Like `robustness`, on signals already shaped (width, K, N+1); returns (K,) or
    (K, N+1). Frames whose pose holds K poses ((K, 3) position [m], (K, 3, 3) rotation)
    are evaluated ``chunk`` poses at a time (default `POSE_CHUNK`), the parts of the
    formula that do not depend on them once; a batch of K trajectories ``chunk`` at a
    time too (default: `TRACE_CHUNK` elements per trace)."""
    return evaluate_all([Request(formula, semantics, trace)], signals, regions=regions,
                        frames=frames, chunk=chunk)[0]


@dataclass(frozen=True, slots=True)
class Request:
    """One robustness asked of `evaluate_all`: a formula (intervals in steps), the algebra
    it is evaluated in, and whether its whole trace (else the value at 0)."""

    formula: ir.Formula
    semantics: Semantics = EXACT
    trace: bool = False


def evaluate_all(
    requests: Sequence[Request],
    signals: Mapping[str, np.ndarray],
    *,
    regions: Mapping[str, ir.Region] | None = None,
    frames: Mapping[str, FramePose] | None = None,
    chunk: int | None = None,
) -> list[np.ndarray]:
    """`evaluate` of several formulas on the same signals and frames, one result per
    request ((K,) or (K, N+1)); each chunk's predicate traces (region distances in the
    sampled frames...) are computed once for all of them."""
    if not signals:
        raise MonitorError("no signals given")
    if not requests:
        return []
    shapes = signal_shapes(signals)
    lengths = {length for _, length in shapes}
    batches = {batch for batch, _ in shapes} - {1}
    if len(lengths) != 1 or len(batches) > 1:
        raise MonitorError("all signals must have the same number of samples and traces")
    length = lengths.pop()
    frames = dict(frames or {})
    check_pose_lengths(frames, length)
    poses = {p.batch for p in frames.values() if p.batch is not None}
    if len(poses) > 1 or (poses and batches and poses != batches):
        raise MonitorError("all sampled frames need the same number of realisations")
    batch = max(batches | poses | {1})
    # one padding for all: a request padded more than it needs reads the same held samples
    pad = max(_padding(r, length) for r in requests)
    # without padding a lazy table stays lazy: each signal built when first read
    padded = signals if pad == 0 else {name: hold(v, pad) for name, v in signals.items()}
    regions = dict(regions or {})
    if chunk is None:
        chunk = POSE_CHUNK if poses else max(1, TRACE_CHUNK // (length + pad))
    outputs: list[list[np.ndarray]] = [[] for _ in requests]
    for start in range(0, batch, chunk):
        stop = min(start + chunk, batch)
        part = padded if stop - start == batch or not batches else {  # a lazy table: built
            name: v if v.shape[1] == 1 else v[:, start:stop] for name, v in padded.items()}
        part_frames = frames if not poses else {
            name: _slice(p, start, stop) for name, p in frames.items()}
        # one request computes each predicate on the samples it needs, several share them
        shared = {} if len(requests) > 1 else None
        for request, parts in zip(requests, outputs, strict=True):
            # without the trace only the value at 0 is needed, so each subformula is
            # computed only on the samples that value depends on
            out = Evaluator(part, regions, part_frames, request.semantics,
                            predicates=shared).formula(
                request.formula, None if request.trace else 1)
            out = np.broadcast_to(out, (stop - start, out.shape[1]))
            parts.append(np.array(out[:, :length]) if request.trace else np.array(out[:, 0]))
    return [parts[0] if len(parts) == 1 else np.concatenate(parts, axis=0)
            for parts in outputs]


def _padding(request: Request, length: int) -> int:
    """Held samples past the last one that ``request`` reads."""
    horizon = formula_horizon(request.formula, 1.0)
    return horizon if request.trace else max(0, horizon - (length - 1))


def _slice(pose: FramePose, start: int, stop: int) -> FramePose:
    """Poses (or timed tracks) start..stop-1 of a batch (a single pose as it is)."""
    if pose.batch is None:
        return pose
    return FramePose(np.asarray(pose.position[start:stop], float),
                     np.asarray(pose.rotation[start:stop], float), timed=pose.timed)


def _as_signal(name: str, value) -> np.ndarray:
    """A user's samples as (width, K, N+1); empty or non-finite samples are refused (a NaN
    would come back as a plausible-looking robustness)."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise MonitorError(f"signal '{name}' is not an array of numbers") from None
    if array.size == 0:
        raise MonitorError(f"signal '{name}' has no samples")
    if not np.isfinite(array).all():
        index = tuple(int(i) for i in np.argwhere(~np.isfinite(array))[0])
        raise MonitorError(f"signal '{name}' has the non-finite value {array[index]} at "
                           f"index {index if len(index) > 1 else index[0]}")
    if array.ndim == 1:
        return array[None, None, :]
    if array.ndim == 2:
        return array[None, :, :]
    if array.ndim == 3:  # (K, N+1, width) as the user gives it
        return np.ascontiguousarray(np.moveaxis(array, 2, 0))
    raise MonitorError(f"signal '{name}' has {array.ndim} dimensions; expected 1 to 3")
