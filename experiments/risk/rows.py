"""The rows of the risk table (``risk.parquet``): one per level, semantics and beta."""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

import stlmission
from stlmission.compiler.compiled import CompiledMission
from stlmission.experiments.risk.binomial import clopper_pearson_lower, violation_probability
from stlmission.experiments.risk.paper_quantile import (
    robustness_quantile,
    robustness_quantile_bounds,
)
from stlmission.experiments.risk.sampling import RiskLevel
from stlmission.experiments.risk.table import risk_table


def provenance(mission: CompiledMission, plan_id: str, settings: Mapping[str, Any]
               ) -> dict[str, str]:
    """The columns every row of a risk run carries (DESIGN "Outputs"): ``run_id``, a hash
    of the mission's content, the plan and the run's ``settings`` (JSON-able: K, seed,
    levels ...; the same inputs give the same id), ``mission``, ``mission_hash``,
    ``plan_id``, ``params`` (the mission's parameter values, JSON) and ``package_version``."""
    key = json.dumps({"mission_hash": mission.content_hash, "plan_id": plan_id,
                      **settings}, sort_keys=True, default=str)
    return {"run_id": hashlib.sha256(key.encode()).hexdigest()[:16], "mission": mission.name,
            "mission_hash": mission.content_hash, "plan_id": plan_id,
            "params": json.dumps(mission.params, sort_keys=True, default=str),
            "package_version": stlmission.__version__}


def level_uncertainty_columns(level: RiskLevel) -> dict[str, float | str]:
    columns: dict[str, float | str] = {}
    for u in level.uncertainties:
        for key, values in (("position_mean", u.position_mean),
                            ("position_variance", u.position_variance),
                            ("rpy_mean", u.rpy_mean), ("rpy_variance", u.rpy_variance)):
            names = "xyz" if key.startswith("position") else ("roll", "pitch", "yaw")
            for axis, value in zip(names, values, strict=True):
                columns[f"{u.frame}_{key}_{axis}"] = float(value)
    columns["uncertainty"] = json.dumps(
        [{"frame": u.frame, "position_mean_m": list(u.position_mean),
          "position_variance_m2": list(u.position_variance),
          "rpy_mean_rad": list(u.rpy_mean), "rpy_variance_rad2": list(u.rpy_variance)}
         for u in level.uncertainties])
    return columns


def cvar_lower_bound(losses: np.ndarray, beta: float, epsilon: float, z_min: float) -> float:
    """Lower confidence bound of ``CVaR_beta(Z)`` that needs only ``z_min <= Z``.

    The exact CVaR of the DKW band's highest CDF (mass ``epsilon`` moved from the largest
    samples to ``z_min``), as `measures.conditional_value_at_risk_bounds` computes it,
    by the quantile integral ``CVaR = (1/(1-beta)) int_beta^1 q(u) du`` in O(K log K).
    """
    z = np.sort(np.asarray(losses, dtype=float))
    if z[0] < z_min:
        raise ValueError("samples lie below the declared support")
    K = z.size
    eps = min(float(epsilon), 1.0)
    starts = eps + np.arange(K) / K
    ends = np.minimum(starts + 1.0 / K, 1.0)
    overlap = np.clip(ends - np.maximum(starts, beta), 0.0, None)
    atom = max(0.0, eps - beta)
    return float((atom * z_min + np.dot(overlap, z)) / (1.0 - beta))


def cvar_upper_bound(losses: np.ndarray, beta: float, epsilon: float, z_max: float) -> float:
    """Upper confidence bound of ``CVaR_beta(Z)`` that needs only ``Z <= z_max``.

    The exact CVaR of the DKW band's lowest CDF (mass ``epsilon`` moved from the smallest
    samples to ``z_max``), as `measures.conditional_value_at_risk_bounds` computes it,
    by the same quantile integral as `cvar_lower_bound`.
    """
    z = np.sort(np.asarray(losses, dtype=float))
    if z[-1] > z_max:
        raise ValueError("samples lie above the declared support")
    K = z.size
    eps = min(float(epsilon), 1.0)
    # sample i of the sorted losses holds u in [i/K - eps, (i+1)/K - eps) of [0, 1 - eps)
    starts = np.clip(np.arange(K) / K - eps, 0.0, 1.0 - eps)
    ends = np.clip(np.arange(1, K + 1) / K - eps, 0.0, 1.0 - eps)
    overlap = np.clip(ends - np.maximum(starts, beta), 0.0, None)
    atom = min(eps, 1.0 - beta)
    return float((atom * z_max + np.dot(overlap, z)) / (1.0 - beta))


def risk_rows(kind: str, rho: np.ndarray, rho_min: float, rho_max: float,
          betas: Sequence[float], delta: float, target: float, common: dict) -> list[dict]:
    finite = bool(np.all(np.isfinite(rho)))
    if not finite:
        raise ValueError(f"{kind} robustness is not finite on some realisation")
    both = math.isfinite(rho_min) and math.isfinite(rho_max)
    table = risk_table(rho, betas, delta, support=(rho_min, rho_max) if both else None)
    p_viol, v_lo, v_hi = violation_probability(rho, delta)
    K = rho.size
    successes = int(np.count_nonzero(rho > 0.0))
    success_lower = clopper_pearson_lower(successes, K, delta)
    certified = success_lower >= target
    out = []
    for row in table:
        cvar_lower, cvar_upper = row.cvar_lower, row.cvar_upper
        if not both:
            # each bound needs one end of the support only (docs/risk.md): the upper
            # z_max = -rho_min, the lower z_min = -rho_max
            cvar_upper = (cvar_upper_bound(-rho, row.beta, row.epsilon, -rho_min)
                          if math.isfinite(rho_min) else math.inf)
            if math.isfinite(rho_max):
                cvar_lower = cvar_lower_bound(-rho, row.beta, row.epsilon, -rho_max)
            else:
                cvar_lower = -math.inf
        # the paper's eq. varIdeal: VaR_beta of rho itself (its beta-quantile), not of Z
        paper_lower, paper_upper = robustness_quantile_bounds(rho, row.beta, delta)
        out.append({
            **common, "semantics": kind, "beta": row.beta, "epsilon": row.epsilon,
            "var": row.var, "var_lower": row.var_lower, "var_upper": row.var_upper,
            "cvar": row.cvar, "cvar_lower": cvar_lower, "cvar_upper": cvar_upper,
            "robustness_at_least": row.robustness_at_least,
            "robustness_at_least_certified": row.robustness_at_least_certified,
            "robustness_at_least_lower": -row.var_upper,
            "robustness_at_least_upper": -row.var_lower,
            "robustness_tail_mean": -row.cvar,
            "robustness_tail_mean_lower": -cvar_upper,
            "robustness_tail_mean_upper": -cvar_lower,
            "paper_var_rho": robustness_quantile(rho, row.beta),
            "paper_var_rho_lower": paper_lower, "paper_var_rho_upper": paper_upper,
            "support_rho_min": rho_min, "support_rho_max": rho_max,
            "mean": row.mean, "std": row.std,
            "violation_probability": p_viol, "violation_lower": v_lo, "violation_upper": v_hi,
            "success_probability": successes / K, "success_lower_bound": success_lower,
            "target": float(target), "certified": bool(certified),
            "verdict": (f"success >= {100 * target:g} % certified at "
                        f"{100 * (1 - delta):g} % confidence: {'yes' if certified else 'no'}"),
        })
    return out
