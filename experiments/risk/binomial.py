"""Exact (Clopper-Pearson) confidence statements on the violation and success
probabilities of K robustness samples (violation: robustness <= 0)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats

from stlmission.experiments.risk.measures import as_samples, check_open_unit

__all__ = ["certify_success", "clopper_pearson_lower", "violation_probability"]


def clopper_pearson_lower(successes: int, n: int, alpha: float) -> float:
    """One-sided Clopper-Pearson lower bound at confidence ``1 - alpha``."""
    if successes == 0:
        return 0.0
    return float(stats.beta.ppf(alpha, successes, n - successes + 1))


def _clopper_pearson_upper(successes: int, n: int, alpha: float) -> float:
    """One-sided Clopper-Pearson upper bound at confidence ``1 - alpha``."""
    if successes == n:
        return 1.0
    return float(stats.beta.ppf(1.0 - alpha, successes + 1, n - successes))


def violation_probability(robustness: ArrayLike, delta: float) -> tuple[float, float, float]:
    """Fraction of violating samples (``robustness <= 0``) with its exact interval.

    Returns ``(estimate, lower, upper)`` where ``[lower, upper]`` is the two-sided
    Clopper-Pearson interval at confidence ``1 - delta`` (``delta / 2`` in each tail), the
    same as ``scipy.stats.binomtest(x, K).proportion_ci(1 - delta, method="exact")``.

    Args:
        robustness: 1-D array of K robustness samples.
        delta: failure probability in (0, 1).
    """
    rho = as_samples(robustness, "robustness samples")
    delta = check_open_unit(delta, "delta")
    n = rho.size
    x = int(np.count_nonzero(rho <= 0.0))
    lower = clopper_pearson_lower(x, n, delta / 2.0)
    upper = _clopper_pearson_upper(x, n, delta / 2.0)
    return x / n, lower, upper


def certify_success(robustness: ArrayLike, target: float, delta: float) -> bool:
    """Whether the success probability ``P(robustness > 0)`` is certified ``>= target``.

    True when the **one-sided** Clopper-Pearson lower bound of the success probability at
    confidence ``1 - delta`` (all of ``delta`` in the lower tail) is at least ``target``.
    A sample with robustness exactly 0 counts as a violation.

    Args:
        robustness: 1-D array of K robustness samples.
        target: required success probability in [0, 1].
        delta: failure probability in (0, 1).
    """
    rho = as_samples(robustness, "robustness samples")
    delta = check_open_unit(delta, "delta")
    try:
        target = float(target)
    except (TypeError, ValueError) as exc:
        raise ValueError("target must be a probability between 0 and 1.") from exc
    if not 0.0 <= target <= 1.0:
        raise ValueError(f"target must be a probability between 0 and 1, got {target!r}.")
    n = rho.size
    successes = int(np.count_nonzero(rho > 0.0))
    return clopper_pearson_lower(successes, n, delta) >= target
