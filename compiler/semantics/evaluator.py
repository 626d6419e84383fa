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
from stlmission.compiler.semantics.expressions import MonitorError, NumpyAlgebra, expression_value
from stlmission.compiler.semantics.geometry import (
    FramePose,
    held_pose,
    region_faces,
    shape_faces,
)
from stlmission.compiler.semantics.signal_table import LazySignals, signal_prefix, signal_shapes
from stlmission.compiler.semantics.windows import IN_CACHE


def hold(signal: np.ndarray, pad: int) -> np.ndarray:
    """(width, B, L) -> (width, B, L + pad), the last sample held."""
    if pad == 0:
        return signal
    return np.concatenate([signal, np.repeat(signal[:, :, -1:], pad, axis=2)], axis=2)


class Evaluator:
    """Robustness traces of formulas on held signals; ``atoms`` fixes the trace of some
    predicates (e.g. bounds over unknown poses); ``predicates``, a cache of predicate
    traces (every sample) shared by evaluators of the same signals and frames. ``formula(f,
    samples)`` computes only the first ``samples`` values of f, and of each subformula only
    the samples they need."""

    def __init__(self, signals: Mapping[str, np.ndarray], regions: Mapping[str, ir.Region],
                 frames: Mapping[str, FramePose], semantics: Semantics,
                 atoms: Mapping[ir.Predicate, np.ndarray] | None = None,
                 predicates: dict[ir.Predicate, np.ndarray] | None = None):
        self.signals = signals
        self.regions = regions
        self.frames = frames
        self.semantics = semantics
        self.atoms = atoms or {}
        self.shared = predicates
        shapes = signal_shapes(signals)
        self.batch = max(batch for batch, _ in shapes)
        self.length = max(length for _, length in shapes)
        self._coordinates: dict[tuple[str, ir.Expr, int], list[np.ndarray]] = {}
        self._prefixes: dict[int, Mapping[str, np.ndarray]] = {self.length: signals}
        self._samples = self.length

    def formula(self, f: ir.Formula, samples: int | None = None) -> np.ndarray:
        """The first ``samples`` values (all by default) of f's trace, (B, samples)."""
        outer = self._samples
        self._samples = self.length if samples is None else min(samples, self.length)
        try:
            return self._formula(f)
        finally:
            self._samples = outer

    def _formula(self, f: ir.Formula) -> np.ndarray:
        sem = self.semantics
        n = self._samples
        if isinstance(f, ir.TrueF):
            return np.full((self.batch, n), np.inf)
        if isinstance(f, ir.FalseF):
            return np.full((self.batch, n), -np.inf)
        if isinstance(f, ir.Not):
            return sem.negate(self._formula(f.arg))
        if isinstance(f, ir.And):
            return sem.minimum([self._formula(a) for a in f.args])
        if isinstance(f, ir.Or):
            return sem.maximum([self._formula(a) for a in f.args])
        if isinstance(f, ir.Implies):
            return sem.maximum([sem.negate(self._formula(f.lhs)), self._formula(f.rhs)])
        if isinstance(f, ir.Always | ir.Eventually):
            lo, hi = steps(f.interval)
            window = sem.window_min if isinstance(f, ir.Always) else sem.window_max
            return window(self.formula(f.arg, n + hi), lo, hi, n)[:, :n]
        if isinstance(f, ir.Until | ir.Release):
            _, hi = steps(f.interval)
            lhs, rhs = self.formula(f.lhs, n + hi), self.formula(f.rhs, n + hi)
            combine = self._until if isinstance(f, ir.Until) else self._release
            return combine(f.interval, lhs, rhs, n)[:, :n]
        if isinstance(f, ir.Next):
            return shift(self.formula(f.arg, n + 1), 1)[:, :n]
        return self.predicate(f)

    def _until(self, interval: ir.Interval, lhs: np.ndarray, rhs: np.ndarray, samples: int
               ) -> np.ndarray:
        """max over k' in [k+a, k+b] of min(rhs(k'), min over [k, k'] of lhs) for the
        first ``samples`` k: the algebra's fast form if it has one, else U_0 =
        min(lhs, rhs), U_j(k) = min(lhs(k), max(rhs(k), U_{j-1}(k+1))); with a > 0 the
        first a steps only constrain lhs: min(G[0, a-1] lhs, U'(k + a))."""
        sem = self.semantics
        lo, hi = steps(interval)
        out = sem.fast_until(lhs, rhs, hi - lo, samples + lo)
        if out is None:
            out = window_recursion(lhs, rhs, hi - lo, sem.minimum, sem.maximum, samples + lo)
        return after_delay(out, lhs, lo, sem.minimum, sem.window_min, samples)

    def _release(self, interval: ir.Interval, lhs: np.ndarray, rhs: np.ndarray,
                 samples: int) -> np.ndarray:
        """The dual recursion, written with the algebra's own min/max (not as -until(-.),
        which would turn the smooth under-approximation into an over-approximation):
        R_0 = max(lhs, rhs), R_j(k) = max(lhs(k), min(rhs(k), R_{j-1}(k+1))), and with
        a > 0: max(F[0, a-1] lhs, R'(k + a))."""
        sem = self.semantics
        lo, hi = steps(interval)
        out = sem.fast_release(lhs, rhs, hi - lo, samples + lo)
        if out is None:
            out = window_recursion(lhs, rhs, hi - lo, sem.maximum, sem.minimum, samples + lo)
        return after_delay(out, lhs, lo, sem.maximum, sem.window_max, samples)

    def predicate(self, p: ir.Predicate) -> np.ndarray:
        if self.atoms and p in self.atoms:
            return self.atoms[p][:, : self._samples]
        if self.shared is None:
            return self._predicate(p)
        if p not in self.shared:
            # on every sample, for whichever evaluator of these signals needs it next
            outer, self._samples = self._samples, self.length
            try:
                self.shared[p] = self._predicate(p)
            finally:
                self._samples = outer
        return self.shared[p][:, : self._samples]

    def _predicate(self, p: ir.Predicate) -> np.ndarray:
        margin = _divide(self._margin(p), p.scale)
        # a region in a batch of poses has the poses' batch, the rest the signals'
        return np.broadcast_to(margin, (max(self.batch, margin.shape[0]), self._samples))

    def _margin(self, p: ir.Predicate) -> np.ndarray:
        """The predicate's robustness before its scale, (B, n) or (1, n), in an array of its
        own (the caller divides it in place)."""
        if isinstance(p, ir.Compare):
            lhs, rhs = self.expr(p.lhs), self.expr(p.rhs)
            return _min_components(lhs - rhs if p.op == ">=" else rhs - lhs)
        if isinstance(p, ir.InRange):
            lo, hi = self.expr(p.lo), self.expr(p.hi)
            if lo.size == 1 and hi.size == 1:
                # constant bounds: min(v - lo, hi - v) = half-width - |v - centre|
                centre, half = ((lo + hi) / 2).item(), ((hi - lo) / 2).item()
                rows = self.components(p.expr)
                if len(rows) > 1:
                    return _in_constant_range(rows, centre, half)
                margin = rows[0] - centre
                np.abs(margin, out=margin)
                return np.subtract(half, margin, out=margin)
            value = self.expr(p.expr)
            return _min_components(np.minimum(value - lo, hi - value))
        if isinstance(p, ir.InRegion):
            return self._region_distance(p)
        raise MonitorError(f"cannot evaluate {type(p).__name__}")

    def _region_distance(self, p: ir.InRegion) -> np.ndarray:
        """min over faces of offset_f - normal_f . position: positive inside [m]."""
        position = self.components(p.expr)
        if p.region not in self.regions:
            raise MonitorError(f"no region '{p.region}' given to the evaluator")
        region = self.regions[p.region]
        pose = self.frames.get(region.frame) if region.frame is not None else None
        if pose is not None and (pose.timed or pose.batch is not None):
            return _faces_distance(region.shape, self._frame_coordinates(region.frame, p.expr))
        box = _axis_aligned_box(region, self.frames)
        if box is not None:
            return _box_distance(position, *box)
        normals, offsets = region_faces(region, self.frames)
        out = None
        for f in range(normals.shape[-2]):
            # skip zero coefficients (boxes touch one axis)
            distance = np.full((1, 1), offsets[f])
            for axis in range(normals.shape[-1]):
                if normals[f, axis] != 0.0:
                    distance = distance - normals[f, axis] * position[axis]
            out = distance if out is None else np.minimum(out, distance)
        return out

    def _frame_coordinates(self, frame: str, expr: ir.Expr) -> list[np.ndarray]:
        """q_i[k, t] = sum_j R[k, j, i] (p[t, j] - o[k, j]): the point in each of the K
        poses of ``frame``, as three (K, L) arrays (computed once per frame and point); for a
        timed pose R and o also depend on t."""
        key = (frame, expr, self._samples)
        if key not in self._coordinates:
            p = self.components(expr)  # 3 x (B, n)
            pose = self.frames[frame]
            if pose.timed:
                self._coordinates[key] = _timed_coordinates(
                    _first_samples(held_pose(pose, self.length), self._samples), p)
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

    def expr(self, e: ir.Expr) -> np.ndarray:
        """Values of shape (width, B, n) (or broadcastable to it) on the first n samples."""
        return expression_value(e, self._prefix(), COLUMNS)

    def components(self, e: ir.Expr) -> list[np.ndarray]:
        """The components (B, n) of a vector value on the first n samples; a signal of a
        lazy table's straight from its columns, never stacked."""
        signals = self._prefix()
        if (isinstance(e, ir.SignalRef) and e.frame is None and e.component is None
                and isinstance(signals, LazySignals) and e.name in signals):
            return signals.components(e.name)
        return list(self.expr(e))

    def _prefix(self) -> Mapping[str, np.ndarray]:
        n = self._samples
        if n not in self._prefixes:
            self._prefixes[n] = signal_prefix(self.signals, n)
        return self._prefixes[n]


