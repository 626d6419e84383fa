"""Risk statistics over a one-dimensional array of K robustness samples.

This module is pure NumPy/SciPy and knows nothing about missions: it receives the K
robustness values ``rho_1 .. rho_K`` of one plan under K independent realisations of the
uncertainty and summarises them.

Conventions
-----------
* **Loss.** The loss is ``Z = -robustness``. Large ``Z`` is bad. Every ``losses`` argument
  is an array of ``Z`` values; every ``robustness`` argument is an array of ``rho`` values.
  The paper (Silano et al., eq. ``varIdeal``) writes VaR of the robustness itself; its
  Tables ``VarValues``/``CVarValues`` mix the two readings (their CVaR cannot be a CVaR of
  the same variable as their VaR, and decreases with beta), so they are not reproduced.
* **Empirical CDF.** ``F_hat(a) = #{i : z_i <= a} / K`` (paper eq. ``empiricalCDF``).
* **VaR.** ``VaR_beta(Z) = inf{a : F(a) >= beta}``, the (lower, left-continuous-inverse)
  beta-quantile. Empirically it is the order statistic ``z_(k)`` with
  ``k = ceil(beta * K)`` (1-based, ascending). When ``beta * K`` is an integer up to
  floating-point rounding (relative ``1e-12``, e.g. ``0.7 * 10``) it is taken as that
  integer, so decimal betas behave as written.
* **CVaR.** Rockafellar-Uryasev, ``CVaR_beta(Z) = min_a a + E[(Z - a)^+] / (1 - beta)``,
  evaluated exactly on the (possibly atomic) distribution at its minimiser ``a = VaR_beta``.
  It is *not* ``E[Z | Z >= VaR]`` when there is an atom at VaR; it equals the mean of the
  worst ``1 - beta`` fraction of probability mass, splitting the atom.
  ``CVaR_beta >= VaR_beta`` always, and both are non-decreasing in beta.
* **Confidence.** ``delta`` is the allowed failure probability; statements hold with
  confidence ``1 - delta``. VaR and CVaR bounds come from the two-sided
  Dvoretzky-Kiefer-Wolfowitz (Massart) band ``|F_hat - F| <= eps`` everywhere with
  ``eps = sqrt(ln(2/delta)/(2K))``. Because the band is uniform in ``a``, *all* VaR and CVaR
  bounds computed from the same samples and ``delta`` (every beta of a risk table) hold
  simultaneously with probability ``>= 1 - delta``.
* **VaR bounds** (paper eq. ``confidenceLevelBounds``):
  lower ``= inf{a : F_hat(a) + eps >= beta}`` (``-inf`` if ``eps >= beta``),
  upper ``= inf{a : F_hat(a) - eps >= beta}`` (``+inf`` if ``beta + eps > 1``).
* **CVaR bounds** need a known bounded support ``[z_min, z_max]`` of Z (Lindemann et al.):
  the upper bound is the exact CVaR of the band's lowest CDF (``eps`` of probability mass
  taken from the smallest samples and moved to ``z_max``), the lower bound the exact CVaR of
  the band's highest CDF (``eps`` taken from the largest samples and moved to ``z_min``).
  Using the sample min/max as support is *not* sound, so no default is provided.
* **Robustness reading.** ``P(Z <= VaR_beta) >= beta`` is equivalent to
  ``P(robustness >= -VaR_beta) >= beta``: "with probability at least beta the robustness is
  at least ``-VaR_beta``". With confidence ``1 - delta`` the statement holds with
  ``-VaR_upper`` in place of ``-VaR_beta`` (the certified robustness level).
* **Violation.** A realisation violates the specification when ``robustness <= 0``
  (success is ``robustness > 0``, strictly). Its probability gets an exact Clopper-Pearson
  interval (two-sided) and success certification a one-sided Clopper-Pearson lower bound.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import stats

__all__ = [
    "RiskRow",
    "certify_success",
    "conditional_value_at_risk",
    "conditional_value_at_risk_bounds",
    "dkw_epsilon",
    "risk_table",
    "value_at_risk",
    "value_at_risk_bounds",
    "violation_probability",
]

_SNAP_RTOL = 1e-12


# ----------------------------------------------------------------------------- validation


def _as_samples(values: ArrayLike, name: str) -> NDArray[np.float64]:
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


def _check_open_unit(value: float, name: str) -> float:
    """Return ``value`` as float if it lies strictly between 0 and 1, else raise ValueError."""
    try:
        number = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number strictly between 0 and 1.") from exc
    if not 0.0 < number < 1.0:
        raise ValueError(f"{name} must be strictly between 0 and 1, got {value!r}.")
    return number


def _check_support(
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


# ------------------------------------------------------------------------------- helpers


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


# ----------------------------------------------------------------------------- public API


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
    delta = _check_open_unit(delta, "delta")
    return math.sqrt(math.log(2.0 / delta) / (2.0 * int(K)))


def value_at_risk(losses: ArrayLike, beta: float) -> float:
    """Empirical ``VaR_beta(Z) = inf{a : F_hat(a) >= beta}`` of the loss samples.

    This is the order statistic ``z_(ceil(beta K))`` of the ascending samples. It
    satisfies ``F_hat(VaR) >= beta`` (at least a beta fraction of samples is ``<= VaR``).

    Args:
        losses: 1-D array of K loss samples ``Z = -robustness``.
        beta: risk level in (0, 1).
    """
    z = np.sort(_as_samples(losses, "losses"))
    beta = _check_open_unit(beta, "beta")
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
    z = np.sort(_as_samples(losses, "losses"))
    beta = _check_open_unit(beta, "beta")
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
    z = np.sort(_as_samples(losses, "losses"))
    beta = _check_open_unit(beta, "beta")
    delta = _check_open_unit(delta, "delta")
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
    z = np.sort(_as_samples(losses, "losses"))
    beta = _check_open_unit(beta, "beta")
    delta = _check_open_unit(delta, "delta")
    z_min, z_max = _check_support(support, z)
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


def _clopper_pearson_lower(successes: int, n: int, alpha: float) -> float:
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
    rho = _as_samples(robustness, "robustness samples")
    delta = _check_open_unit(delta, "delta")
    n = rho.size
    x = int(np.count_nonzero(rho <= 0.0))
    lower = _clopper_pearson_lower(x, n, delta / 2.0)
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
    rho = _as_samples(robustness, "robustness samples")
    delta = _check_open_unit(delta, "delta")
    try:
        target = float(target)
    except (TypeError, ValueError) as exc:
        raise ValueError("target must be a probability between 0 and 1.") from exc
    if not 0.0 <= target <= 1.0:
        raise ValueError(f"target must be a probability between 0 and 1, got {target!r}.")
    n = rho.size
    successes = int(np.count_nonzero(rho > 0.0))
    return _clopper_pearson_lower(successes, n, delta) >= target


@dataclass(frozen=True)
class RiskRow:
    """One risk level of a risk table; losses are ``Z = -robustness``.

    Attributes:
        beta: risk level.
        K: number of samples.
        delta: failure probability of the confidence statements.
        epsilon: DKW band half-width ``dkw_epsilon(K, delta)``.
        var: empirical ``VaR_beta(Z)``.
        var_lower, var_upper: DKW confidence bounds of the true ``VaR_beta(Z)``.
        cvar: empirical Rockafellar-Uryasev ``CVaR_beta(Z)``.
        cvar_lower, cvar_upper: confidence bounds of the true ``CVaR_beta(Z)``; NaN when no
            support was given.
        robustness_at_least: ``-var``; on the samples, at least a beta fraction has
            robustness ``>=`` this value (estimate of ``sup{r : P(rho >= r) >= beta}``).
        robustness_at_least_certified: ``-var_upper``; with confidence ``1 - delta``,
            ``P(robustness >= this) >= beta`` (``-inf`` if not enough samples).
        mean: sample mean of the robustness.
        std: sample standard deviation of the robustness (ddof=1; NaN when K = 1).
    """

    beta: float
    K: int
    delta: float
    epsilon: float
    var: float
    var_lower: float
    var_upper: float
    cvar: float
    cvar_lower: float
    cvar_upper: float
    robustness_at_least: float
    robustness_at_least_certified: float
    mean: float
    std: float


def risk_table(
    robustness: ArrayLike,
    betas: Sequence[float] = (0.7, 0.8, 0.9),
    delta: float = 0.01,
    support: tuple[float, float] | None = None,
) -> list[RiskRow]:
    """VaR/CVaR of the loss ``Z = -robustness`` with confidence bounds, one row per beta.

    Args:
        robustness: 1-D array of K robustness samples.
        betas: risk levels, each in (0, 1).
        delta: failure probability in (0, 1). One DKW band serves all rows, so every
            bound of the table holds simultaneously with probability ``>= 1 - delta``.
        support: a-priori support ``(rho_min, rho_max)`` **of the robustness** (not of Z;
            it is converted to ``(-rho_max, -rho_min)`` for Z). It must come from the
            problem (e.g. bounded workspace), not from the samples: the sample range is
            not a sound support. Without it the CVaR bounds are NaN.

    Raises:
        ValueError: on invalid input or robustness samples outside ``support``.
    """
    rho = _as_samples(robustness, "robustness samples")
    delta = _check_open_unit(delta, "delta")
    betas = [_check_open_unit(b, "beta") for b in betas]
    if not betas:
        raise ValueError("betas is empty; give at least one risk level.")
    losses = -rho
    loss_support: tuple[float, float] | None = None
    if support is not None:
        rho_min, rho_max = _check_support(support, rho)
        loss_support = (-rho_max, -rho_min)
    K = rho.size
    eps = dkw_epsilon(K, delta)
    mean = float(np.mean(rho))
    std = float(np.std(rho, ddof=1)) if K > 1 else math.nan
    rows: list[RiskRow] = []
    for beta in betas:
        var = value_at_risk(losses, beta)
        var_lower, var_upper = value_at_risk_bounds(losses, beta, delta)
        cvar = conditional_value_at_risk(losses, beta)
        if loss_support is None:
            cvar_lower = cvar_upper = math.nan
        else:
            cvar_lower, cvar_upper = conditional_value_at_risk_bounds(
                losses, beta, delta, loss_support
            )
        rows.append(
            RiskRow(
                beta=beta,
                K=K,
                delta=delta,
                epsilon=eps,
                var=var,
                var_lower=var_lower,
                var_upper=var_upper,
                cvar=cvar,
                cvar_lower=cvar_lower,
                cvar_upper=cvar_upper,
                robustness_at_least=-var,
                robustness_at_least_certified=-var_upper,
                mean=mean,
                std=std,
            )
        )
    return rows
