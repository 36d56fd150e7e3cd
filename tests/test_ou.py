"""The OU model: forward simulation, the station and base fits, degenerate cases."""
from __future__ import annotations

import numpy as np
import pytest
import statsmodels.api as sm

from weatherfit import ou
from weatherfit.epw import read_epw

DT = 1.0 / 8760


def test_simulate_is_seeded_and_starts_at_zero():
    cfg = np.array([[2.0, 1.0, 0.01]] * 5)
    a = ou.simulate(cfg, 1000, 7)
    b = ou.simulate(cfg, 1000, np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)
    assert a.shape == (1000, 5) and (a[0] == 0).all()
    assert not np.array_equal(a, ou.simulate(cfg, 1000, 8))


def test_simulate_matches_the_recursion():
    cfg = np.array([[2.0, 3.0, 0.01], [1.0, -1.0, 0.002], [5.0, 0.0, 0.05], [0.5, 2.0, 0.001], [0.0, 0.0, 1.0]])
    z = np.random.default_rng(3).standard_normal((500, 5))
    got = ou.simulate(cfg, 500, noise=z)
    x = np.zeros((500, 5))
    s, m, t = cfg.T
    for i in range(499):
        x[i + 1] = x[i] - DT * (x[i] - m) / t + s * np.sqrt(2 * DT / t) * z[i]
    np.testing.assert_allclose(got, x, rtol=1e-10, atol=1e-10)


def test_weather_variability_mapping():
    cfg = ou.as_config({"drybulb": (1.0, 2.0, 0.003)})
    assert cfg.shape == (5, 3) and tuple(cfg[0]) == (1.0, 2.0, 0.003) and tuple(cfg[1]) == (0.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="unknown weather variables"):
        ou.as_config({"temperature": (1, 2, 3)})
    with pytest.raises(ValueError, match="tau > 0"):
        ou.as_config(np.zeros((5, 3)))


def test_ols_matches_statsmodels():
    rng = np.random.default_rng(0)
    X = rng.normal(size=2000)
    Y = 0.7 * X + 0.3 + rng.normal(size=2000)
    slope, intercept, slope_se, intercept_se, resid = ou._ols(X, Y)
    res = sm.OLS(Y, sm.add_constant(X)).fit()
    np.testing.assert_allclose([intercept, slope], res.params, rtol=1e-10)
    np.testing.assert_allclose([intercept_se, slope_se], res.bse, rtol=1e-8)
    np.testing.assert_allclose(resid, res.resid, atol=1e-10)


@pytest.mark.parametrize("sigma,mu,tau", [(2.0, 5.0, 0.01), (15.0, -30.0, 0.003), (0.8, 0.5, 0.0004)])
def test_station_fit_recovers_known_parameters(sigma, mu, tau):
    """Simulate 20 years from known (sigma, mu, tau) and fit them back.

    Tolerances (4 standard errors) from AR(1) theory with a = 1 - dt/tau, N pairs:
    SE(a) = sqrt((1 - a^2)/N) so SE(tau)/tau = SE(a)/(1 - a); the process mean has
    SE = sigma / sqrt(N (1 - a)/(1 + a)) (its stationary sd is sigma); sigma is
    estimated through sqrt(tau), so SE(sigma)/sigma ~ SE(tau)/(2 tau).
    """
    n = 8760 * 20
    y0 = 10 + 5 * np.sin(np.arange(n) * 2 * np.pi / 24) + np.random.default_rng(1).normal(0, 2, n)
    x = ou.simulate({name: (sigma, mu, tau) for name in ("drybulb",)}, n, 11)[:, 0]
    fit = ou.fit_station(y0 + x, y0, fit_fraction=1.0)
    a = 1 - DT / tau
    N = n - 1
    se_tau = np.sqrt((1 - a * a) / N) / (1 - a) * tau
    se_mu = sigma / np.sqrt(N * (1 - a) / (1 + a))
    se_sigma = sigma * se_tau / tau / 2 + sigma / np.sqrt(2 * N)
    assert fit.tau == pytest.approx(tau, abs=4 * se_tau)
    assert fit.mu == pytest.approx(mu, abs=4 * se_mu)
    assert fit.sigma == pytest.approx(sigma, abs=4 * se_sigma)
    assert fit.n_pairs == N and fit.flags == [] and np.isnan(fit.r2_heldout)
    assert fit.tau_hours == pytest.approx(fit.tau * 8760)


