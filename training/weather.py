"""Per-episode weather: the base EPW plus OU noise from a configuration, and levels.

The noise is the project's forward model (:func:`weatherfit.ou.simulate`) started at
the first hour of the episode (x = 0 there, as in the paper's Sinergym, which rolled the
year to the episode start) and wrapping past Dec 31. Its standard normals are a pure
function of the episode seed (common random numbers: same seed, same draws, whatever
the configuration).

EnergyPlus takes out-of-range weather silently (RH 130 % is used as-is; negative RH is
replaced by the previous hour), so the perturbed values are clipped: RH to [0, 100] %,
wind speed >= 0, wind direction mod 360, direct normal radiation >= 0, dry-bulb to the
EPW's valid [-70, 70] degC. The dew point is recomputed from the perturbed dry-bulb and
RH: the file's dew point is shifted by the change of the Magnus dew point (over water,
Alduchov & Eskridge 1996) and capped at the dry-bulb, so the file stays consistent.

A *level* phi in [0, 1]^5 (ActivePLR's environment parameter) sets the OU means:
``mu_v = lo_v + phi_v (hi_v - lo_v) - w_v`` with the paper's bounds ``lo, hi`` and
``w_v`` the base weather at the episode's first hour; sigma and tau stay those of the
base configuration.
"""
from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from weatherfit.ou import as_config, simulate
from weatherfit.variables import EPW_COLUMNS, HOUR_IN_YEARS, VARIABLES

HOURS_PER_YEAR = 8760
#: Bounds of the phi <-> mu mapping (the paper's bounds table), in VARIABLES order.
LEVEL_LOWER = np.array([v.lower for v in VARIABLES])
LEVEL_UPPER = np.array([v.upper for v in VARIABLES])
#: Range EnergyPlus accepts for dry-bulb and dew point in an EPW, degC.
EPW_TEMPERATURE_RANGE = (-70.0, 70.0)
#: Magnus coefficients over water (Alduchov & Eskridge 1996).
MAGNUS_A, MAGNUS_B = 17.625, 243.04
#: RH floor used only for the dew-point formula (log of 0), %.
DEW_POINT_MIN_RH = 0.5


def noise_draws(seed: int, n_hours: int = HOURS_PER_YEAR) -> np.ndarray:
    """The episode's standard normals, shape (n_hours, 5): a pure function of ``seed``."""
    return np.random.default_rng(np.random.SeedSequence(int(seed))).standard_normal((n_hours, len(VARIABLES)))


def dew_point(temp_air: np.ndarray, relative_humidity: np.ndarray) -> np.ndarray:
    """Dew point (degC) from dry-bulb (degC) and RH (%), Magnus formula over water."""
    rh = np.clip(relative_humidity, DEW_POINT_MIN_RH, 100.0)
    gamma = np.log(rh / 100.0) + MAGNUS_A * temp_air / (MAGNUS_B + temp_air)
    return MAGNUS_B * gamma / (MAGNUS_A - gamma)


def base_at(base: pd.DataFrame, start_hour: int) -> np.ndarray:
    """The five variables of the base weather at hour index ``start_hour`` (0 = Jan 1 01:00)."""
    return base[list(EPW_COLUMNS)].to_numpy(dtype=float)[start_hour % len(base)]


def level_to_config(level: Sequence[float] | np.ndarray, base_config: np.ndarray,
                    first_hour_weather: np.ndarray) -> np.ndarray:
    """The (5, 3) configuration of level phi: (sigma, mu, tau) with mu set by phi.

    Parameters
    ----------
    level : phi in [0, 1]^5, VARIABLES order (values outside are rejected).
    base_config : (5, 3) base configuration; its sigma and tau are kept.
    first_hour_weather : base weather at the episode's first hour (5 values, physical units).
    """
    phi = np.asarray(level, dtype=float)
    if phi.shape != (len(VARIABLES),) or not np.isfinite(phi).all() or (phi < 0).any() or (phi > 1).any():
        raise ValueError(f"a level is 5 values in [0, 1] ({[v.name for v in VARIABLES]}), got {phi.tolist()}")
    cfg = as_config(base_config).copy()
    cfg[:, 1] = LEVEL_LOWER + phi * (LEVEL_UPPER - LEVEL_LOWER) - np.asarray(first_hour_weather, dtype=float)
    return cfg


