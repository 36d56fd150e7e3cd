"""Per-episode weather: the base EPW plus OU noise from a configuration, and levels.

The noise is the project's forward model (:func:`weatherfit.ou.simulate`) started at
the first hour of the episode (x = 0 there, as in the paper's Sinergym, which rolled the
year to the episode start) and wrapping past Dec 31. Its standard normals are a pure
function of the episode seed (common random numbers: same seed, same draws, whatever
the configuration).

EnergyPlus takes out-of-range weather silently (RH 130 % is used as-is; negative RH is
replaced by the previous hour), so the perturbed values are clipped (:data:`CLIPPINGS`,
chosen per episode by ``clipping``):

* ``"epw-ranges"`` (the 2.1.3 building's default): dry-bulb, RH, wind speed and direct
  normal radiation to the ranges the original code clipped to -- its ``epw_data``
  minimum and maximum over the US TMY3 set (:data:`ORIGINAL_RANGES`) -- with three
  physical fixes kept: wind direction wraps mod 360 (a circular variable; clipping it
  piles the noise up at north), the beam never exceeds the hour's extraterrestrial
  normal radiation (so 0 at night; the base noise, sigma ~340 W/m2, would otherwise put
  1600 W/m2 beams through the atmosphere), and the dew point follows (below).
* ``"bounds-table"`` (the project's before, kept by the Sinergym 3.5.1 building and every
  run made on it): the same fixes with the paper's bounds table as the ranges (dry-bulb
  [-31.05, 60.7] degC, wind speed [0, 23.1] m/s, beam [0, 1033] W/m2) and RH [0, 100] %.
* ``"original"``: the original's as it ran -- all five variables (direction too) clipped
  to :data:`ORIGINAL_RANGES`, no extraterrestrial cap, the dew point left as the file has it.

The dew point is kept consistent (all but ``"original"``): the file's dew point is shifted
by the change of the Magnus dew point (over water, Alduchov & Eskridge 1996) that the
perturbed dry-bulb and RH imply, and capped at the dry-bulb (hours the noise leaves alone
keep their value). Other fields (sky infrared, global and diffuse radiation, pressure)
stay the file's.

A *level* phi in [0, 1]^5 (ActivePLR's environment parameter) sets the OU means:
``mu_v = lo_v + phi_v (hi_v - lo_v) - w_v`` with the paper's bounds ``lo, hi`` and
``w_v`` the base weather at the episode's first hour; sigma and tau stay those of the
base configuration.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from weatherfit.plumbing import atomic
from weatherfit.ou import as_config, simulate
from weatherfit.variables import EPW_COLUMNS, EPW_FIELDS, HOUR_IN_YEARS, HOURS_PER_YEAR, VARIABLES

#: Bounds of the phi <-> mu mapping (the paper's bounds table), in VARIABLES order.
LEVEL_LOWER = np.array([v.lower for v in VARIABLES])
LEVEL_UPPER = np.array([v.upper for v in VARIABLES])
#: Range EnergyPlus accepts for dry-bulb and dew point in an EPW, degC.
EPW_TEMPERATURE_RANGE = (-70.0, 70.0)
#: Clipping of the perturbed series (see the module docstring): dry-bulb, wind speed and
#: direct normal radiation within the bounds table; RH physical; direction wraps mod 360.
CLIP_TEMP_AIR = (VARIABLES[0].lower, VARIABLES[0].upper)
CLIP_WIND_SPEED = (0.0, VARIABLES[4].upper)
CLIP_RELATIVE_HUMIDITY = (0.0, 100.0)
CLIP_DNI = (0.0, VARIABLES[3].upper)
#: The original code's clip ranges: ``weather_min``/``weather_max`` of its ``epw_data``
#: (Demosthen/ActiveRL ``sinergym_wrappers/epw_scraper/US_epw_OU_data.pkl``, loaded in
#: ``sinergym_wrappers/config.py`` line 24, passed as ``weather_bounds`` in
#: ``sinergym_wrappers/sinergym_wrapper.py`` lines 107-108 and 122), read with a restricted
#: unpickler under pandas 1.5.3. VARIABLES order: dry-bulb, RH, direction, beam, wind speed.
ORIGINAL_RANGES: tuple[tuple[float, float], ...] = (
    (-54.9, 65.3), (0.0, 100.0), (0.0, 360.0), (0.0, 1417.0), (0.0, 78.2))
#: Clipping rules of :func:`perturb` (see the module docstring).
CLIPPINGS: tuple[str, ...] = ("epw-ranges", "bounds-table", "original")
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
            start_hour: int = 0, *, dt: float = HOUR_IN_YEARS, clipping: str = "bounds-table") -> pd.DataFrame:
    """The base weather with OU noise added, clipped to physical ranges (a new frame).

    Parameters
    ----------
    base : ``read_epw`` frame (8760 rows).
    config : (5, 3) (sigma, mu, tau) or Sinergym's ``weather_variability`` dict.
    seed : episode seed; the noise draws depend on it alone.
    start_hour : row index of the episode's first hour; the noise starts there at 0 and
        wraps past the year's end.
    dt : OU time step in years (one hour).
    clipping : one of :data:`CLIPPINGS` (default ``"bounds-table"``, the project's before the
        2.1.3 building; the env passes its building's).

    Returns
    -------
    Frame with the 35 EPW fields; temp_air, relative_humidity, wind_direction, dni,
    wind_speed perturbed and temp_dew recomputed (kept with ``clipping="original"``).
    """
    n = len(base)
    if n != HOURS_PER_YEAR:
        raise ValueError(f"base weather must have {HOURS_PER_YEAR} hourly rows, got {n}")
    x = simulate(config, n, noise=noise_draws(seed, n), dt=dt)
    x = np.roll(x, start_hour % n, axis=0)  # x[start_hour] = 0: the noise starts with the episode
    out = base.copy()
    values = {col: base[col].to_numpy(dtype=float) + x[:, k] for k, col in enumerate(EPW_COLUMNS)}
    if clipping not in CLIPPINGS:
        raise ValueError(f"clipping must be one of {CLIPPINGS}, got {clipping!r}")
    if clipping == "bounds-table":
        values["temp_air"] = np.clip(values["temp_air"], *CLIP_TEMP_AIR)
        values["relative_humidity"] = np.clip(values["relative_humidity"], *CLIP_RELATIVE_HUMIDITY)
        values["wind_speed"] = np.clip(values["wind_speed"], *CLIP_WIND_SPEED)
        dni_hi = CLIP_DNI[1]
    else:
        for col, (lo, hi) in zip(EPW_COLUMNS, ORIGINAL_RANGES, strict=True):
            if col != "wind_direction" or clipping == "original":
                values[col] = np.clip(values[col], lo, hi)
        dni_hi = ORIGINAL_RANGES[EPW_COLUMNS.index("dni")][1]
    if clipping != "original":
        values["wind_direction"] = np.mod(values["wind_direction"], 360.0)
        # Beam radiation: at most the range's top and the hour's extraterrestrial normal
        # radiation (0 at night).
        values["dni"] = np.clip(values["dni"], 0.0, np.minimum(dni_hi, base["etrn"].to_numpy(dtype=float)))
    # EPW precision: one decimal for temperatures and wind, integers for RH, direction, radiation.
    rounding = {"temp_air": 1, "relative_humidity": 0, "wind_speed": 1, "wind_direction": 0, "dni": 0}
    for col, digits in rounding.items():
        v = np.round(values[col], digits)
        out[col] = v.astype(np.int64) if digits == 0 else v
    if clipping == "original":
        return out  # the file's dew point, as the original left it
    out["wind_direction"] = np.mod(out["wind_direction"].to_numpy(), 360)
    # Shift the file's own dew point by the change the perturbation implies, so hours the
    # noise leaves alone keep their recorded value; never above the dry-bulb.
    t0, rh0 = base["temp_air"].to_numpy(float), base["relative_humidity"].to_numpy(float)
    t1, rh1 = out["temp_air"].to_numpy(float), out["relative_humidity"].to_numpy(float)
    dew = base["temp_dew"].to_numpy(float) + dew_point(t1, rh1) - dew_point(t0, rh0)
    out["temp_dew"] = np.round(np.clip(np.minimum(dew, t1), *EPW_TEMPERATURE_RANGE), 1)
    return out


#: The fields :func:`perturb` changes, in file order, with how they are written (one decimal
#: for temperatures and wind speed, integers for RH, beam and direction - what
#: ``weatherfit.epw.write_epw`` writes for the frames ``perturb`` returns).
PERTURBED_FIELDS: tuple[tuple[str, str], ...] = (
    ("temp_air", "{:.1f}"), ("temp_dew", "{:.1f}"), ("relative_humidity", "{:d}"), ("dni", "{:d}"),
    ("wind_direction", "{:d}"), ("wind_speed", "{:.1f}"),
)


class EpisodeWeatherWriter:
    """Writes perturbed copies of one base EPW, byte for byte what ``write_epw`` writes, ~10x faster.

    ``write_epw`` formats all 35 fields of 8760 rows through pandas (~0.2 s, most of an
    episode reset's own time); an episode changes six of them. The base rows are formatted
    once, cut around those six, and each episode only formats the six.

    Parameters
    ----------
    base : ``read_epw`` frame of the base file.
    metadata : its ``read_epw`` metadata (header lines, line ending, encoding).
    """

    def __init__(self, base: pd.DataFrame, metadata: dict[str, Any]):
        self.header = list(metadata["header"])
        self.eol = metadata.get("line_ending", "\n")
        self.encoding = metadata.get("encoding", "utf-8")
        body = base.loc[:, list(EPW_FIELDS)].to_csv(header=False, index=False, lineterminator="\n")
        rows = body.split("\n")[:-1]
        cut = [EPW_FIELDS.index(f) for f, _ in PERTURBED_FIELDS]
        if cut != sorted(cut):
            raise ValueError("PERTURBED_FIELDS must be in file order")
        bounds = [-1] + cut + [len(EPW_FIELDS)]
        # pieces[k][row]: the text between perturbed fields k-1 and k (commas included)
        pieces: list[list[str]] = [[] for _ in range(len(cut) + 1)]
        for row in rows:
            parts = row.split(",")
            if len(parts) != len(EPW_FIELDS):
                raise ValueError(f"an EPW row has {len(parts)} fields, not {len(EPW_FIELDS)}: {row[:60]!r}")
            for k in range(len(cut) + 1):
                lo, hi = bounds[k] + 1, bounds[k + 1]
                text = ",".join(parts[lo:hi])
                pieces[k].append(("," if k else "") + text + ("," if k < len(cut) and hi > lo else ""))
        self._pieces = pieces
        # "{0}{7:.1f}{1}{8:.1f}{2}...": piece 0, value 0, piece 1, ... (pieces come first in
        # the arguments, then the values)
        n = len(PERTURBED_FIELDS)
        self._template = "{0}" + "".join("{" + str(n + 1 + k) + fmt[1:] + "{" + str(k + 1) + "}"
                                         for k, (_, fmt) in enumerate(PERTURBED_FIELDS))
        self.n_rows = len(rows)

    def write(self, data: pd.DataFrame, path: str | os.PathLike) -> Path:
        """Write ``data`` (a :func:`perturb` frame of the same base) as an EPW, atomically."""
        if len(data) != self.n_rows:
            raise ValueError(f"data has {len(data)} rows, the base {self.n_rows}")
        cols = []
        for field, fmt in PERTURBED_FIELDS:
            values = data[field].to_numpy()
            cols.append(values.astype(np.int64).tolist() if fmt == "{:d}" else values.astype(float).tolist())
        fmt = self._template.format
        lines = [fmt(*parts) for parts in zip(*self._pieces, *cols, strict=False)]
        content = self.eol.join(self.header + lines) + self.eol
        return atomic.write_bytes(Path(path), content.encode(self.encoding))
