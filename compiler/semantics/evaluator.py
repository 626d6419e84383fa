"""One walk of the IR over sampled signals, in any `Semantics`.

Signals have shape (width, B, L): each component is one contiguous (B, L) block. A frame
pose may carry a batch of K poses ((K, 3) positions, (K, 3, 3) rotations) or be timed (a pose
per sample, see `FramePose`; held past its last sample); predicates keep
their own batch (1 when they depend on neither a batch of signals nor of poses) and the
algebra broadcasts, so a fixed part of the formula is evaluated once.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from stlmission.compiler import ir
from stlmission.compiler.semantics.algebras import (
    Semantics,
    after_delay,
    shift,
    window_recursion,
)
from stlmission.compiler.semantics.expressions import NUMPY, MonitorError, expression_value
from stlmission.compiler.semantics.geometry import (
    FramePose,
    held_pose,
    region_faces,
    shape_faces,
)


def hold(signal: np.ndarray, pad: int) -> np.ndarray:
    """(width, B, L) -> (width, B, L + pad), the last sample held."""
    if pad == 0:
        return signal
    return np.concatenate([signal, np.repeat(signal[:, :, -1:], pad, axis=2)], axis=2)


class Evaluator:
    """Robustness traces of formulas on held signals; ``atoms`` fixes the trace of some
    predicates (e.g. bounds over unknown poses)."""

    def __init__(self, signals: Mapping[str, np.ndarray], regions: Mapping[str, ir.Region],
                 frames: Mapping[str, FramePose], semantics: Semantics,
                 atoms: Mapping[ir.Predicate, np.ndarray] | None = None):
        self.signals = signals
        self.regions = regions
        self.frames = frames
        self.semantics = semantics
        self.atoms = atoms or {}
        self.length = max(v.shape[2] for v in signals.values())
        self.batch = max(v.shape[1] for v in signals.values())
        self._coordinates: dict[tuple[str, ir.Expr], list[np.ndarray]] = {}

    def formula(self, f: ir.Formula) -> np.ndarray:
        sem = self.semantics
        if isinstance(f, ir.TrueF):
            return np.full((self.batch, self.length), np.inf)
        if isinstance(f, ir.FalseF):
            return np.full((self.batch, self.length), -np.inf)
        if isinstance(f, ir.Not):
            return sem.negate(self.formula(f.arg))
        if isinstance(f, ir.And):
            return sem.minimum([self.formula(a) for a in f.args])
        if isinstance(f, ir.Or):
            return sem.maximum([self.formula(a) for a in f.args])
        if isinstance(f, ir.Implies):
            return sem.maximum([sem.negate(self.formula(f.lhs)), self.formula(f.rhs)])
        if isinstance(f, ir.Always):
            lo, hi = steps(f.interval)
            return sem.window_min(self.formula(f.arg), lo, hi)
        if isinstance(f, ir.Eventually):
            lo, hi = steps(f.interval)
            return sem.window_max(self.formula(f.arg), lo, hi)
        if isinstance(f, ir.Until):
            return self._until(f.interval, self.formula(f.lhs), self.formula(f.rhs))
        if isinstance(f, ir.Release):
            return self._release(f.interval, self.formula(f.lhs), self.formula(f.rhs))
        if isinstance(f, ir.Next):
            return shift(self.formula(f.arg), 1)
        return self.predicate(f)

    def _until(self, interval: ir.Interval, lhs: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """max over k' in [k+a, k+b] of min(rhs(k'), min over [k, k'] of lhs): the
        algebra's fast form if it has one, else U_0 = min(lhs, rhs),
        U_j(k) = min(lhs(k), max(rhs(k), U_{j-1}(k+1))); with a > 0 the first a steps
        only constrain lhs: min(G[0, a-1] lhs, U'(k + a))."""
        sem = self.semantics
        lo, hi = steps(interval)
        out = sem.fast_until(lhs, rhs, hi - lo)
        if out is None:
            out = window_recursion(lhs, rhs, hi - lo, sem.minimum, sem.maximum)
        return after_delay(out, lhs, lo, sem.minimum, sem.window_min)

    def _release(self, interval: ir.Interval, lhs: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """The dual recursion, written with the algebra's own min/max (not as -until(-.),
        which would turn the smooth under-approximation into an over-approximation):
        R_0 = max(lhs, rhs), R_j(k) = max(lhs(k), min(rhs(k), R_{j-1}(k+1))), and with
        a > 0: max(F[0, a-1] lhs, R'(k + a))."""
        sem = self.semantics
        lo, hi = steps(interval)
        out = sem.fast_release(lhs, rhs, hi - lo)
        if out is None:
            out = window_recursion(lhs, rhs, hi - lo, sem.maximum, sem.minimum)
        return after_delay(out, lhs, lo, sem.maximum, sem.window_max)

    def predicate(self, p: ir.Predicate) -> np.ndarray:
        if self.atoms and p in self.atoms:
            return self.atoms[p]
        if isinstance(p, ir.Compare):
            lhs, rhs = self.expr(p.lhs), self.expr(p.rhs)
            margin = lhs - rhs if p.op == ">=" else rhs - lhs
            return self._min_components(margin) / p.scale
        if isinstance(p, ir.InRange):
            value, lo, hi = self.expr(p.expr), self.expr(p.lo), self.expr(p.hi)
            if lo.size == 1 and hi.size == 1:
                # constant bounds: min(v - lo, hi - v) = half-width - |v - centre|
                centre, half = (lo + hi) / 2, (hi - lo) / 2
                margin = value - centre
                np.abs(margin, out=margin)
                np.subtract(half, margin, out=margin)
            else:
                margin = np.minimum(value - lo, hi - value)
            return self._min_components(margin) / p.scale
        if isinstance(p, ir.InRegion):
            return self._region_distance(p) / p.scale
        raise MonitorError(f"cannot evaluate {type(p).__name__}")

    def _region_distance(self, p: ir.InRegion) -> np.ndarray:
        """min over faces of offset_f - normal_f . position: positive inside [m]."""
        position = self.expr(p.expr)
        if p.region not in self.regions:
            raise MonitorError(f"no region '{p.region}' given to the evaluator")
        region = self.regions[p.region]
        pose = self.frames.get(region.frame) if region.frame is not None else None
        if pose is not None and (pose.timed or pose.batch is not None):
            return _faces_distance(region.shape, self._frame_coordinates(region.frame, p.expr))
        box = _axis_aligned_box(region, self.frames)
        if box is not None:  # half-width - |p - centre| per axis, then the min over axes
            centre, half = box
            out = None
            for axis in range(len(centre)):
                margin = position[axis] - centre[axis]
                np.abs(margin, out=margin)
                np.subtract(half[axis], margin, out=margin)
                out = margin if out is None else np.minimum(out, margin, out=out)
            return np.broadcast_to(out, (self.batch, self.length))
        normals, offsets = region_faces(region, self.frames)
        out = None
        for f in range(normals.shape[-2]):
            # skip zero coefficients (boxes touch one axis)
            distance = np.full((1, 1), offsets[f])
            for axis in range(normals.shape[-1]):
                if normals[f, axis] != 0.0:
                    distance = distance - normals[f, axis] * position[axis]
            out = distance if out is None else np.minimum(out, distance)
        return np.broadcast_to(out, (self.batch, self.length))

    def _frame_coordinates(self, frame: str, expr: ir.Expr) -> list[np.ndarray]:
        """q_i[k, t] = sum_j R[k, j, i] (p[t, j] - o[k, j]): the point in each of the K
        poses of ``frame``, as three (K, L) arrays (computed once per frame and point); for a
        timed pose R and o also depend on t."""
        key = (frame, expr)
        if key not in self._coordinates:
            p = self.expr(expr)  # (3, B, L)
            pose = self.frames[frame]
            if pose.timed:
                self._coordinates[key] = _timed_coordinates(held_pose(pose, self.length), p)
                return self._coordinates[key]
            R, o = pose.rotation, pose.position
            coords = []
            for i in range(3):
                q = _outer(R[:, 0, i], p[0])
                q += _outer(R[:, 1, i], p[1])
                q += _outer(R[:, 2, i], p[2])
                q -= (R[:, :, i] * o).sum(axis=1)[:, None]
                coords.append(q)
            self._coordinates[key] = coords
        return self._coordinates[key]

    def _min_components(self, margin: np.ndarray) -> np.ndarray:
        out = np.minimum.reduce(margin, axis=0) if margin.shape[0] > 1 else margin[0]
        return np.broadcast_to(out, (self.batch, self.length))

    def expr(self, e: ir.Expr) -> np.ndarray:
        """Values of shape (width, B, L) (or broadcastable to it)."""
        return expression_value(e, self.signals, NUMPY)


def _outer(weights: np.ndarray, values: np.ndarray) -> np.ndarray:
    """(K,) weights times (B, L) values -> (K, L), for B = 1 or B = K."""
    if values.shape[0] == 1:
        return np.multiply.outer(weights, values[0])
    return weights[:, None] * values


def _timed_coordinates(pose: FramePose, p: np.ndarray) -> list[np.ndarray]:
    """q_i[., t] = sum_j R[., t, j, i] (p_j[., t] - o[., t, j]) for a timed pose of L samples
    (one track, R (L, 3, 3), or K, R (K, L, 3, 3)) and a point p (3, B, L): three (B, L) or
    (K, L) arrays."""
    R, o = pose.rotation, pose.position
    offsets = [p[j] - o[..., j] for j in range(3)]
    return [sum(R[..., j, i] * offsets[j] for j in range(3)) for i in range(3)]


def _faces_distance(shape: ir.Box | ir.Polytope, q: list[np.ndarray]) -> np.ndarray:
    """min over faces of b_f - n_f . q for a point q given in the region's frame [m]."""
    if isinstance(shape, ir.Box):
        lo, hi = np.asarray(shape.lo), np.asarray(shape.hi)
        centre, half = (lo + hi) / 2, (hi - lo) / 2
        out = None
        d = np.empty_like(q[0])
        for i in range(3):
            np.subtract(q[i], centre[i], out=d)
            np.abs(d, out=d)
            np.subtract(half[i], d, out=d)
            if out is None:
                out, d = d, np.empty_like(d)
            else:
                np.minimum(out, d, out=out)
        return out
    normals, offsets = shape_faces(shape)
    out = None
    for n, b in zip(normals, offsets, strict=True):
        d = b - (n[0] * q[0] + n[1] * q[1] + n[2] * q[2])
        out = d if out is None else np.minimum(out, d, out=out)
    return out


def _axis_aligned_box(region: ir.Region, frames: Mapping[str, FramePose]
                      ) -> tuple[np.ndarray, np.ndarray] | None:
    """Centre and half-widths [m] in the world of a box whose frame (if any) has one
    unrotated pose; None otherwise."""
    if not isinstance(region.shape, ir.Box):
        return None
    lo, hi = np.array(region.shape.lo), np.array(region.shape.hi)
    if region.frame is not None:
        pose = frames.get(region.frame)
        if pose is None or pose.timed or not np.array_equal(pose.rotation, np.eye(3)):
            return None
        lo, hi = lo + pose.position, hi + pose.position
    return (lo + hi) / 2, (hi - lo) / 2


def steps(interval: ir.Interval) -> tuple[int, int]:
    """(lo, hi) of an interval in steps."""
    if not isinstance(interval, ir.StepInterval):
        raise MonitorError("the formula's intervals are in seconds: normalise it first")
    return interval.lo, interval.hi
