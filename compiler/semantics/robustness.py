"""Robustness of STL formulas over sampled signals, vectorised over a batch axis.

One walk of the IR (`_Evaluator`) serves two algebras: `EXACT` (min/max, sliding
windows by SciPy's O(N) min/max filters) and `SmoothSemantics` (the paper's smooth
min = -(1/l) log sum exp(-l r), smooth max = Boltzmann mean sum r e^{l r} / sum e^{l r}).
Both under-approximate on any formula in negation normal form, so smooth <= exact.

Arrays: a trace has shape (K, L); internally a signal has shape (width, K, L) so that
each component is one contiguous (K, L) block. Windows that reach
past the last sample see the last sample held (``extend hold``); the checker rejects
formulas that need that unless the mission asks for it, so at k = 0 it never matters.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from stlmission.compiler import ir
from stlmission.compiler.semantics.arithmetic import BINARY_OPERATIONS
from stlmission.compiler.semantics.geometry import FramePose, region_faces
from stlmission.compiler.walk import formula_horizon


class Semantics(Protocol):
    """The algebra a robustness walk uses: n-ary min/max and forward windows."""

    def minimum(self, traces: Sequence[np.ndarray]) -> np.ndarray: ...
    def maximum(self, traces: Sequence[np.ndarray]) -> np.ndarray: ...
    def window_min(self, trace: np.ndarray, lo: int, hi: int) -> np.ndarray: ...
    def window_max(self, trace: np.ndarray, lo: int, hi: int) -> np.ndarray: ...


def _shift(trace: np.ndarray, lo: int) -> np.ndarray:
    """out[:, k] = trace[:, min(k + lo, L - 1)] (last sample held)."""
    if lo == 0:
        return trace
    length = trace.shape[1]
    out = np.empty_like(trace)
    lo = min(lo, length - 1)
    out[:, : length - lo] = trace[:, lo:]
    out[:, length - lo :] = trace[:, -1:]
    return out


class ExactSemantics:
    """Exact robustness: min and max, windows by van Herk/Gil-Werman filters (SciPy)."""

    def minimum(self, traces: Sequence[np.ndarray]) -> np.ndarray:
        out = traces[0]
        for trace in traces[1:]:
            out = np.minimum(out, trace)
        return out

    def maximum(self, traces: Sequence[np.ndarray]) -> np.ndarray:
        out = traces[0]
        for trace in traces[1:]:
            out = np.maximum(out, trace)
        return out

    # scipy.ndimage is imported where it is used: it takes 0.3 s, and loading a mission
    # (then `stlmission plan`'s fork of its warm start) needs no evaluation
    def window_min(self, trace: np.ndarray, lo: int, hi: int) -> np.ndarray:
        from scipy.ndimage import minimum_filter1d

        width = hi - lo + 1
        if width > 1:
            trace = minimum_filter1d(trace, width, axis=1, mode="nearest", origin=-(width // 2))
        return _shift(trace, lo)

    def window_max(self, trace: np.ndarray, lo: int, hi: int) -> np.ndarray:
        from scipy.ndimage import maximum_filter1d

        width = hi - lo + 1
        if width > 1:
            trace = maximum_filter1d(trace, width, axis=1, mode="nearest", origin=-(width // 2))
        return _shift(trace, lo)


@dataclass(frozen=True, slots=True)
class SmoothSemantics:
    """The paper's smooth robustness with parameter ``smoothing`` (lambda > 0)."""

    smoothing: float

    def minimum(self, traces: Sequence[np.ndarray]) -> np.ndarray:
        return self._soft_min(np.stack(traces, axis=-1))

    def maximum(self, traces: Sequence[np.ndarray]) -> np.ndarray:
        return self._soft_max(np.stack(traces, axis=-1))

    def window_min(self, trace: np.ndarray, lo: int, hi: int) -> np.ndarray:
        return self._soft_min(self._windows(trace, lo, hi))

    def window_max(self, trace: np.ndarray, lo: int, hi: int) -> np.ndarray:
        return self._soft_max(self._windows(trace, lo, hi))

    @staticmethod
    def _windows(trace: np.ndarray, lo: int, hi: int) -> np.ndarray:
        padded = np.concatenate([trace, np.repeat(trace[:, -1:], hi, axis=1)], axis=1)
        return sliding_window_view(padded, hi - lo + 1, axis=1)[:, lo : lo + trace.shape[1]]

    def _soft_min(self, values: np.ndarray) -> np.ndarray:
        l = self.smoothing
        # log-sum-exp, shifted by the true min for numerical safety
        low = values.min(axis=-1, keepdims=True)
        safe = np.where(np.isfinite(low), low, 0.0)
        total = np.exp(-l * (values - safe)).sum(axis=-1)
        return safe[..., 0] - np.log(total) / l

    def _soft_max(self, values: np.ndarray) -> np.ndarray:
        l = self.smoothing
        high = values.max(axis=-1, keepdims=True)
        safe = np.where(np.isfinite(high), high, 0.0)
        weights = np.exp(l * (values - safe))
        finite = np.where(np.isfinite(values), values, 0.0)
        return (finite * weights).sum(axis=-1) / weights.sum(axis=-1)