def test_station_fit_window_and_heldout():
    n = 8760
    rng = np.random.default_rng(5)
    y0 = rng.normal(20, 4, n)
    y = y0 + ou.simulate({"drybulb": (3.0, 1.0, 0.005)}, n, 2)[:, 0]
    fit = ou.fit_station(y, y0)
    assert fit.n_pairs == int(0.8 * 8760) - 1
    assert 0 < fit.r2 < 1 and 0 < fit.r2_heldout < 1
    assert fit.slope_se > 0 and fit.intercept_se > 0


def test_station_recipe_by_hand():
    """The recipe step by step with statsmodels, against fit_station."""
    rng = np.random.default_rng(9)
    y0 = rng.normal(15, 6, 8760)
    y = y0 + np.cumsum(rng.normal(0, 0.1, 8760))
    s = y0.std(ddof=1)
    x = (y - y0) / (s + 1e-7)
    n = int(0.8 * 8760)
    res = sm.OLS(x[1:n], sm.add_constant(x[0:n - 1])).fit()
    b, m = res.params
    tau = DT / (1 - m)
    mu = b * tau / DT
    sigma = np.sqrt(np.mean(res.resid ** 2)) / np.sqrt(2 * DT / tau)
    fit = ou.fit_station(y, y0)
    assert fit.tau == pytest.approx(tau, rel=1e-9)
    assert fit.mu == pytest.approx(mu * s, rel=1e-6)
    assert fit.sigma == pytest.approx(sigma * s, rel=1e-9)
    assert fit.r2 == pytest.approx(res.rsquared, rel=1e-9)


def test_base_recipe_by_hand(base_epw):
    df, _ = read_epw(base_epw)
    y0 = df["temp_air"].to_numpy(dtype=float)
    d = (y0 - np.convolve(y0, np.ones(168) / 168, "full")[:len(y0)])[168:]
    assert len(d) == 8592
    N = int(0.8 * len(d))
    X, Y = d[:N], d[1:N + 1]
    Xs, Ys = (X - X.mean()) / X.std(), (Y - Y.mean()) / Y.std()
    res = sm.OLS(Ys, sm.add_constant(Xs)).fit()
    m = res.params[1]
    dt = 1 / len(d)
    tau = dt / (1 - m)
    yhat = res.fittedvalues * Y.std() + Y.mean()
    sigma = np.sqrt(np.mean((Y - yhat) ** 2)) / np.sqrt(2 * dt / tau)
    fit = ou.fit_base(y0)
    assert fit.tau == pytest.approx(tau, rel=1e-9)
    assert fit.sigma == pytest.approx(sigma, rel=1e-9)
    assert fit.mu == 0.0 and fit.n_pairs == N


def test_degenerate_cases_are_flagged_not_crashed():
    y0 = np.random.default_rng(0).normal(size=8760)
    const = ou.fit_station(y0 + 3.0, y0)           # difference is constant
    assert "constant" in const.flags and not const.ok
    nan = ou.fit_station(np.full(8760, np.nan), y0)
    assert "nan" in nan.flags and not nan.ok
    grow = ou.fit_station(y0 + np.exp(np.linspace(0, 30, 8760)), y0)  # explosive: slope > 1
    assert any(f.startswith("nonstationary") for f in grow.flags) and not grow.ok
    assert grow.slope > 1 and np.isnan([grow.sigma, grow.mu, grow.tau]).all()
    assert ou.fit_base(np.full(8760, 4.0)).flags == ["constant"]
    # A monotone drift (no mean reversion; slope 0.999997, tau would be 40 years) is flagged,
    # not turned into numbers.
    walk = np.cumsum(np.abs(np.random.default_rng(1).normal(size=8760)))
    drift = ou.fit_station(y0 + walk, y0)
    assert 1 - 1 / drift.n_pairs < drift.slope < 1
    assert len(drift.flags) == 1 and drift.flags[0].startswith("nonstationary") and not drift.ok
    assert np.isnan([drift.sigma, drift.mu, drift.tau]).all()


