"""Value at risk and conditional value at risk of loss samples Z = -robustness, with
their distribution-free confidence bounds (DKW band); pure NumPy, no missions. The
conventions (empirical CDF, VaR as lower quantile, Rockafellar-Uryasev CVaR, the bounds)
are in docs/risk.md, "Risk measures"."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "conditional_value_at_risk",
    "conditional_value_at_risk_bounds",
    "dkw_epsilon",
    "value_at_risk",
    "value_at_risk_bounds",
]

_SNAP_RTOL = 1e-12


def as_samples(values: ArrayLike, name: str) -> NDArray[np.float64]:
    """Return ``values`` as a finite, non-empty 1-D float array or raise ValueError."""
    try:
        array = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"The {name} must be an array of real numbers.") from exc
    if array.ndim != 1:
        raise ValueError(
            f"The {name} must be a one-dimensional array, got {array.ndim} dimensions."
        )
    if array.size == 0:
        raise ValueError(f"The {name} array is empty; at least one sample is needed.")
    if np.isnan(array).any():
        raise ValueError(f"The {name} contain NaN values.")
    if not np.isfinite(array).all():
        raise ValueError(f"The {name} contain infinite values.")
    return array


def check_open_unit(value: float, name: str) -> float:
    """Return ``value`` as float if it lies strictly between 0 and 1, else raise ValueError."""
    try:
        number = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number strictly between 0 and 1.") from exc
    if not 0.0 < number < 1.0:
        raise ValueError(f"{name} must be strictly between 0 and 1, got {value!r}.")
    return number


def check_support(
    support: tuple[float, float], losses: NDArray[np.float64]
) -> tuple[float, float]:
    """Validate a support ``(z_min, z_max)`` that must contain every sample."""
    try:
        z_min, z_max = (float(v) for v in support)
    except (TypeError, ValueError) as exc:
        raise ValueError("The support must be a pair of numbers (z_min, z_max).") from exc
    if not (math.isfinite(z_min) and math.isfinite(z_max)):
        raise ValueError("The support bounds must be finite numbers.")
    if z_min > z_max:
        raise ValueError(f"The support lower end {z_min} exceeds its upper end {z_max}.")
    if losses.min() < z_min or losses.max() > z_max:
        raise ValueError(
            f"Samples lie outside the declared support [{z_min}, {z_max}] "
            f"(sample range [{losses.min()}, {losses.max()}])."
        )
    return z_min, z_max


def _order_index(p: float, K: int, snap: bool = True) -> int:
    """Smallest 1-based k with k / K >= p, for p in (0, 1].

    With ``snap`` a product ``p * K`` within relative 1e-12 of an integer is taken as that
    integer (so ``0.7 * 10`` gives 7 and ``0.9 * 10`` gives 9 whatever the binary rounding).
    """
    x = p * K
    nearest = round(x)
    near_integer = abs(x - nearest) <= _SNAP_RTOL * max(1.0, abs(x))
    k = int(nearest) if snap and near_integer else math.ceil(x)
    return min(max(k, 1), K)


def _ru_objective(
    a: float, values: NDArray[np.float64], probs: NDArray[np.float64], beta: float
) -> float:
    """Rockafellar-Uryasev objective ``a + E[(Z - a)^+] / (1 - beta)`` of a discrete law."""
    excess = np.maximum(values - a, 0.0)
    return float(a + np.dot(probs, excess) / (1.0 - beta))


def _discrete_cvar(
    values: NDArray[np.float64], probs: NDArray[np.float64], beta: float
) -> float:
    """Exact CVaR of the discrete law with atoms ``values`` (ascending) and masses ``probs``.

    The RU objective is convex and piecewise linear with kinks at the atoms, so its minimum
    is attained at the atom where the CDF first reaches beta. Floating-point cumulative sums
    can misplace that atom by one, hence the neighbours are evaluated too and the least
    value taken (each evaluation is an upper bound of the minimum, the true one is exact).
    """
    keep = probs > 0.0
    values, probs = values[keep], probs[keep]
    cdf = np.cumsum(probs)
    m = int(np.searchsorted(cdf, beta, side="left"))
    m = min(m, values.size - 1)
    candidates = {max(m - 1, 0), m, min(m + 1, values.size - 1)}
    return min(_ru_objective(float(values[j]), values, probs, beta) for j in candidates)


def dkw_epsilon(K: int, delta: float) -> float:
    """Half-width of the two-sided Dvoretzky-Kiefer-Wolfowitz band, ``sqrt(ln(2/delta)/(2K))``.

    With probability at least ``1 - delta`` over K i.i.d. samples,
    ``sup_a |F_hat(a) - F(a)| <= eps`` (Massart's tight constant).

    Args:
        K: number of samples, a positive integer.
        delta: failure probability in (0, 1).
    """
    if isinstance(K, bool) or not isinstance(K, int | np.integer) or K < 1:
        raise ValueError(f"K must be a positive integer number of samples, got {K!r}.")
    delta = check_open_unit(delta, "delta")
    return math.sqrt(math.log(2.0 / delta) / (2.0 * int(K)))


def value_at_risk(losses: ArrayLike, beta: float) -> float:
    """Empirical ``VaR_beta(Z) = inf{a : F_hat(a) >= beta}`` of the loss samples.

    This is the order statistic ``z_(ceil(beta K))`` of the ascending samples. It
    satisfies ``F_hat(VaR) >= beta`` (at least a beta fraction of samples is ``<= VaR``).

    Args:
        losses: 1-D array of K loss samples ``Z = -robustness``.
        beta: risk level in (0, 1).
    """
    z = np.sort(as_samples(losses, "losses"))
    beta = check_open_unit(beta, "beta")
    return float(z[_order_index(beta, z.size) - 1])


def conditional_value_at_risk(losses: ArrayLike, beta: float) -> float:
    """Empirical Rockafellar-Uryasev ``CVaR_beta(Z) = min_a a + E[(Z - a)^+]/(1 - beta)``.

    Computed exactly by sorting: the minimiser is ``a = VaR_beta`` (order statistic
    ``k = ceil(beta K)``) and the value is
    ``z_(k) + sum_i (z_i - z_(k))^+ / ((1 - beta) K)``
    ``= [(k/K - beta) z_(k) + (1/K) sum_{i > k} z_(i)] / (1 - beta)``,
    i.e. the atom at VaR is split so that exactly ``1 - beta`` of mass is averaged.

    Args:
        losses: 1-D array of K loss samples ``Z = -robustness``.
        beta: risk level in (0, 1).
    """
    z = np.sort(as_samples(losses, "losses"))
    beta = check_open_unit(beta, "beta")
    K = z.size
    var = float(z[_order_index(beta, K) - 1])
    tail = float(np.sum(z[z > var] - var))
    return var + tail / ((1.0 - beta) * K)


def value_at_risk_bounds(losses: ArrayLike, beta: float, delta: float) -> tuple[float, float]:
    """Confidence bounds ``(lower, upper)`` of the true ``VaR_beta(Z)`` (paper eq.
    confidenceLevelBounds).

    ``lower = inf{a : F_hat(a) + eps >= beta}`` and ``upper = inf{a : F_hat(a) - eps >= beta}``
    with ``eps = dkw_epsilon(K, delta)``. With probability at least ``1 - delta``,
    ``lower <= VaR_beta(Z) <= upper``. ``lower`` is ``-inf`` when ``eps >= beta`` and ``upper``
    is ``+inf`` when ``beta + eps > 1`` (too few samples to bound that side).

    Args:
        losses: 1-D array of K loss samples ``Z = -robustness``.
        beta: risk level in (0, 1).
        delta: failure probability in (0, 1).
    """
    z = np.sort(as_samples(losses, "losses"))
    beta = check_open_unit(beta, "beta")
    delta = check_open_unit(delta, "delta")
    K = z.size
    eps = dkw_epsilon(K, delta)
    p_low = beta - eps
    lower = -math.inf if p_low <= 0.0 else float(z[_order_index(p_low, K) - 1])
    p_up = beta + eps
    # No snapping for the upper level: rounding it down could only make the bound optimistic.
    upper = math.inf if p_up > 1.0 else float(z[_order_index(p_up, K, snap=False) - 1])
    return lower, upper


def conditional_value_at_risk_bounds(
    losses: ArrayLike,
    beta: float,
    delta: float,
    support: tuple[float, float],
) -> tuple[float, float]:
    """Confidence bounds ``(lower, upper)`` of the true ``CVaR_beta(Z)`` for bounded Z.

    From the DKW band with ``eps = dkw_epsilon(K, delta)`` and the known support
    ``[z_min, z_max]`` of Z: every CDF F in the band satisfies ``G_up <= F <= G_low`` with
    ``G_up = max(F_hat - eps, 0)`` below ``z_max`` (mass ``eps`` removed from the smallest
    samples, put on ``z_max``) and ``G_low = min(F_hat + eps, 1)`` from ``z_min`` on (mass
    ``eps`` removed from the largest samples, put on ``z_min``). CVaR is monotone in
    first-order stochastic dominance, so with probability at least ``1 - delta``
    ``CVaR_beta(G_low) <= CVaR_beta(Z) <= CVaR_beta(G_up)``; both are computed exactly.

    Args:
        losses: 1-D array of K loss samples ``Z = -robustness``.
        beta: risk level in (0, 1).
        delta: failure probability in (0, 1).
        support: ``(z_min, z_max)``, an a-priori (not sample-derived) support of Z.

    Raises:
        ValueError: on invalid input or samples outside the support.
    """
    z = np.sort(as_samples(losses, "losses"))
    beta = check_open_unit(beta, "beta")
    delta = check_open_unit(delta, "delta")
    z_min, z_max = check_support(support, z)
    K = z.size
    eps = min(dkw_epsilon(K, delta), 1.0)
    cum = np.arange(1, K + 1, dtype=np.float64) / K  # F_hat at the ascending samples

    # Upper: remove eps of mass from the bottom, add an atom eps at z_max.
    probs_up = np.diff(np.concatenate(([0.0], np.maximum(cum - eps, 0.0))))
    values_up = np.concatenate((z, [z_max]))
    upper = _discrete_cvar(values_up, np.concatenate((probs_up, [eps])), beta)

    # Lower: an atom eps at z_min, remove eps of mass from the top.
    probs_low = np.diff(np.concatenate(([0.0], np.minimum(cum + eps, 1.0)))) - np.concatenate(
        ([eps], np.zeros(K - 1))
    )
    probs_low = np.maximum(probs_low, 0.0)
    values_low = np.concatenate(([z_min], z))
    lower = _discrete_cvar(values_low, np.concatenate(([eps], probs_low)), beta)
    return lower, upper