EXACT = ExactSemantics()


class MonitorError(ValueError):
    """Signals that do not fit the formula (missing, wrong shape, unnormalised)."""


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
        frames: the pose of each named frame; a pose may carry a batch of K poses.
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
) -> np.ndarray:
    """Like `robustness`, on signals already shaped (width, K, N+1); returns (K,) or
    (K, N+1)."""
    if not signals:
        raise MonitorError("no signals given")
    lengths = {v.shape[2] for v in signals.values()}
    batches = {v.shape[1] for v in signals.values()} - {1}
    if len(lengths) != 1 or len(batches) > 1:
        raise MonitorError("all signals must have the same number of samples and traces")
    length = lengths.pop()
    batch = batches.pop() if batches else 1
    horizon = formula_horizon(formula, 1.0)
    pad = horizon if trace else max(0, horizon - (length - 1))
    padded = {name: _hold(v, pad) for name, v in signals.items()}
    evaluator = _Evaluator(padded, dict(regions or {}), dict(frames or {}), semantics)
    out = evaluator.formula(formula)
    out = np.broadcast_to(out, (batch, length + pad))
    return np.array(out[:, :length]) if trace else np.array(out[:, 0])


def _as_signal(name: str, value) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.ndim == 1:
        return array[None, None, :]
    if array.ndim == 2:
        return array[None, :, :]
    if array.ndim == 3:  # (K, N+1, width) as the user gives it
        return np.ascontiguousarray(np.moveaxis(array, 2, 0))
    raise MonitorError(f"signal '{name}' has {array.ndim} dimensions; expected 1 to 3")


def _hold(signal: np.ndarray, pad: int) -> np.ndarray:
    """(width, K, L) -> (width, K, L + pad), the last sample held."""
    if pad == 0:
        return signal
    return np.concatenate([signal, np.repeat(signal[:, :, -1:], pad, axis=2)], axis=2)


