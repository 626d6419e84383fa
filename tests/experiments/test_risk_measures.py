"""Tests of stlmission.experiments.risk.measures (fast, seeded)."""

from __future__ import annotations

import math

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from stlmission.experiments.risk.binomial import certify_success, violation_probability
from stlmission.experiments.risk.measures import (
    conditional_value_at_risk,
    conditional_value_at_risk_bounds,
    dkw_epsilon,
    value_at_risk,
    value_at_risk_bounds,
)
from stlmission.experiments.risk.table import RiskRow, risk_table

BETAS = (0.7, 0.8, 0.9, 0.95)

# A coverage check fails only if the observed coverage count is below 1 - delta with
# one-sided exact binomial p-value < 1e-6: if the guarantee P(cover) >= 1 - delta holds,
# the probability of a false alarm for any seed is at most 1e-6.
FALSE_ALARM = 1e-6


def _assert_coverage(covered: int, n: int, delta: float) -> None:
    p_value = stats.binomtest(covered, n, 1.0 - delta, alternative="less").pvalue
    assert p_value >= FALSE_ALARM, f"coverage {covered}/{n} is below {1 - delta}"


# ------------------------------------------------------------------- closed forms


def _normal_cvar(mu: float, sigma: float, beta: float) -> float:
    return mu + sigma * stats.norm.pdf(stats.norm.ppf(beta)) / (1.0 - beta)


def _normal_upper_tail_integral(mu: float, sigma: float, p: float) -> float:
    """Integral of the normal quantile function from p to 1."""
    return mu * (1.0 - p) + sigma * stats.norm.pdf(stats.norm.ppf(p))


@pytest.mark.parametrize("beta", BETAS)
def test_var_normal_within_dkw_band(beta: float) -> None:
    mu, sigma, K, delta = -0.3, 2.0, 200_000, 1e-6
    z = np.random.default_rng(1).normal(mu, sigma, K)
    eps = dkw_epsilon(K, delta)
    var = value_at_risk(z, beta)
    # On the DKW event the empirical quantile lies between F^-1(beta - eps) and F^-1(beta + eps).
    assert stats.norm.ppf(beta - eps, mu, sigma) <= var <= stats.norm.ppf(beta + eps, mu, sigma)
    assert var == pytest.approx(mu + sigma * stats.norm.ppf(beta), abs=0.02)


@pytest.mark.parametrize("beta", BETAS)
def test_cvar_normal_within_dkw_derived_bracket(beta: float) -> None:
    mu, sigma, K, delta = 1.0, 0.5, 200_000, 1e-6
    z = np.random.default_rng(2).normal(mu, sigma, K)
    eps = dkw_epsilon(K, delta)
    cvar = conditional_value_at_risk(z, beta)
    # CVaR = (1/(1-beta)) * int_beta^1 Fhat^-1(u) du and, on the DKW event,
    # F^-1(u - eps) <= Fhat^-1(u) <= F^-1(u + eps) (u <= 1 - eps), Fhat^-1 <= max(z) above.
    low = (
        _normal_upper_tail_integral(mu, sigma, beta - eps)
        - _normal_upper_tail_integral(mu, sigma, 1.0 - eps)
    ) / (1.0 - beta)
    high = (_normal_upper_tail_integral(mu, sigma, beta + eps) + eps * z.max()) / (1.0 - beta)
    assert low <= cvar <= high
    assert cvar == pytest.approx(_normal_cvar(mu, sigma, beta), abs=0.03)


