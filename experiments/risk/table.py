"""A risk table: VaR, CVaR and their confidence bounds of Z = -robustness for several
risk levels beta, from one DKW band (all rows hold simultaneously)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from stlmission.experiments.risk.defaults import BETAS, DELTA
from stlmission.experiments.risk.measures import (
    as_samples,
    check_open_unit,
    check_support,
    conditional_value_at_risk,
    conditional_value_at_risk_bounds,
    dkw_epsilon,
    value_at_risk,
    value_at_risk_bounds,
)

__all__ = ["RiskRow", "risk_table"]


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
    betas: Sequence[float] = BETAS,
    delta: float = DELTA,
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
    rho = as_samples(robustness, "robustness samples")
    delta = check_open_unit(delta, "delta")
    betas = [check_open_unit(b, "beta") for b in betas]
    if not betas:
        raise ValueError("betas is empty; give at least one risk level.")
    losses = -rho
    loss_support: tuple[float, float] | None = None
    if support is not None:
        rho_min, rho_max = check_support(support, rho)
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
