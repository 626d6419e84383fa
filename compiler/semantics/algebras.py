"""The algebras a robustness walk runs in: exact min/max, the paper's smooth min/max, and
interval bounds. A trace has shape (K, L): K traces (or bounds) of L samples; windows that
reach past the last sample see it held."""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from stlmission.compiler.semantics import windows
from stlmission.compiler.semantics.windows import shift

Combine = Callable[[Sequence[np.ndarray]], np.ndarray]

IN_ORDER = 7  # NumPy sums a contiguous axis of up to this many values left to right


class Semantics(Protocol):
    """The algebra a robustness walk uses: negation, n-ary min/max, forward windows, and
    optionally a fast form of until and release (None when it has none).

    Windows, until and release return at least the first ``samples`` values (all when
    None): the walk asks each operator only for the samples its parent needs."""

    def negate(self, trace: np.ndarray) -> np.ndarray: ...
    def minimum(self, traces: Sequence[np.ndarray]) -> np.ndarray: ...
    def maximum(self, traces: Sequence[np.ndarray]) -> np.ndarray: ...
    def window_min(self, trace: np.ndarray, lo: int, hi: int, samples: int | None = None
                   ) -> np.ndarray: ...
    def window_max(self, trace: np.ndarray, lo: int, hi: int, samples: int | None = None
                   ) -> np.ndarray: ...
    def fast_until(self, lhs: np.ndarray, rhs: np.ndarray, width: int,
                   samples: int | None = None) -> np.ndarray | None: ...
    def fast_release(self, lhs: np.ndarray, rhs: np.ndarray, width: int,
                     samples: int | None = None) -> np.ndarray | None: ...


class ExactSemantics:
    """Exact robustness: min and max; windows, until and release in O(K L) or
    O(K L log w) (`windows`)."""

    def negate(self, trace: np.ndarray) -> np.ndarray:
        return -trace

    def minimum(self, traces: Sequence[np.ndarray]) -> np.ndarray:
        return _fold(np.minimum, traces)

    def maximum(self, traces: Sequence[np.ndarray]) -> np.ndarray:
        return _fold(np.maximum, traces)

    def window_min(self, trace: np.ndarray, lo: int, hi: int, samples: int | None = None
                   ) -> np.ndarray:
        return windows.window_min(trace, lo, hi, samples)

    def window_max(self, trace: np.ndarray, lo: int, hi: int, samples: int | None = None
                   ) -> np.ndarray:
        return windows.window_max(trace, lo, hi, samples)

    def fast_until(self, lhs: np.ndarray, rhs: np.ndarray, width: int,
                   samples: int | None = None) -> np.ndarray:
        return windows.until_window(lhs, rhs, width, samples)

    def fast_release(self, lhs: np.ndarray, rhs: np.ndarray, width: int,
                     samples: int | None = None) -> np.ndarray:
        return windows.release_window(lhs, rhs, width, samples)


def _fold(meet: np.ufunc, traces: Sequence[np.ndarray]) -> np.ndarray:
    """meet(...meet(meet(t0, t1), t2)..., tn), left to right, into one new array (a trace
    of a larger batch than the ones before it gets a new one)."""
    out = traces[0]
    for i, trace in enumerate(traces[1:]):
        if i > 0 and trace.shape[0] <= out.shape[0] and trace.shape[1:] == out.shape[1:]:
            meet(out, trace, out=out)
        else:
            out = meet(out, trace)
    return out


class BoundSemantics(ExactSemantics):
    """Interval robustness: batch row 0 holds lower bounds, row 1 upper bounds (a single
    row is a known value). Min, max and windows are monotone, so they act on each row;
    negation swaps the bounds."""

    def negate(self, trace: np.ndarray) -> np.ndarray:
        return -trace[::-1]