@pytest.mark.parametrize("beta", BETAS)
def test_var_cvar_uniform_closed_form_inside_bounds(beta: float) -> None:
    a, b, K, delta = -1.0, 3.0, 100_000, 1e-6
    z = np.random.default_rng(3).uniform(a, b, K)
    eps = dkw_epsilon(K, delta)
    true_var = a + beta * (b - a)
    true_cvar = a + (1.0 + beta) / 2.0 * (b - a)
    var = value_at_risk(z, beta)
    cvar = conditional_value_at_risk(z, beta)
    assert abs(var - true_var) <= eps * (b - a)
    # On the DKW event |Fhat^-1(u) - F^-1(u)| <= eps (b - a) for every u (uniform quantile
    # is linear, samples lie in [a, b]); averaging over u in (beta, 1) keeps the bound.
    assert abs(cvar - true_cvar) <= eps * (b - a)
    lo, hi = value_at_risk_bounds(z, beta, delta)
    assert lo <= true_var <= hi
    clo, chi = conditional_value_at_risk_bounds(z, beta, delta, (a, b))
    assert clo <= true_cvar <= chi
    assert clo <= cvar <= chi


# ----------------------------------------------------------- exact empirical values


def test_var_is_order_statistic_ceil_beta_k() -> None:
    z = np.arange(1.0, 11.0)[::-1]  # unsorted 10..1
    assert value_at_risk(z, 0.7) == 7.0  # 0.7 * 10 is treated as exactly 7
    assert value_at_risk(z, 0.9) == 9.0
    assert value_at_risk(z, 0.71) == 8.0
    assert value_at_risk(z, 0.05) == 1.0
    assert value_at_risk(z, 0.999) == 10.0


def test_cvar_splits_the_atom_at_var() -> None:
    z = np.array([1.0, 1.0, 1.0, 1.0, 2.0])
    # VaR_0.5 = 1 (atom of mass 0.8). RU: 1 + (2 - 1) / (0.5 * 5) = 1.4, which is the mean
    # of the worst half of the mass (0.2 at 2, 0.3 at 1), not E[Z | Z >= VaR] = 1.2.
    assert conditional_value_at_risk(z, 0.5) == pytest.approx(1.4, abs=1e-15)
    assert conditional_value_at_risk(z, 0.9) == pytest.approx(2.0, abs=1e-15)


def _ru_lp(z: np.ndarray, beta: float) -> float:
    a = cp.Variable()
    s = cp.Variable(z.size, nonneg=True)
    problem = cp.Problem(
        cp.Minimize(a + cp.sum(s) / ((1.0 - beta) * z.size)), [s >= z - a]
    )
    problem.solve(solver=cp.HIGHS)
    assert problem.status == cp.OPTIMAL
    return float(problem.value)


_values = st.one_of(
    st.floats(-50.0, 50.0, allow_nan=False, allow_infinity=False),
    st.sampled_from([-1.0, 0.0, 0.5, 2.0]),  # forces ties, i.e. atoms
)


@settings(max_examples=60, deadline=None)
@given(
    z=st.lists(_values, min_size=1, max_size=30),
    beta=st.one_of(st.floats(0.01, 0.99), st.sampled_from([0.5, 0.7, 0.8, 0.9])),
)
def test_sorted_cvar_equals_rockafellar_uryasev_lp(z: list[float], beta: float) -> None:
    z_arr = np.array(z)
    cvar = conditional_value_at_risk(z_arr, beta)
    assert cvar == pytest.approx(_ru_lp(z_arr, beta), abs=1e-6, rel=1e-9)
    assert cvar >= value_at_risk(z_arr, beta) - 1e-12
    assert cvar <= z_arr.max() + 1e-9


@settings(max_examples=60, deadline=None)
@given(
    z=st.lists(_values, min_size=1, max_size=40),
    beta=st.floats(0.05, 0.95),
    delta=st.floats(0.001, 0.5),
)
def test_bounds_bracket_empirical_values(z: list[float], beta: float, delta: float) -> None:
    z_arr = np.array(z)
    var = value_at_risk(z_arr, beta)
    lo, hi = value_at_risk_bounds(z_arr, beta, delta)
    assert lo <= var <= hi
    support = (z_arr.min() - 1.0, z_arr.max() + 1.0)
    clo, chi = conditional_value_at_risk_bounds(z_arr, beta, delta, support)
    cvar = conditional_value_at_risk(z_arr, beta)
    assert clo - 1e-9 <= cvar <= chi + 1e-9
    assert support[0] - 1e-9 <= clo and chi <= support[1] + 1e-9


