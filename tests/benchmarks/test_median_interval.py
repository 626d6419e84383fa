"""The bootstrap interval of a median that bench_arm reports beside its ratios."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.median_interval import median_interval, verdict


def test_the_interval_holds_the_sample_median_within_the_sample_range() -> None:
    values = [2.78, 3.46, 3.17, 2.98, 3.22, 3.21, 2.90]

    lo, hi = median_interval(values)

    assert min(values) <= lo <= np.median(values) <= hi <= max(values)
    assert lo < hi


def test_the_interval_covers_the_true_median_and_narrows_with_more_repeats() -> None:
    rng = np.random.default_rng(1)
    few, many = (median_interval(3.0 + 0.2 * rng.standard_normal(n)) for n in (9, 400))

    assert few[0] < 3.0 < few[1] and many[0] < 3.0 < many[1]
    assert many[1] - many[0] < (few[1] - few[0]) / 3


def test_the_same_values_give_the_same_interval() -> None:
    values = [2.5, 3.1, 2.9, 3.3, 2.7]

    assert median_interval(values) == median_interval(list(values))


def test_too_few_values_give_no_interval_and_equal_values_a_point() -> None:
    assert median_interval([3.0, 2.0]) is None
    assert median_interval([2.5, 2.5, 2.5]) == (2.5, 2.5)


@pytest.mark.parametrize(("interval", "expected"), [
    ((2.6, 2.95), "met"), ((2.6, 3.0), "met"), ((3.01, 3.4), "missed"),
    ((2.9, 3.2), "within the noise"), (None, "within the noise")])
def test_a_verdict_needs_the_whole_interval_on_one_side(interval, expected) -> None:
    assert verdict(interval, 3.0) == expected
