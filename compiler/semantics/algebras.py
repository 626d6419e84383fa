"""The algebras a robustness walk runs in: exact min/max, the paper's smooth min/max, and
interval bounds. A trace has shape (K, L): K traces (or bounds) of L samples; windows that
reach past the last sample see it held."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

Combine = Callable[[Sequence[np.ndarray]], np.ndarray]

IN_CACHE = 1 << 16  # trace elements (512 KiB) that stay in a core's cache


class Semantics(Protocol):
    """The algebra a robustness walk uses: negation, n-ary min/max, forward windows, and
    optionally a fast form of until and release (None when it has none)."""

    def negate(self, trace: np.ndarray) -> np.ndarray: ...
    def minimum(self, traces: Sequence[np.ndarray]) -> np.ndarray: ...
    def maximum(self, traces: Sequence[np.ndarray]) -> np.ndarray: ...
    def window_min(self, trace: np.ndarray, lo: int, hi: int) -> np.ndarray: ...
    def window_max(self, trace: np.ndarray, lo: int, hi: int) -> np.ndarray: ...
    def fast_until(self, lhs: np.ndarray, rhs: np.ndarray, width: int
                   ) -> np.ndarray | None: ...
    def fast_release(self, lhs: np.ndarray, rhs: np.ndarray, width: int
                     ) -> np.ndarray | None: ...


def shift(trace: np.ndarray, lo: int) -> np.ndarray:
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

    def negate(self, trace: np.ndarray) -> np.ndarray:
        return -trace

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
        return shift(trace, lo)

    def window_max(self, trace: np.ndarray, lo: int, hi: int) -> np.ndarray:
        from scipy.ndimage import maximum_filter1d

        width = hi - lo + 1
        if width > 1:
            trace = maximum_filter1d(trace, width, axis=1, mode="nearest", origin=-(width // 2))
        return shift(trace, lo)

    def fast_until(self, lhs: np.ndarray, rhs: np.ndarray, width: int) -> np.ndarray:
        # both forms are exact: the in-place recursion's `width` passes are cheaper while
        # lhs varies over a batch of traces that stays in cache, the doubling form's
        # log(width) passes (windows of lhs) otherwise, and for one trace fewer calls
        if lhs.shape[0] == 1 or lhs.shape[0] < rhs.shape[0] or lhs.size > IN_CACHE:
            return doubling_until(self, lhs, rhs, width)
        return recursive_until(lhs, rhs, width)

    def fast_release(self, lhs: np.ndarray, rhs: np.ndarray, width: int) -> np.ndarray:
        # exact min/max commute with negation, so release is the dual until exactly
        return self.negate(self.fast_until(self.negate(lhs), self.negate(rhs), width))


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
        return self._soft_min(np.stack(np.broadcast_arrays(*traces), axis=-1))

    def maximum(self, traces: Sequence[np.ndarray]) -> np.ndarray:
        return self._soft_max(np.stack(np.broadcast_arrays(*traces), axis=-1))

    def window_min(self, trace: np.ndarray, lo: int, hi: int) -> np.ndarray:
        return self._soft_min(self._windows(trace, lo, hi))

    def window_max(self, trace: np.ndarray, lo: int, hi: int) -> np.ndarray:
        return self._soft_max(self._windows(trace, lo, hi))

    def fast_until(self, lhs: np.ndarray, rhs: np.ndarray, width: int) -> None:
        return None

    def fast_release(self, lhs: np.ndarray, rhs: np.ndarray, width: int) -> None:
        return None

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
BOUNDS = BoundSemantics()


def window_recursion(lhs: np.ndarray, rhs: np.ndarray, width: int, outer: Combine,
                     inner: Combine) -> np.ndarray:
    """W_0 = outer(lhs, rhs), W_j(k) = outer(lhs(k), inner(rhs(k), W_{j-1}(k+1))): until
    with (outer, inner) = (min, max), release with (max, min), in any algebra."""
    out = outer([lhs, rhs])
    for _ in range(width):
        out = outer([lhs, inner([rhs, shift(out, 1)])])
    return out


def after_delay(out: np.ndarray, lhs: np.ndarray, lo: int, outer: Combine,
                window: Callable[[np.ndarray, int, int], np.ndarray]) -> np.ndarray:
    """An interval starting at lo > 0: the first lo steps constrain only lhs."""
    if lo == 0:
        return out
    return outer([window(lhs, 0, lo - 1), shift(out, lo)])


def recursive_until(lhs: np.ndarray, rhs: np.ndarray, width: int) -> np.ndarray:
    """Exact ``lhs until[0, width] rhs`` by the recursion of `window_recursion` in two
    preallocated buffers: U_j(k) = min(lhs(k), max(rhs(k), U_{j-1}(k+1)))."""
    shape = np.broadcast_shapes(lhs.shape, rhs.shape)
    out = np.empty(shape)
    np.minimum(lhs, rhs, out=out)
    buffer = np.empty(shape)
    for _ in range(width):
        buffer[:, :-1] = out[:, 1:]
        buffer[:, -1] = out[:, -1]
        np.maximum(buffer, rhs, out=buffer)
        np.minimum(buffer, lhs, out=buffer)
        out, buffer = buffer, out
    return out


def doubling_until(exact: ExactSemantics, lhs: np.ndarray, rhs: np.ndarray, width: int
                   ) -> np.ndarray:
    """Exact ``lhs until[0, width] rhs`` in O(log width) passes.

    U_d(k) = max over k' in [k, k+d] of min(rhs(k'), min over [k, k'] of lhs). Two
    windows join exactly: U_{c+d}(k) = max(U_c(k), min(G[0, c-1] lhs (k), U_d(k + c))),
    so from U_0, U_1, U_3, U_7, ... (U_{2d+1} joins U_d with itself) U_width is built by
    the binary digits of width + 1 (joining widths c and d gives c + d + 1).
    """
    power, power_width = np.minimum(lhs, rhs), 0  # U_0
    result, result_width = None, 0
    remaining = width + 1
    while True:
        if remaining & 1:
            if result is None:
                result, result_width = power, power_width
            else:
                prefix = exact.window_min(lhs, 0, result_width)
                joined = np.minimum(prefix, shift(power, result_width + 1))
                result = np.maximum(result, joined)
                result_width += power_width + 1
        remaining >>= 1
        if not remaining:
            break
        prefix = exact.window_min(lhs, 0, power_width)
        power = np.maximum(power, np.minimum(prefix, shift(power, power_width + 1)))
        power_width = 2 * power_width + 1
    return result