@pytest.mark.parametrize("m", [9, 20, 40])
@pytest.mark.parametrize("beta", [0.6, 0.8, 0.93])
def test_cvar_bounds_equal_shifted_sample_cvar(m: int, beta: float) -> None:
    # With eps = m / K exactly, the band's extreme distributions are again empirical ones:
    # drop the m smallest (largest) samples and add m copies of z_max (z_min).
    K = 200
    delta = 2.0 * math.exp(-2.0 * m * m / K)  # dkw_epsilon(K, delta) == m / K
    assert dkw_epsilon(K, delta) == pytest.approx(m / K, rel=1e-12)
    z = np.sort(np.random.default_rng(m).normal(0.0, 1.0, K))
    z_min, z_max = -5.0, 5.0
    clo, chi = conditional_value_at_risk_bounds(z, beta, delta, (z_min, z_max))
    up = np.concatenate((z[m:], np.full(m, z_max)))
    low = np.concatenate((np.full(m, z_min), z[:-m]))
    assert chi == pytest.approx(conditional_value_at_risk(up, beta), abs=1e-9)
    assert clo == pytest.approx(conditional_value_at_risk(low, beta), abs=1e-9)


def _weighted_ru_lp(values: np.ndarray, probs: np.ndarray, beta: float) -> float:
    a = cp.Variable()
    s = cp.Variable(values.size, nonneg=True)
    problem = cp.Problem(cp.Minimize(a + probs @ s / (1.0 - beta)), [s >= values - a])
    problem.solve(solver=cp.HIGHS)
    assert problem.status == cp.OPTIMAL
    return float(problem.value)


@settings(max_examples=40, deadline=None)
@given(
    z=st.lists(_values, min_size=1, max_size=30),
    beta=st.floats(0.05, 0.95),
    delta=st.floats(0.01, 0.9),
)
def test_cvar_bounds_equal_weighted_lp_of_band_extremes(
    z: list[float], beta: float, delta: float
) -> None:
    # The band's extreme CDFs built from their definitions, CVaR by the RU LP.
    z_arr = np.sort(np.array(z))
    K = z_arr.size
    eps = min(dkw_epsilon(K, delta), 1.0)
    z_min, z_max = z_arr.min() - 2.0, z_arr.max() + 3.0
    cum = np.arange(K + 1) / K
    g_up = np.maximum(cum - eps, 0.0)  # lowest CDF, at and after each sample
    g_low = np.minimum(cum + eps, 1.0)  # highest CDF
    up_probs = np.append(np.diff(g_up), 1.0 - g_up[-1])
    low_probs = np.insert(np.diff(g_low), 0, g_low[0])
    clo, chi = conditional_value_at_risk_bounds(z_arr, beta, delta, (z_min, z_max))
    up_lp = _weighted_ru_lp(np.append(z_arr, z_max), up_probs, beta)
    low_lp = _weighted_ru_lp(np.insert(z_arr, 0, z_min), low_probs, beta)
    assert chi == pytest.approx(up_lp, abs=1e-6)
    assert clo == pytest.approx(low_lp, abs=1e-6)


def test_var_bounds_formula_and_infinite_sides() -> None:
    z = np.arange(1.0, 101.0)  # K = 100
    delta = 0.05
    eps = dkw_epsilon(100, delta)  # ~0.1358
    lo, hi = value_at_risk_bounds(z, 0.5, delta)
    assert lo == float(math.ceil((0.5 - eps) * 100))
    assert hi == float(math.ceil((0.5 + eps) * 100))
    lo, hi = value_at_risk_bounds(z, 0.9, delta)
    assert hi == math.inf and lo == float(math.ceil((0.9 - eps) * 100))
    lo, hi = value_at_risk_bounds(z, 0.1, delta)
    assert lo == -math.inf


# ---------------------------------------------------------------------- coverage


