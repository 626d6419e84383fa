"""The paper's VaR (Silano et al., eq. varIdeal): VaR_beta of the robustness itself,
``inf{a : F_rho(a) >= beta}``, the (lower) beta-quantile of rho, with its DKW bounds.

Our tables report VaR of the loss Z = -rho (docs/risk.md). The two are related by
``paper_beta = -VaR_{1-beta}(Z)`` whenever ``beta * K`` is not an integer; when it is, the
lower beta-quantile of rho is the order statistic rho_(beta K) and ``-VaR_{1-beta}(Z)`` the
next one, rho_(beta K + 1) (the upper beta-quantile): both are beta-quantiles of the
empirical distribution, the paper's formula takes the lower one.
"""

from __future__ import annotations

from numpy.typing import ArrayLike

from stlmission.experiments.risk.measures import value_at_risk, value_at_risk_bounds


def robustness_quantile(robustness: ArrayLike, beta: float) -> float:
    """The paper's ``VaR_beta(rho) = inf{a : F_rho_hat(a) >= beta}`` of K robustness
    samples (same units as rho): at most a beta fraction of them lies below it."""
    return value_at_risk(robustness, beta)


def robustness_quantile_bounds(robustness: ArrayLike, beta: float,
                               delta: float) -> tuple[float, float]:
    """DKW bounds ``(lower, upper)`` of the true beta-quantile of rho at confidence
    ``1 - delta`` (the paper's eq. confidenceLevelBounds applied to rho, the band on the
    probability level: ``inf{a : F_hat(a) +- eps >= beta}``)."""
    return value_at_risk_bounds(robustness, beta, delta)