def config_to_level(config: np.ndarray, first_hour_weather: np.ndarray) -> np.ndarray:
    """The level phi implied by a configuration's mu (inverse of :func:`level_to_config`; not clipped)."""
    cfg = as_config(config)
    return (cfg[:, 1] + np.asarray(first_hour_weather, dtype=float) - LEVEL_LOWER) / (LEVEL_UPPER - LEVEL_LOWER)


def perturb(base: pd.DataFrame, config: np.ndarray | Mapping[str, Sequence[float]], seed: int,
            start_hour: int = 0, *, dt: float = HOUR_IN_YEARS) -> pd.DataFrame:
    """The base weather with OU noise added, clipped to physical ranges (a new frame).

    Parameters
    ----------
    base : ``read_epw`` frame (8760 rows).
    config : (5, 3) (sigma, mu, tau) or Sinergym's ``weather_variability`` dict.
    seed : episode seed; the noise draws depend on it alone.
    start_hour : row index of the episode's first hour; the noise starts there at 0 and
        wraps past the year's end.
    dt : OU time step in years (one hour).

    Returns
    -------
    Frame with the 35 EPW fields; temp_air, relative_humidity, wind_direction, dni,
    wind_speed perturbed and temp_dew recomputed.
    """
    n = len(base)
    if n != HOURS_PER_YEAR:
        raise ValueError(f"base weather must have {HOURS_PER_YEAR} hourly rows, got {n}")
    x = simulate(config, n, noise=noise_draws(seed, n), dt=dt)
    x = np.roll(x, start_hour % n, axis=0)  # x[start_hour] = 0: the noise starts with the episode
    out = base.copy()
    values = {col: base[col].to_numpy(dtype=float) + x[:, k] for k, col in enumerate(EPW_COLUMNS)}
    lo, hi = EPW_TEMPERATURE_RANGE
    values["temp_air"] = np.clip(values["temp_air"], lo, hi)
    values["relative_humidity"] = np.clip(values["relative_humidity"], 0.0, 100.0)
    values["wind_speed"] = np.maximum(values["wind_speed"], 0.0)
    values["wind_direction"] = np.mod(values["wind_direction"], 360.0)
    values["dni"] = np.maximum(values["dni"], 0.0)
    # EPW precision: one decimal for temperatures and wind, integers for RH, direction, radiation.
    rounding = {"temp_air": 1, "relative_humidity": 0, "wind_speed": 1, "wind_direction": 0, "dni": 0}
    for col, digits in rounding.items():
        v = np.round(values[col], digits)
        out[col] = v.astype(np.int64) if digits == 0 else v
    out["wind_direction"] = np.mod(out["wind_direction"].to_numpy(), 360)
    # Shift the file's own dew point by the change the perturbation implies, so hours the
    # noise leaves alone keep their recorded value; never above the dry-bulb.
    t0, rh0 = base["temp_air"].to_numpy(float), base["relative_humidity"].to_numpy(float)
    t1, rh1 = out["temp_air"].to_numpy(float), out["relative_humidity"].to_numpy(float)
    dew = base["temp_dew"].to_numpy(float) + dew_point(t1, rh1) - dew_point(t0, rh0)
    out["temp_dew"] = np.round(np.clip(np.minimum(dew, t1), lo, hi), 1)
    return out


def describe(config: np.ndarray) -> dict[str, Any]:
    """A configuration as ``{variable: [sigma, mu, tau]}`` (JSON friendly)."""
    cfg = as_config(config)
    return {v.name: [float(x) for x in cfg[k]] for k, v in enumerate(VARIABLES)}