@pytest.mark.parametrize(
    "dist",
    [stats.norm(0.0, 1.0), stats.expon(), stats.poisson(3.0)],  # poisson: atoms at VaR
    ids=["normal", "exponential", "poisson"],
)
def test_var_bounds_coverage(dist) -> None:
    reps, K, delta = 400, 30, 0.2
    rng = np.random.default_rng(11)
    covered = 0
    for _ in range(reps):
        z = dist.rvs(size=K, random_state=rng).astype(float)
        ok = True
        for beta in (0.5, 0.7):  # all betas jointly: the DKW band is uniform
            lo, hi = value_at_risk_bounds(z, beta, delta)
            ok &= lo <= dist.ppf(beta) <= hi
        covered += ok
    _assert_coverage(covered, reps, delta)


def test_cvar_bounds_coverage_uniform() -> None:
    reps, K, delta = 400, 40, 0.2
    rng = np.random.default_rng(12)
    covered = 0
    for _ in range(reps):
        z = rng.uniform(0.0, 1.0, K)
        ok = True
        for beta in (0.7, 0.8, 0.9):
            lo, hi = conditional_value_at_risk_bounds(z, beta, delta, (0.0, 1.0))
            ok &= lo <= (1.0 + beta) / 2.0 <= hi
        covered += ok
    _assert_coverage(covered, reps, delta)


# ------------------------------------------------------------- binomial quantities


@pytest.mark.parametrize(("x", "n"), [(0, 20), (3, 20), (10, 20), (20, 20), (7, 500)])
@pytest.mark.parametrize("delta", [0.01, 0.05, 0.3])
def test_violation_probability_matches_binomtest(x: int, n: int, delta: float) -> None:
    rho = np.concatenate((np.full(x, -0.5), np.full(n - x, 0.5)))
    if x:
        rho[0] = 0.0  # robustness exactly 0 is a violation
    estimate, lo, hi = violation_probability(rho, delta)
    ci = stats.binomtest(x, n).proportion_ci(confidence_level=1.0 - delta, method="exact")
    assert estimate == x / n
    assert lo == pytest.approx(ci.low, abs=1e-12)
    assert hi == pytest.approx(ci.high, abs=1e-12)


def test_certify_success_clear_cases() -> None:
    all_good = np.full(1000, 0.3)
    # One-sided lower bound with no failure is delta ** (1 / K) = 0.99540 >= 0.99.
    assert certify_success(all_good, 0.99, 0.01)
    assert not certify_success(all_good, 0.999, 0.01)
    half = np.concatenate((np.full(500, 0.3), np.full(500, -0.3)))
    assert not certify_success(half, 0.8, 0.01)
    assert certify_success(half, 0.4, 0.01)
    assert not certify_success(np.zeros(1000), 0.01, 0.01)  # zero robustness is failure
    assert certify_success(np.array([-1.0]), 0.0, 0.5)


def test_certify_success_is_one_sided_clopper_pearson() -> None:
    rho = np.concatenate((np.full(90, 1.0), np.full(10, -1.0)))
    bound = stats.binomtest(90, 100, alternative="greater").proportion_ci(
        confidence_level=0.95, method="exact"
    ).low
    assert certify_success(rho, bound - 1e-9, 0.05)
    assert not certify_success(rho, bound + 1e-9, 0.05)


# ---------------------------------------------------------------------- risk table


