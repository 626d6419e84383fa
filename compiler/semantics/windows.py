"""Exact windows over (K, L) traces in O(K L) or O(K L log w) work: min/max over a forward
window, bounded until and release. Every window reaching past the last sample sees it held.

Until over [0, b] is a fold of the associative pair (A, B) = (until value, min of lhs) over
the b + 1 samples of the window: (A1, B1) then (A2, B2) gives (max(A1, min(B1, A2)),
min(B1, B2)). With blocks of b + 1 samples (van Herk / Gil-Werman), the window of k is a
suffix of k's block followed by a prefix of the next one, and both are one scan per block:
O(K L) in all, whatever b. The scans run time-major, one contiguous (blocks, K) slice per
step, so each NumPy call vectorises over the batch.
"""

from __future__ import annotations

import numpy as np

Meet = np.ufunc

IN_CACHE = 1 << 16  # trace elements (512 KiB) that stay in a core's cache
NARROW = 4  # up to this width the recursion's few whole-array passes beat the block scans
ACROSS = 384  # from this batch on, a scan across the batch beats accumulating along each row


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


def window_min(trace: np.ndarray, lo: int, hi: int, samples: int | None = None
               ) -> np.ndarray:
    """out[:, k] = min of trace[:, k + lo .. k + hi] (last sample held), for k below
    ``samples`` (at least; all k when None)."""
    return _in_row_chunks(_needed(trace, hi, samples), lo, hi, np.minimum, samples)


def window_max(trace: np.ndarray, lo: int, hi: int, samples: int | None = None
               ) -> np.ndarray:
    """out[:, k] = max of trace[:, k + lo .. k + hi] (last sample held), for k below
    ``samples`` (at least; all k when None)."""
    return _in_row_chunks(_needed(trace, hi, samples), lo, hi, np.maximum, samples)


def _needed(trace: np.ndarray, hi: int, samples: int | None) -> np.ndarray:
    """The samples the windows of the first ``samples`` values read (a view)."""
    if samples is None or samples + hi >= trace.shape[1]:
        return trace
    return trace[:, : samples + hi]