@dataclass(frozen=True, slots=True)
class SmoothSemantics:
    """The paper's smooth robustness with parameter ``smoothing`` (lambda > 0): smooth
    min = -(1/l) log sum exp(-l r), smooth max = Boltzmann mean sum r e^{l r} / sum e^{l r};
    on a formula in negation normal form it stays below the exact robustness."""

    smoothing: float

    def negate(self, trace: np.ndarray) -> np.ndarray:
        return -trace

    def minimum(self, traces: Sequence[np.ndarray]) -> np.ndarray:
        if len(traces) == 2:
            return self._soft_min_pair(*traces)
        if 2 < len(traces) <= IN_ORDER:
            return self._soft_min_unstacked(traces)
        return self._soft_min(np.stack(np.broadcast_arrays(*traces), axis=-1))

    def maximum(self, traces: Sequence[np.ndarray]) -> np.ndarray:
        if len(traces) == 2:
            return self._soft_max_pair(*traces)
        if 2 < len(traces) <= IN_ORDER:
            return self._soft_max_unstacked(traces)
        return self._soft_max(np.stack(np.broadcast_arrays(*traces), axis=-1))

    def window_min(self, trace: np.ndarray, lo: int, hi: int, samples: int | None = None
                   ) -> np.ndarray:
        values = self._windows(trace, lo, hi, samples)
        if _reduce_directly(values):
            return self._soft_min(values)
        low = windows.window_min(trace, lo, hi, samples)[:, : values.shape[1]]
        return self._soft_min_about(values, low[..., None])

    def window_max(self, trace: np.ndarray, lo: int, hi: int, samples: int | None = None
                   ) -> np.ndarray:
        values = self._windows(trace, lo, hi, samples)
        if _reduce_directly(values):
            return self._soft_max(values)
        high = windows.window_max(trace, lo, hi, samples)[:, : values.shape[1]]
        return self._soft_max_about(values, high[..., None], bool(np.isfinite(trace).all()))

    def fast_until(self, lhs: np.ndarray, rhs: np.ndarray, width: int,
                   samples: int | None = None) -> None:
        return None

    def fast_release(self, lhs: np.ndarray, rhs: np.ndarray, width: int,
                     samples: int | None = None) -> None:
        return None

    @staticmethod
    def _windows(trace: np.ndarray, lo: int, hi: int, samples: int | None) -> np.ndarray:
        """(K, count, hi - lo + 1): the window of each of the first ``samples`` values
        (a view; the trace is copied only when a window reaches past its last sample)."""
        length = trace.shape[1]
        count = length if samples is None else min(samples, length)
        pad = count + hi - length
        if pad > 0:
            trace = np.concatenate([trace, np.repeat(trace[:, -1:], pad, axis=1)], axis=1)
        return sliding_window_view(trace, hi - lo + 1, axis=1)[:, lo : lo + count]

    def _soft_min(self, values: np.ndarray) -> np.ndarray:
        return self._soft_min_about(values, values.min(axis=-1, keepdims=True))

    def _soft_min_about(self, values: np.ndarray, low: np.ndarray) -> np.ndarray:
        """Smooth min over the last axis, ``low`` its true min (keepdims)."""
        l = self.smoothing
        # log-sum-exp, shifted by the true min for numerical safety
        safe = np.where(np.isfinite(low), low, 0.0)
        terms = np.subtract(values, safe)
        terms *= -l
        total = np.exp(terms, out=terms).sum(axis=-1)
        np.log(total, out=total)
        total /= l
        return np.subtract(safe[..., 0], total, out=total)

    # Two operands (every level of the until/release recursion) without stacking them: the
    # same operations in the same order as `_soft_min`/`_soft_max` (equal bit for bit),
    # without their reductions over an axis of length 2, which dominate those. Where both
    # are finite the shift is one operand, whose term is exp(0) = 1 exactly: one
    # exponential instead of two (the sum of the gaps is finite only then).
    def _soft_min_pair(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        l = self.smoothing
        low, high = np.minimum(a, b), np.maximum(a, b)
        gap = np.subtract(high, low, out=high)
        if not np.isfinite(gap.sum()):
            return self._soft_min_pair_held(a, b, low)
        gap *= -l
        np.exp(gap, out=gap)
        gap += 1.0
        np.log(gap, out=gap)
        gap /= l
        return np.subtract(low, gap, out=low)

    def _soft_min_pair_held(self, a: np.ndarray, b: np.ndarray, low: np.ndarray
                            ) -> np.ndarray:
        l = self.smoothing
        safe = np.where(np.isfinite(low), low, 0.0)
        total = np.exp(-l * (a - safe)) + np.exp(-l * (b - safe))
        return safe - np.log(total) / l

    def _soft_max_pair(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        l = self.smoothing
        low, high = np.minimum(a, b), np.maximum(a, b)
        weight = np.subtract(low, high)
        if not np.isfinite(weight.sum()):
            return self._soft_max_pair_held(a, b, high)
        weight *= l
        np.exp(weight, out=weight)
        low *= weight
        low += high
        weight += 1.0
        return np.divide(low, weight, out=low)

    def _soft_max_pair_held(self, a: np.ndarray, b: np.ndarray, high: np.ndarray
                            ) -> np.ndarray:
        l = self.smoothing
        safe = np.where(np.isfinite(high), high, 0.0)
        weight_a, weight_b = np.exp(l * (a - safe)), np.exp(l * (b - safe))
        finite_a = np.where(np.isfinite(a), a, 0.0)
        finite_b = np.where(np.isfinite(b), b, 0.0)
        with np.errstate(invalid="ignore"):
            mean = (finite_a * weight_a + finite_b * weight_b) / (weight_a + weight_b)
        return _unbounded_above(mean, high)

    # A few operands (an n-ary and/or) without stacking them: the stacked form's operations,
    # its sums over the operands added in their order as NumPy adds an axis of up to
    # `IN_ORDER` values, so bit for bit the same; a reduction over so short an axis
    # costs more than the passes it saves.
    def _soft_min_unstacked(self, traces: Sequence[np.ndarray]) -> np.ndarray:
        l = self.smoothing
        low = functools.reduce(np.minimum, traces)
        safe = np.where(np.isfinite(low), low, 0.0)
        total = None
        for trace in traces:
            term = np.subtract(trace, safe)
            term *= -l
            np.exp(term, out=term)
            total = term if total is None else np.add(total, term, out=total)
        np.log(total, out=total)
        total /= l
        return np.subtract(safe, total, out=total)

    def _soft_max_unstacked(self, traces: Sequence[np.ndarray]) -> np.ndarray:
        l = self.smoothing
        high = functools.reduce(np.maximum, traces)
        safe = np.where(np.isfinite(high), high, 0.0)
        weighted = weights = None
        for trace in traces:
            weight = np.subtract(trace, safe)
            weight *= l
            np.exp(weight, out=weight)
            term = np.where(np.isfinite(trace), trace, 0.0) * weight
            weighted = term if weighted is None else np.add(weighted, term, out=weighted)
            weights = weight if weights is None else np.add(weights, weight, out=weights)
        with np.errstate(invalid="ignore"):
            mean = np.divide(weighted, weights, out=weighted)
        return _unbounded_above(mean, high)

    def _soft_max(self, values: np.ndarray) -> np.ndarray:
        return self._soft_max_about(values, values.max(axis=-1, keepdims=True), False)

    def _soft_max_about(self, values: np.ndarray, high: np.ndarray, finite: bool
                        ) -> np.ndarray:
        """Boltzmann mean over the last axis, ``high`` its true max (keepdims);
        ``finite``: every value is known to be finite."""
        l = self.smoothing
        safe = np.where(np.isfinite(high), high, 0.0)
        weights = np.subtract(values, safe)
        weights *= l
        np.exp(weights, out=weights)
        values = values if finite else np.where(np.isfinite(values), values, 0.0)
        with np.errstate(invalid="ignore"):
            mean = (values * weights).sum(axis=-1) / weights.sum(axis=-1)
        return mean if finite else _unbounded_above(mean, high[..., 0])


def _unbounded_above(mean: np.ndarray, high: np.ndarray) -> np.ndarray:
    """The Boltzmann ``mean`` where the true max ``high`` is finite, +inf where it is +inf
    (the mean's limit; its weights there are inf, and inf * 0 would give nan)."""
    return np.where(high == np.inf, np.inf, mean)


EXACT = ExactSemantics()
BOUNDS = BoundSemantics()


def _reduce_directly(values: np.ndarray) -> bool:
    """Whether a reduction over the windows (K, n, w) is cheaper than the exact window's
    O(log w) passes over the n + w samples they cover (few windows, e.g. n = 1)."""
    count, width = values.shape[-2:]
    return count * width <= (count + width) * max(1, (width - 1).bit_length())


def window_recursion(lhs: np.ndarray, rhs: np.ndarray, width: int, outer: Combine,
                     inner: Combine, samples: int | None = None) -> np.ndarray:
    """W_0 = outer(lhs, rhs), W_j(k) = outer(lhs(k), inner(rhs(k), W_{j-1}(k+1))): until
    with (outer, inner) = (min, max), release with (max, min), in any algebra. W_j is
    computed only on the samples W_width's first ``samples`` values read: samples +
    width - j of them (all, held at the end, where the traces are shorter)."""
    length = max(lhs.shape[1], rhs.shape[1])
    count = length if samples is None else min(samples, length)

    def first(trace: np.ndarray, level: int) -> np.ndarray:
        return trace[:, : min(length, count + width - level)]

    out = outer([first(lhs, 0), first(rhs, 0)])
    for level in range(1, width + 1):
        size = min(length, count + width - level)
        later = out[:, 1 : size + 1] if out.shape[1] > size else shift(out, 1)
        out = outer([lhs[:, :size], inner([rhs[:, :size], later])])
    return out


def after_delay(out: np.ndarray, lhs: np.ndarray, lo: int, outer: Combine,
                window: Callable[..., np.ndarray], samples: int | None = None
                ) -> np.ndarray:
    """An interval starting at lo > 0: the first lo steps constrain only lhs (the first
    ``samples`` values, all when None; ``out`` holds at least ``samples + lo``)."""
    if lo == 0:
        return out
    return outer([window(lhs, 0, lo - 1, samples)[:, :samples], shift(out, lo)[:, :samples]])