def test_risk_table_rows_and_robustness_reading() -> None:
    rho = np.random.default_rng(5).normal(0.4, 0.2, 5000)
    rows = risk_table(rho, betas=(0.7, 0.8, 0.9), delta=0.01, support=(-3.0, 3.0))
    assert [r.beta for r in rows] == [0.7, 0.8, 0.9]
    for r in rows:
        assert isinstance(r, RiskRow)
        assert r.K == 5000 and r.delta == 0.01
        assert r.var == value_at_risk(-rho, r.beta)
        assert r.cvar == conditional_value_at_risk(-rho, r.beta)
        assert r.var_lower <= r.var <= r.var_upper
        assert r.cvar_lower <= r.cvar <= r.cvar_upper
        assert r.cvar >= r.var
        assert r.robustness_at_least == -r.var
        assert r.robustness_at_least_certified == -r.var_upper
        # The empirical statement behind the robustness reading holds exactly.
        assert np.mean(rho >= r.robustness_at_least) >= r.beta
        # True law N(0.4, 0.2): P(rho >= certified level) >= beta.
        assert stats.norm.sf(r.robustness_at_least_certified, 0.4, 0.2) >= r.beta
        assert r.mean == pytest.approx(np.mean(rho))
        assert r.std == pytest.approx(np.std(rho, ddof=1))
    assert rows[0].var <= rows[1].var <= rows[2].var
    assert rows[0].cvar <= rows[1].cvar <= rows[2].cvar
    with pytest.raises(AttributeError):
        rows[0].var = 0.0  # type: ignore[misc]


def test_risk_table_without_support_has_nan_cvar_bounds() -> None:
    rows = risk_table(np.linspace(-1.0, 1.0, 101))
    assert len(rows) == 3
    assert all(math.isnan(r.cvar_lower) and math.isnan(r.cvar_upper) for r in rows)
    assert all(math.isfinite(r.cvar) for r in rows)


def test_risk_table_support_is_in_robustness_terms() -> None:
    rho = np.array([0.5, 0.8, 1.0, 1.2])
    rows = risk_table(rho, betas=(0.5,), delta=0.5, support=(0.0, 2.0))
    lo, hi = conditional_value_at_risk_bounds(-rho, 0.5, 0.5, (-2.0, 0.0))
    assert (rows[0].cvar_lower, rows[0].cvar_upper) == (lo, hi)
    with pytest.raises(ValueError, match="outside"):
        risk_table(rho, support=(-2.0, 0.0))


# ------------------------------------------------------------------- input errors


@pytest.mark.parametrize(
    "call",
    [
        lambda: value_at_risk([], 0.9),
        lambda: value_at_risk([1.0, np.nan], 0.9),
        lambda: value_at_risk([1.0, np.inf], 0.9),
        lambda: value_at_risk([[1.0, 2.0]], 0.9),
        lambda: value_at_risk(["a"], 0.9),
        lambda: value_at_risk([1.0], 0.0),
        lambda: value_at_risk([1.0], 1.0),
        lambda: value_at_risk([1.0], np.nan),
        lambda: conditional_value_at_risk([1.0], -0.1),
        lambda: conditional_value_at_risk([], 0.5),
        lambda: value_at_risk_bounds([1.0], 0.5, 0.0),
        lambda: value_at_risk_bounds([1.0], 0.5, 1.0),
        lambda: conditional_value_at_risk_bounds([1.0, 2.0], 0.5, 0.1, (0.0, 1.5)),
        lambda: conditional_value_at_risk_bounds([1.0, 2.0], 0.5, 0.1, (3.0, 0.0)),
        lambda: conditional_value_at_risk_bounds([1.0], 0.5, 0.1, (0.0, np.inf)),
        lambda: dkw_epsilon(0, 0.1),
        lambda: dkw_epsilon(10, 1.5),
        lambda: dkw_epsilon(2.5, 0.1),
        lambda: violation_probability([], 0.1),
        lambda: violation_probability([1.0], 0.0),
        lambda: certify_success([1.0], 1.5, 0.1),
        lambda: certify_success([np.nan], 0.5, 0.1),
        lambda: risk_table([1.0, 2.0], betas=(0.5, 1.0)),
        lambda: risk_table([1.0, 2.0], betas=()),
        lambda: risk_table([1.0, 2.0], delta=0.0),
    ],
)
def test_invalid_inputs_raise_value_error(call) -> None:
    with pytest.raises(ValueError):
        call()


def test_dkw_epsilon_value() -> None:
    assert dkw_epsilon(15_000, 0.01) == pytest.approx(math.sqrt(math.log(200.0) / 30_000.0))
    assert dkw_epsilon(np.int64(10), 0.5) == pytest.approx(math.sqrt(math.log(4.0) / 20.0))