@pytest.mark.parametrize("sigma,tau_hours", [(5.5, 22.3), (74.0, 3.5), (17.3, 20.3)])
def test_base_fit_recovers_a_known_process_under_a_seasonal_signal(sigma, tau_hours):
    """One year of an annual cycle plus OU noise of known (sigma, tau): the paper's base recipe
    (168-h moving average removed, AR(1) of what is left) gives them back.

    The recipe measures tau in units of the series it fitted (dt = 1/len(d), len(d) = 8592 h
    here). Tolerances: 4 AR(1) standard errors with a = 1 - 1/tau_hours over N pairs,
    SE(tau)/tau = sqrt((1 - a^2)/N)/(1 - a), SE(sigma)/sigma ~ SE(tau)/(2 tau) + 1/sqrt(2N); the
    moving average's own effect on the autocorrelation (what is left of x - MA(x)) is below
    one SE for these tau (about 0.8 h at 22 h).
    """
    n = 8760
    t = np.arange(n)
    seasonal = 20.0 + 10.0 * np.sin(2 * np.pi * t / n)
    x = ou.simulate({"drybulb": (sigma, 0.0, tau_hours * DT)}, n, 4)[:, 0]
    fit = ou.fit_base(seasonal + x)
    n_d = n - ou.MOVING_AVERAGE_HOURS
    N = int(ou.FIT_FRACTION * n_d)
    a = 1 - 1 / tau_hours
    se_tau = np.sqrt((1 - a * a) / N) / (1 - a) * tau_hours
    se_sigma = sigma * (se_tau / tau_hours / 2 + 1 / np.sqrt(2 * N))
    assert fit.flags == [] and fit.n_pairs == N and fit.mu == 0.0
    assert fit.tau * n_d == pytest.approx(tau_hours, abs=4 * se_tau)
    assert fit.sigma == pytest.approx(sigma, abs=4 * se_sigma)
    # the annual cycle is what the moving average is for: without it the fit hardly moves
    bare = ou.fit_base(x)
    assert abs(bare.tau - fit.tau) * n_d < se_tau and abs(bare.sigma - fit.sigma) < se_sigma


#: The base station's row as published with the paper's code: the first row of
#: sinergym_wrappers/epw_scraper/US_epw_OU_params.csv in github.com/Demosthen/ActiveRL (commit
#: b05016b10d3bd001d7b280773056e6c2e876c1f2, unchanged at 9c288c5), written by
#: process_epws.ipynb's base_OU_params for USA_AZ_Davis-Monthan.AFB.722745_TMY3.
#: (sigma, mu, tau) per variable; the published mu are rounding residue (~1e-16) of 0.
PUBLISHED_BASE_ROW = {
    "drybulb": (5.531731866128253, 5.354165991418429e-16, 0.0025503494379979213),
    "relhum": (17.312887196077604, 7.655758290299035e-16, 0.0023171275985263765),
    "winddir": (73.99846538345739, 2.247335012962023e-18, 0.0004022980129103162),
    "dirnorrad": (339.50655583199057, 1.109979752159573e-16, 0.0009781921717708856),
    "windspd": (1.6465572511872184, 5.773423839741046e-17, 0.00034504554659700267),
}


def test_base_fit_reproduces_the_published_base_row(base_epw):
    from weatherfit.variables import EPW_COLUMNS, VARIABLE_NAMES

    df, _ = read_epw(base_epw)
    assert list(PUBLISHED_BASE_ROW) == list(VARIABLE_NAMES)  # the published column order
    for name, (sigma, mu, tau) in PUBLISHED_BASE_ROW.items():
        column = EPW_COLUMNS[VARIABLE_NAMES.index(name)]
        fit = ou.fit_base(df[column].to_numpy(dtype=float))
        assert fit.sigma == pytest.approx(sigma, rel=1e-9), name
        assert fit.tau == pytest.approx(tau, rel=1e-9), name
        assert fit.mu == pytest.approx(mu, abs=1e-12), name