class _Evaluator:
    """One walk of the IR; ``semantics`` decides min/max and windows."""

    def __init__(self, signals, regions, frames, semantics: Semantics):
        self.signals = signals
        self.regions = regions
        self.frames = frames
        self.semantics = semantics
        self.length = max(v.shape[2] for v in signals.values())
        self.batch = max(v.shape[1] for v in signals.values())

    def formula(self, f: ir.Formula) -> np.ndarray:
        sem = self.semantics
        if isinstance(f, ir.TrueF):
            return np.full((self.batch, self.length), np.inf)
        if isinstance(f, ir.FalseF):
            return np.full((self.batch, self.length), -np.inf)
        if isinstance(f, ir.Not):
            return -self.formula(f.arg)
        if isinstance(f, ir.And):
            return sem.minimum([self.formula(a) for a in f.args])
        if isinstance(f, ir.Or):
            return sem.maximum([self.formula(a) for a in f.args])
        if isinstance(f, ir.Implies):
            return sem.maximum([-self.formula(f.lhs), self.formula(f.rhs)])
        if isinstance(f, ir.Always):
            lo, hi = _steps(f.interval)
            return sem.window_min(self.formula(f.arg), lo, hi)
        if isinstance(f, ir.Eventually):
            lo, hi = _steps(f.interval)
            return sem.window_max(self.formula(f.arg), lo, hi)
        if isinstance(f, ir.Until):
            return self._until(f.interval, self.formula(f.lhs), self.formula(f.rhs))
        if isinstance(f, ir.Release):
            return self._release(f.interval, self.formula(f.lhs), self.formula(f.rhs))
        if isinstance(f, ir.Next):
            return _shift(self.formula(f.arg), 1)
        return self.predicate(f)

    def _until(self, interval: ir.Interval, lhs: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """max over k' in [k+a, k+b] of min(rhs(k'), min over [k, k'] of lhs).

        With a = 0: U_0 = min(lhs, rhs), U_j(k) = min(lhs(k), max(rhs(k), U_{j-1}(k+1))).
        With a > 0 the first a steps only constrain lhs: min(G[0, a-1] lhs, U'(k + a)).
        """
        sem = self.semantics
        lo, hi = _steps(interval)
        if isinstance(sem, ExactSemantics):
            out = _exact_until(lhs, rhs, hi - lo)
        else:
            out = _window_recursion(lhs, rhs, hi - lo, sem.minimum, sem.maximum)
        return _after_delay(out, lhs, lo, sem.minimum, sem.window_min)

    def _release(self, interval: ir.Interval, lhs: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """The dual recursion, written with the algebra's own min/max (not as -until(-.),
        which would turn the smooth under-approximation into an over-approximation):
        R_0 = max(lhs, rhs), R_j(k) = max(lhs(k), min(rhs(k), R_{j-1}(k+1))), and with
        a > 0: max(F[0, a-1] lhs, R'(k + a))."""
        sem = self.semantics
        lo, hi = _steps(interval)
        out = _window_recursion(lhs, rhs, hi - lo, sem.maximum, sem.minimum)
        return _after_delay(out, lhs, lo, sem.maximum, sem.window_max)

    def predicate(self, p: ir.Predicate) -> np.ndarray:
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
            if normals.ndim == 2:  # one pose: skip zero coefficients (boxes touch one axis)
                distance = np.full((1, 1), offsets[f])
                for axis in range(normals.shape[-1]):
                    if normals[f, axis] != 0.0:
                        distance = distance - normals[f, axis] * position[axis]
            else:  # a batch of K poses
                distance = offsets[:, f, None] - sum(
                    normals[:, f, axis, None] * position[axis] for axis in range(3)
                )
            out = distance if out is None else np.minimum(out, distance)
        return np.broadcast_to(out, (self.batch, self.length))

    def _min_components(self, margin: np.ndarray) -> np.ndarray:
        out = np.minimum.reduce(margin, axis=0) if margin.shape[0] > 1 else margin[0]
        return np.broadcast_to(out, (self.batch, self.length))

    def expr(self, e: ir.Expr) -> np.ndarray:
        """Values of shape (width, K, L) (or broadcastable to it)."""
        if isinstance(e, ir.Const):
            return np.full((1, 1, 1), e.value)
        if isinstance(e, ir.SignalRef):
            if e.name not in self.signals:
                raise MonitorError(f"the formula needs signal '{e.name}', which is not given")
            value = self.signals[e.name]
            if e.component is None:
                return value
            if e.component >= value.shape[0]:
                raise MonitorError(
                    f"signal '{e.name}' has {value.shape[0]} components; the formula uses "
                    f"component {e.component + 1}"
                )
            return value[e.component : e.component + 1]
        if isinstance(e, ir.Negate):
            return -self.expr(e.arg)
        if isinstance(e, ir.Binary):
            lhs, rhs = self.expr(e.lhs), self.expr(e.rhs)
            with np.errstate(divide="ignore", invalid="ignore"):
                return BINARY_OPERATIONS[e.op](lhs, rhs)
        if isinstance(e, ir.Call):
            arg = self.expr(e.args[0])
            if e.function == "abs":
                return np.abs(arg)
            if e.function == "wrap":
                return np.mod(arg + np.pi, 2 * np.pi) - np.pi
            if e.function == "sqrt":
                return np.sqrt(np.maximum(arg, 0.0))
            if e.function == "norm":
                return np.sqrt(np.sum(arg * arg, axis=0, keepdims=True))
            if e.function == "sin":
                return np.sin(arg)
            if e.function == "cos":
                return np.cos(arg)
        raise MonitorError(f"cannot evaluate {e!r}")


def _window_recursion(lhs, rhs, width: int, outer, inner) -> np.ndarray:
    """W_0 = outer(lhs, rhs), W_j(k) = outer(lhs(k), inner(rhs(k), W_{j-1}(k+1))): until
    with (outer, inner) = (min, max), release with (max, min), in any algebra."""
    out = outer([lhs, rhs])
    for _ in range(width):
        out = outer([lhs, inner([rhs, _shift(out, 1)])])
    return out


def _after_delay(out, lhs, lo: int, outer, window) -> np.ndarray:
    """An interval starting at lo > 0: the first lo steps constrain only lhs."""
    if lo == 0:
        return out
    return outer([window(lhs, 0, lo - 1), _shift(out, lo)])


def _exact_until(lhs: np.ndarray, rhs: np.ndarray, width: int) -> np.ndarray:
    """Exact ``lhs until[0, width] rhs`` in O(log width) passes.

    U_d(k) = max over k' in [k, k+d] of min(rhs(k'), min over [k, k'] of lhs). Two
    windows join exactly: U_{c+d}(k) = max(U_c(k), min(G[0, c-1] lhs (k), U_d(k + c))),
    so from U_0, U_1, U_3, U_7, ... (U_{2d+1} joins U_d with itself) U_width is built by
    the binary digits of width + 1 (joining widths c and d gives c + d + 1).
    """
    exact = EXACT
    power, power_width = np.minimum(lhs, rhs), 0  # U_0
    result, result_width = None, 0
    remaining = width + 1
    while True:
        if remaining & 1:
            if result is None:
                result, result_width = power, power_width
            else:
                prefix = exact.window_min(lhs, 0, result_width)
                joined = np.minimum(prefix, _shift(power, result_width + 1))
                result = np.maximum(result, joined)
                result_width += power_width + 1
        remaining >>= 1
        if not remaining:
            break
        prefix = exact.window_min(lhs, 0, power_width)
        power = np.maximum(power, np.minimum(prefix, _shift(power, power_width + 1)))
        power_width = 2 * power_width + 1
    return result


def _axis_aligned_box(region: ir.Region, frames) -> tuple[np.ndarray, np.ndarray] | None:
    """Centre and half-widths [m] in the world of a box whose frame (if any) has one
    unrotated pose; None otherwise."""
    if not isinstance(region.shape, ir.Box):
        return None
    lo, hi = np.array(region.shape.lo), np.array(region.shape.hi)
    if region.frame is not None:
        pose = frames.get(region.frame)
        if pose is None or np.ndim(pose.rotation) != 2 or not np.array_equal(
            pose.rotation, np.eye(3)
        ):
            return None
        lo, hi = lo + pose.position, hi + pose.position
    return (lo + hi) / 2, (hi - lo) / 2


def _steps(interval: ir.Interval) -> tuple[int, int]:
    if not isinstance(interval, ir.StepInterval):
        raise MonitorError("the formula's intervals are in seconds: normalise it first")
    return interval.lo, interval.hi