def _in_row_chunks(trace: np.ndarray, lo: int, hi: int, meet: Meet, samples: int | None
                   ) -> np.ndarray:
    """`_window` on chunks of rows that stay in cache through its passes (on a whole
    large batch each pass would go to memory)."""
    rows = max(1, IN_CACHE // trace.shape[1])
    if trace.shape[0] <= rows:
        return _window(trace, lo, hi, meet, samples)
    parts = [_window(trace[start : start + rows], lo, hi, meet, samples)
             for start in range(0, trace.shape[0], rows)]
    return np.concatenate(parts, axis=0)


def until_window(lhs: np.ndarray, rhs: np.ndarray, width: int, samples: int | None = None
                 ) -> np.ndarray:
    """Exact ``lhs until[0, width] rhs``: max over k' in [k, k + width] of
    min(rhs(k'), min over [k, k'] of lhs); lhs and rhs (K, L) or (1, L); the first
    ``samples`` values at least (all when None)."""
    return _bounded(lhs, rhs, width, np.minimum, np.maximum, samples)


def release_window(lhs: np.ndarray, rhs: np.ndarray, width: int,
                   samples: int | None = None) -> np.ndarray:
    """Exact ``lhs release[0, width] rhs``: min over k' in [k, k + width] of
    max(rhs(k'), max over [k, k'] of lhs), the dual of `until_window`."""
    return _bounded(lhs, rhs, width, np.maximum, np.minimum, samples)


def _window(trace: np.ndarray, lo: int, hi: int, meet: Meet, samples: int | None
            ) -> np.ndarray:
    """The meet over [k + lo, k + hi] by doubling: spans 1, 2, 4, ... clipped at the last
    sample (a span reaching past it is the meet up to it: the hold), then two overlapping
    spans cover the width (min and max are idempotent). The spans of s samples are formed
    only where the first ``samples`` values read them: at the first samples + lo +
    width - s starts."""
    length = trace.shape[1]
    need = length if samples is None else min(length, samples + lo)
    width = hi - lo + 1
    spans, span = trace, 1
    while 2 * span <= width and span < length:
        spans = _join_later(spans, span, meet, min(length, need + width - 2 * span))
        span *= 2
    if span < length and width > span:
        spans = _join_later(spans, width - span, meet, need)
    if lo:
        return shift(spans, lo)
    return np.array(spans) if spans is trace else spans


def _join_later(trace: np.ndarray, offset: int, meet: Meet, size: int) -> np.ndarray:
    """out[:, k] = meet(trace[:, k], trace[:, min(k + offset, L - 1)]) for k < size <= L
    (past L - offset, trace[:, k] already reaches the end)."""
    out = np.empty((trace.shape[0], size), dtype=trace.dtype)
    count = max(0, min(size, trace.shape[1] - offset))
    meet(trace[:, :count], trace[:, offset : offset + count], out=out[:, :count])
    out[:, count:] = trace[:, count:size]
    return out


def _bounded(lhs: np.ndarray, rhs: np.ndarray, width: int, meet: Meet, join: Meet,
             samples: int | None) -> np.ndarray:
    """Until with (meet, join) = (min, max), release with (max, min), over [0, width]."""
    if samples == 1:
        return _first_value(lhs, rhs, width, meet, join)
    if width <= NARROW:
        return _recursion(lhs, rhs, width, meet, join)
    length = max(lhs.shape[1], rhs.shape[1])
    if samples is not None:
        # the blocks of the first values; the block after them reads the real samples
        length = min(length, samples)
    batch = max(lhs.shape[0], rhs.shape[0])
    size = width + 1
    blocks = -(-length // size)
    # one more block: the windows of the last block reach into it (held samples)
    left = _time_major(lhs, (blocks + 1) * size).reshape(blocks + 1, size, lhs.shape[0])
    right = _time_major(rhs, (blocks + 1) * size).reshape(blocks + 1, size, rhs.shape[0])
    scratch = np.empty((blocks, batch))

    # prefix[:, j]: the until from the start s of blocks 1.. to s + j (a forward scan)
    prefix = np.empty((blocks, size - 1, batch))
    running = left[1:, 0].copy()  # meet of lhs over [s, s + j]
    meet(running, right[1:, 0], out=prefix[:, 0])
    for j in range(1, size - 1):
        meet(running, left[1:, j], out=running)
        meet(running, right[1:, j], out=scratch)
        join(scratch, prefix[:, j - 1], out=prefix[:, j])

    # backward over blocks 0..: the until from k to its block's end (suffix), the meet of
    # lhs over the same samples, and their join with the next block's prefix
    out = np.empty((blocks, size, batch))
    suffix = meet(left[:blocks, -1], right[:blocks, -1])
    if suffix.shape != scratch.shape:
        suffix = np.broadcast_to(suffix, scratch.shape).copy()
    running = left[:blocks, -1].copy()
    for j in range(size - 1, 0, -1):
        # k = block start + j: window [k, k + width] ends at the next block's j - 1
        meet(running, prefix[:, j - 1], out=scratch)
        join(suffix, scratch, out=out[:, j])
        join(right[:blocks, j - 1], suffix, out=suffix)
        meet(left[:blocks, j - 1], suffix, out=suffix)
        meet(running, left[:blocks, j - 1], out=running)
    out[:, 0] = suffix  # the block's own samples are the whole window
    return np.ascontiguousarray(out.reshape(blocks * size, batch)[:length].T)


def _first_value(lhs: np.ndarray, rhs: np.ndarray, width: int, meet: Meet, join: Meet
                 ) -> np.ndarray:
    """The value at k = 0 alone, (K, 1): the join over k' <= width of meet(rhs(k'), the
    running meet of lhs up to k'), one scan along the window."""
    lhs, rhs = _first_samples(lhs, width + 1), _first_samples(rhs, width + 1)
    batch = max(lhs.shape[0], rhs.shape[0])
    if batch < ACROSS:
        running = meet(meet.accumulate(lhs, axis=1), rhs)
        return join.reduce(running, axis=1, keepdims=True)
    # a large batch: each step of the scan one pass across it (NumPy's accumulate along a
    # row is a sequential loop per row)
    running = np.array(np.broadcast_to(lhs[:, 0], (batch,)))
    best, scratch = meet(running, rhs[:, 0]), np.empty(batch)
    for k in range(1, width + 1):
        meet(running, lhs[:, k], out=running)
        meet(running, rhs[:, k], out=scratch)
        join(best, scratch, out=best)
    return best[:, None]


def _first_samples(trace: np.ndarray, count: int) -> np.ndarray:
    """The first ``count`` samples, the last one held past the end."""
    if trace.shape[1] >= count:
        return trace[:, :count]
    return np.concatenate([trace, np.repeat(trace[:, -1:], count - trace.shape[1], axis=1)],
                          axis=1)


def _recursion(lhs: np.ndarray, rhs: np.ndarray, width: int, meet: Meet, join: Meet
               ) -> np.ndarray:
    """W_0 = meet(lhs, rhs), W_j(k) = meet(lhs(k), join(rhs(k), W_{j-1}(k + 1)))."""
    out = meet(lhs, rhs)
    if width == 0:
        return out
    if out.shape[0] < max(lhs.shape[0], rhs.shape[0]):
        out = np.broadcast_to(out, np.broadcast_shapes(lhs.shape, rhs.shape)).copy()
    buffer = np.empty_like(out)
    for _ in range(width):
        buffer[:, :-1] = out[:, 1:]
        buffer[:, -1] = out[:, -1]
        join(buffer, rhs, out=buffer)
        meet(buffer, lhs, out=buffer)
        out, buffer = buffer, out
    return out


def _time_major(trace: np.ndarray, length: int) -> np.ndarray:
    """(K, L) -> (length, K), contiguous, the last sample held past L."""
    out = np.empty((length, trace.shape[0]), dtype=trace.dtype)
    count = min(length, trace.shape[1])
    out[:count] = trace[:, :count].T
    out[count:] = trace[:, count - 1]
    return out
