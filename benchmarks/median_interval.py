"""The confidence interval of the median of repeated measurements (SciPy's bootstrap): a
ratio near its target is reported with its spread on this noisy machine, and a verdict only
when the whole interval lies on one side."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import stats

MIN_VALUES = 3  # fewer repeats have no spread worth resampling


def median_interval(values: Sequence[float], confidence: float = 0.95,
                    resamples: int = 9999, seed: int = 0) -> tuple[float, float] | None:
    """The percentile-bootstrap ``confidence`` interval (lo, hi) of the median of
    ``values`` (fixed ``seed``: the same values give the same interval); None for fewer
    than `MIN_VALUES` values."""
    sample = np.asarray(values, dtype=float)
    if sample.size < MIN_VALUES:
        return None
    if np.ptp(sample) == 0.0:
        return float(sample[0]), float(sample[0])
    result = stats.bootstrap((sample,), np.median, confidence_level=confidence,
                             n_resamples=resamples, method="percentile",
                             random_state=np.random.default_rng(seed))
    interval = result.confidence_interval
    return float(interval.low), float(interval.high)


def verdict(interval: tuple[float, float] | None, target: float) -> str:
    """"met" when the whole interval is at or below ``target``, "missed" when it is above,
    else "within the noise" (also without an interval)."""
    if interval is None or interval[0] <= target < interval[1]:
        return "within the noise"
    return "met" if interval[1] <= target else "missed"