class ColumnAlgebra(NumpyAlgebra):
    """`NumpyAlgebra`, reading one component of a lazy table's signal (``position.x``)
    from its column rather than from the stacked signal."""

    def signal(self, signals: Mapping[str, np.ndarray], ref: ir.SignalRef) -> np.ndarray:
        if (ref.component is not None and ref.frame is None
                and isinstance(signals, LazySignals) and ref.name in signals):
            rows = signals.components(ref.name)
            if ref.component < len(rows):
                return rows[ref.component][None]
        return super().signal(signals, ref)


COLUMNS = ColumnAlgebra()


def _min_components(margin: np.ndarray) -> np.ndarray:
    """min over the components of a margin (width, B, n) -> (B, n)."""
    return np.minimum.reduce(margin, axis=0) if margin.shape[0] > 1 else margin[0]


def _divide(margin: np.ndarray, scale: float) -> np.ndarray:
    """margin / scale, in place (a predicate's margin is an array of its own; x / 1 is x)."""
    if scale != 1.0:
        np.divide(margin, scale, out=margin)
    return margin


def _box_distance(position: list[np.ndarray], centre: np.ndarray, half: np.ndarray
                  ) -> np.ndarray:
    """min over axes of half-width - |p - centre| [m] for positions given by component
    (each (B, L)), in chunks of rows that stay in cache through the passes over the axes."""
    batch, length = position[0].shape
    rows = max(1, IN_CACHE // length)
    out = np.empty((batch, length))
    margin = np.empty((min(rows, batch), length))
    for start in range(0, batch, rows):
        part = out[start : start + rows]
        scratch = margin[: part.shape[0]]
        for axis in range(len(centre)):
            target = part if axis == 0 else scratch
            np.subtract(position[axis][start : start + rows], centre[axis], out=target)
            np.abs(target, out=target)
            np.subtract(half[axis], target, out=target)
            if axis > 0:
                np.minimum(part, target, out=part)
    return out


def _in_constant_range(value: list[np.ndarray], centre: float, half: float) -> np.ndarray:
    """min over components of half - |v_i - centre| for a value given by component (each
    (B, L)): the largest |v_i - centre| is max(max v - centre, centre - min v), exactly
    (rounded subtraction is monotone), so two running extremes replace the passes over
    every component."""
    high, low = np.maximum(value[0], value[1]), np.minimum(value[0], value[1])
    for component in value[2:]:
        np.maximum(high, component, out=high)
        np.minimum(low, component, out=low)
    np.subtract(high, centre, out=high)
    np.subtract(centre, low, out=low)
    np.maximum(high, low, out=high)
    return np.subtract(half, high, out=high)


def _outer(weights: np.ndarray, values: np.ndarray) -> np.ndarray:
    """(K,) weights times (B, L) values -> (K, L), for B = 1 or B = K."""
    if values.shape[0] == 1:
        return np.multiply.outer(weights, values[0])
    return weights[:, None] * values


def _first_samples(pose: FramePose, samples: int) -> FramePose:
    """A timed pose's first ``samples`` poses (one track or K)."""
    return FramePose(pose.position[..., :samples, :], pose.rotation[..., :samples, :, :],
                     timed=True)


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
