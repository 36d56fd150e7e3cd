"""The Ornstein-Uhlenbeck weather-noise model: fitting by regression and simulation.

Parameters are per variable in the order ``(sigma, mu, tau)`` (Sinergym's
``weather_variability`` convention) with ``tau`` in years: one hour is
``dt = 1/8760``. The forward model, added to a recorded series, is::

    x[0] = 0
    x[t+1] = x[t] - dt * (x[t] - mu) / tau + sigma * sqrt(2 dt / tau) * Z[t],  Z ~ N(0, 1)

The regressions follow the ActivePLR paper's appendix; every constant is a named
parameter whose default reproduces the published 120x5x3 dataset.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from collections.abc import Mapping, Sequence

import numpy as np
from scipy.signal import lfilter

from weatherfit.variables import HOUR_IN_YEARS, HOURS_PER_YEAR, VARIABLE_NAMES

#: Fraction of pairs used to fit; the rest is held out for ``r2_heldout``.
FIT_FRACTION: float = 0.8
#: Smallest fit fraction accepted: about one week (175 h) of hourly pairs to regress on.
MIN_FIT_FRACTION: float = 0.02
#: Hours in the series the station fit assumes (dt = 1/N_HOURS).
N_HOURS: int = HOURS_PER_YEAR
#: Added to the base series' standard deviation before dividing (avoids 0/0).
SCALE_EPSILON: float = 1e-7
#: Trailing moving-average window of the base-environment fit, hours.
MOVING_AVERAGE_HOURS: int = 168


@dataclass
class OUFit:
    """The fit of one variable.

    Attributes
    ----------
    sigma, mu : in the variable's physical unit.
    tau : years (``tau_hours`` = tau * 8760).
    slope, intercept : the AR(1) regression ``x[t+1] = slope * x[t] + intercept``
        on the (standardised) series, with standard errors ``slope_se``,
        ``intercept_se``.
    r2, r2_heldout : coefficient of determination in the fit window and on the
        held-out tail (NaN when there is no tail).
    n_pairs : number of (x[t], x[t+1]) pairs in the fit.
    flags : problems found; empty when the fit is sound. With a flag the numbers
        may be NaN, never silently wrong.
    """

    sigma: float
    mu: float
    tau: float
    slope: float
    intercept: float
    slope_se: float
    intercept_se: float
    r2: float
    r2_heldout: float
    n_pairs: int
    flags: list[str] = field(default_factory=list)

    @property
    def tau_hours(self) -> float:
        """Tau in hours."""
        return self.tau / HOUR_IN_YEARS

    @property
    def ok(self) -> bool:
        """True when sigma, mu and tau are finite."""
        return bool(np.isfinite([self.sigma, self.mu, self.tau]).all())


def _ols(X: np.ndarray, Y: np.ndarray) -> tuple[float, float, float, float, np.ndarray]:
    """OLS of Y on [1, X]: slope, intercept, their classical standard errors, residuals.

    Identical to ``statsmodels.OLS(Y, add_constant(X)).fit()`` (non-robust SEs);
    ``tests/test_ou.py`` checks this against statsmodels.
    """
    n = X.size
    xm, ym = X.mean(), Y.mean()
    dx = X - xm
    sxx = float(dx @ dx)
    slope = float(dx @ (Y - ym)) / sxx
    intercept = ym - slope * xm
    resid = Y - (slope * X + intercept)
    s2 = float(resid @ resid) / (n - 2)
    slope_se = np.sqrt(s2 / sxx)
    intercept_se = np.sqrt(s2 * (1.0 / n + xm * xm / sxx))
    return slope, float(intercept), float(slope_se), float(intercept_se), resid


def _r2(Y: np.ndarray, pred: np.ndarray) -> float:
    ss_tot = float(((Y - Y.mean()) ** 2).sum())
    return 1.0 - float(((Y - pred) ** 2).sum()) / ss_tot if ss_tot > 0 else float("nan")


def _is_constant(v: np.ndarray) -> bool:
    # Relative tolerance: y + c - y is not exactly constant in floating point.
    return bool(np.ptp(v) <= 1e-9 * max(1.0, float(np.abs(v).max())))


def _degenerate(n_pairs: int, flags: list[str]) -> OUFit:
    nan = float("nan")
    return OUFit(nan, nan, nan, nan, nan, nan, nan, nan, nan, n_pairs, flags)


def _regress(X: np.ndarray, Y: np.ndarray, held_X: np.ndarray, held_Y: np.ndarray,
             dt: float) -> tuple[OUFit, np.ndarray] | OUFit:
    """Shared core: AR(1) regression -> (tau, mu in x units, residuals), with checks."""
    flags: list[str] = []
    if not (np.isfinite(X).all() and np.isfinite(Y).all()):
        return _degenerate(X.size, ["nan"])
    if _is_constant(X) or _is_constant(Y):
        return _degenerate(X.size, ["constant"])
    slope, intercept, slope_se, intercept_se, resid = _ols(X, Y)
    r2 = _r2(Y, slope * X + intercept)
    r2_held = _r2(held_Y, slope * held_X + intercept) if held_X.size > 1 else float("nan")
    # slope >= 1 has no mean reversion; a slope so close to 1 that tau exceeds the span fitted
    # (a drift) has none that this series can show: both are flagged, not turned into numbers.
    if not slope < 1.0:
        flags.append(f"nonstationary (slope {slope:.6g} >= 1)")
    elif 1.0 / (1.0 - slope) > X.size:
        flags.append(f"nonstationary (slope {slope:.6g}: tau longer than the {X.size} steps fitted)")
    if flags:
        fit = OUFit(float("nan"), float("nan"), float("nan"), slope, intercept, slope_se,
                    intercept_se, r2, r2_held, X.size, flags)
        return fit
    tau = dt / (1.0 - slope)
    fit = OUFit(float("nan"), intercept * tau / dt, tau, slope, intercept, slope_se, intercept_se,
                r2, r2_held, X.size, flags)
    return fit, resid


def fit_station(y: np.ndarray, y0: np.ndarray, *, fit_fraction: float = FIT_FRACTION,
                n_hours: int = N_HOURS, epsilon: float = SCALE_EPSILON) -> OUFit:
    """Fit the OU process generating the difference of a station from the base station.

    Parameters
    ----------
    y, y0 : the station's and the base station's hourly series of one variable,
        aligned row by row (8760 values each), physical units.
    fit_fraction : share of the year fitted; the rest is held out. ``1.0`` fits it all.
    n_hours : dt = 1 / n_hours years.
    epsilon : added to the base standard deviation before scaling.

    Returns
    -------
    OUFit with sigma and mu in the variable's unit and tau in years.
    """
    y = np.asarray(y, dtype=float)
    y0 = np.asarray(y0, dtype=float)
    if y.shape != y0.shape or y.ndim != 1:
        raise ValueError(f"series must be 1-D and aligned, got shapes {y.shape} and {y0.shape}")
    if not MIN_FIT_FRACTION <= fit_fraction <= 1.0:  # NaN fails too
        raise ValueError(f"fit_fraction must be in {MIN_FIT_FRACTION}..1, got {fit_fraction!r}")
    if not (np.isfinite(y).all() and np.isfinite(y0).all()):
        return _degenerate(0, ["nan"])
    s = y0.std(ddof=1)
    x = (y - y0) / (s + epsilon)
    n = int(fit_fraction * len(x))
    X, Y = x[0:n - 1], x[1:n]
    held_X, held_Y = x[n - 1:-1], x[n:]
    dt = 1.0 / n_hours
    out = _regress(X, Y, held_X, held_Y, dt)
    if isinstance(out, OUFit):
        return out
    fit, resid = out
    sigma = np.sqrt(np.mean(resid ** 2)) / np.sqrt(2.0 * dt / fit.tau)
    fit.sigma = float(sigma * s)
    fit.mu = float(fit.mu * s)
    return fit


def fit_base(y0: np.ndarray, *, window: int = MOVING_AVERAGE_HOURS,
             fit_fraction: float = FIT_FRACTION) -> OUFit:
    """Fit (sigma, tau) of the base environment from the base station alone.

    The series' difference from its trailing ``window``-hour moving average is
    regressed on itself one hour later (standardised), the paper's recipe.

    Parameters
    ----------
    y0 : the base station's hourly series of one variable, physical units.
    window : moving-average window, hours.
    fit_fraction : share of the differences fitted.

    Returns
    -------
    OUFit with ``mu = 0`` (the base configuration is (sigma, 0, tau)), sigma in the
    variable's unit and tau in years of ``len(d)`` hours (dt = 1/len(d)).
    """
    y0 = np.asarray(y0, dtype=float)
    if not np.isfinite(y0).all():
        return _degenerate(0, ["nan"])
    csum = np.concatenate(([0.0], np.cumsum(y0)))
    ma = (csum[window:] - csum[:-window]) / window  # ma[k] = mean(y0[k:k+window])
    d = (y0[window - 1:] - ma)[1:]                   # drop the first `window` rows
    N = int(fit_fraction * len(d))
    X, Y = d[0:N], d[1:N + 1]
    hX, hY = d[N:-1], d[N + 1:]
    if _is_constant(X) or _is_constant(Y):
        return _degenerate(X.size, ["constant"])
    mx, sx, my, sy = X.mean(), X.std(), Y.mean(), Y.std()
    dt = 1.0 / len(d)
    out = _regress((X - mx) / sx, (Y - my) / sy, (hX - mx) / sx, (hY - my) / sy, dt)
    if isinstance(out, OUFit):
        return out
    fit, resid = out
    fit.sigma = float(np.sqrt(np.mean((resid * sy) ** 2)) / np.sqrt(2.0 * dt / fit.tau))
    fit.mu = 0.0
    return fit


def as_config(params: np.ndarray | Mapping[str, Sequence[float]]) -> np.ndarray:
    """A configuration as a float64 (5, 3) array of (sigma, mu, tau) per variable.

    Parameters
    ----------
    params : a (5, 3) array in :data:`weatherfit.variables.VARIABLE_NAMES` order, or a
        mapping ``{variable: (sigma, mu, tau)}`` (Sinergym's ``weather_variability``
        form; tau in years here). Variables absent from a mapping get (0, 0, 1): no noise.
    """
    if isinstance(params, Mapping):
        unknown = set(params) - set(VARIABLE_NAMES)
        if unknown:
            raise ValueError(f"unknown weather variables {sorted(unknown)}; expected some of {VARIABLE_NAMES}")
        out = np.tile(np.array([0.0, 0.0, 1.0]), (len(VARIABLE_NAMES), 1))
        for k, name in enumerate(VARIABLE_NAMES):
            if name in params:
                out[k] = np.asarray(params[name], dtype=float)
        params = out
    arr = np.asarray(params, dtype=float)
    if arr.shape != (len(VARIABLE_NAMES), 3):
        raise ValueError(f"a configuration is (5, 3) = variables x (sigma, mu, tau), got {arr.shape}")
    if not np.isfinite(arr).all() or (arr[:, 2] <= 0).any() or (arr[:, 0] < 0).any():
        raise ValueError(f"configuration needs finite values, sigma >= 0 and tau > 0, got {arr.tolist()}")
    return arr


def simulate(params: np.ndarray | Mapping[str, Sequence[float]], n_steps: int,
             rng: np.random.Generator | int | None = None, *, dt: float = HOUR_IN_YEARS,
             noise: np.ndarray | None = None) -> np.ndarray:
    """Simulate OU noise for the five variables.

    Parameters
    ----------
    params : configuration, see :func:`as_config`.
    n_steps : number of time steps.
    rng : seeded generator (or seed) for Z; ignored when ``noise`` is given.
    dt : time step in years (1 hour by default).
    noise : optional pre-drawn standard normals of shape (n_steps, 5), for common
        random numbers across configurations.

    Returns
    -------
    (n_steps, 5) array, x[0] = 0, in the variables' physical units.
    """
    cfg = as_config(params)
    if noise is None:
        rng = np.random.default_rng(rng)
        noise = rng.standard_normal((n_steps, cfg.shape[0]))
    noise = np.asarray(noise, dtype=float)
    if noise.shape != (n_steps, cfg.shape[0]):
        raise ValueError(f"noise must be ({n_steps}, {cfg.shape[0]}), got {noise.shape}")
    sigma, mu, tau = cfg[:, 0], cfg[:, 1], cfg[:, 2]
    a = 1.0 - dt / tau
    drive = np.zeros_like(noise)
    drive[1:] = dt * mu / tau + sigma * np.sqrt(2.0 * dt / tau) * noise[:-1]
    out = np.empty_like(noise)
    for k in range(cfg.shape[0]):  # AR(1) recursion in C, one variable at a time
        out[:, k] = lfilter([1.0], [1.0, -a[k]], drive[:, k])
    return out
