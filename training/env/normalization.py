"""Min-max normalisation of the environment's raw observation to [0, 1].

The environment returns raw physical values (contract); the agent side maps each entry
through a *fixed* physical range and clips, as the original code did with Sinergym's
ranges. Fixed ranges (not running statistics) matter here: the level φ is defined as the
normalised weather part of the first observation, so the map must not drift in training.

* The five outdoor weather entries use the paper's bounds table
  (:data:`weatherfit.variables.VARIABLES` ``lower``/``upper``), so φ = 0 and φ = 1 are the
  bounds of level generation.
* Every other entry uses the ranges of the run's normalisation (:data:`NORMALIZATIONS`):
  ``"sinergym-2.1.3"`` (new runs on the 2.1.3 5Zone, the original's): Sinergym 2.1.3's
  ``RANGES_5ZONE`` (:data:`SINERGYM_213_RANGES`), with the year the original observed in
  place of the day of week (a constant in a TMY run: entry 3 is fixed at 1991's
  normalised value, :data:`SINERGYM_213_FIXED`); ``"weatherfit"`` (every run made before,
  and the default of the other buildings): :data:`OTHER_RANGES`, each range justified
  beside it. A name in neither falls back to the environment's own finite
  ``observation_space`` bounds. run.json records the normaliser (``normalizer``); a run
  without the name in its config used ``"weatherfit"``.
"""
from __future__ import annotations

from dataclasses import dataclass
from collections.abc import Mapping, Sequence

import gymnasium as gym
import numpy as np

from weatherfit.variables import VARIABLES

#: Observation names that denote each weather variable (besides its ``name`` and
#: ``epw_field``), lower-case. ``diffuse_solar`` is deliberately not one: the level's
#: solar entry is the direct (normal) radiation.
WEATHER_ALIASES: dict[str, tuple[str, ...]] = {
    "drybulb": ("outdoor_temp", "outdoor_temperature"),
    "relhum": ("outdoor_rh", "outdoor_humidity", "outdoor_relative_humidity"),
    "winddir": ("wind_dir",),
    "dirnorrad": ("direct_solar", "direct_solar_radiation"),
    "windspd": ("wind_spd",),
}

#: Physical ranges of the non-weather entries of ``BuildingEnv``'s observation, by name
#: (the env's ``observation_ranges`` override them per building). Why each range:
OTHER_RANGES: dict[str, tuple[float, float]] = {
    # Calendar: the natural ranges of the fields (hour 0-23, day of week 1-7).
    "month": (1.0, 12.0),
    "day": (1.0, 31.0),
    "hour": (0.0, 23.0),
    "day_of_week": (1.0, 7.0),
    # Diffuse horizontal radiation: on the same scale as the level's direct radiation
    # (the paper's bound, 1033 W/m2); it physically stays well below that.
    "diffuse_solar": (0.0, 1033.0),
    # Setpoints: exactly the action mapping's ranges (contract).
    "heating_setpoint": (15.0, 22.5),
    "cooling_setpoint": (22.5, 30.0),
    # Zone air, radiant and people air temperatures: a conditioned office stays within
    # 5-40 degC even with the HVAC off in Tucson's extremes; beyond is clipped.
    "zone_temp": (5.0, 40.0),
    "zone_mrt": (5.0, 40.0),
    "people_air_temp": (5.0, 40.0),
    # Relative humidity and PPD are percentages by definition.
    "zone_rh": (0.0, 100.0),
    "ppd": (0.0, 100.0),
    # Clothing insulation: 0 to 2 clo (heavy winter clothing, ASHRAE 55 tables).
    "clothing": (0.0, 2.0),
    # Occupants: the small office's design density (5.38 m2/person over 511 m2) gives
    # ~ 31 people at peak; 50 leaves headroom without squashing the range. (The 5Zone's
    # env gives SPACE1-1's design count, 11, instead.)
    "occupants": (0.0, 50.0),
    # HVAC electric power: the small office's five packaged units' peak cooling plus
    # fans, and the 5Zone's DX coil, fan and electric reheat, stay below ~ 30 kW in
    # the hottest climates; beyond is clipped.
    "hvac_power": (0.0, 30000.0),
}


#: Sinergym 2.1.3's ``RANGES_5ZONE`` (sinergym-2.1.3 sdist, ``sinergym/utils/constants.py``
#: lines 26-59) for the non-weather entries, by this env's observation names. The weather
#: entries keep the paper's bounds table, which is ``RANGES_5ZONE``'s to 0.03 degC, except
#: wind direction (357.5 deg there, 360 here: <= 0.7 % of the range), so that phi = 0 and
#: phi = 1 stay the bounds of level generation.
SINERGYM_213_RANGES: dict[str, tuple[float, float]] = {
    "month": (1.0, 12.0),
    "day": (1.0, 31.0),
    "hour": (0.0, 23.0),
    "diffuse_solar": (0.0, 588.0),
    "heating_setpoint": (15.0, 22.49999046325684),
    "cooling_setpoint": (21.0, 30.0),
    "zone_temp": (15.22565264653451, 30.00826655379267),
    "zone_mrt": (0.0, 35.98853496778508),
    "zone_rh": (3.287277410867238, 87.60662171287048),
    "clothing": (0.0, 1.0),
    "ppd": (0.0, 98.37141259444684),
    "occupants": (0.0, 11.0),
    "people_air_temp": (0.0, 30.00826655379267),
    "hvac_power": (173.6583692738386, 32595.57259261767),
}
#: Sinergym 2.1.3 observed the simulation year (1991, its ``YEAR`` and the model's RunPeriod)
#: normalised on ``RANGES_5ZONE['year'] = [1, 2022]``, where this env observes the day of week.
SINERGYM_213_YEAR, SINERGYM_213_YEAR_RANGE = 1991, (1.0, 2022.0)
_YEAR_LO, _YEAR_HI = SINERGYM_213_YEAR_RANGE
SINERGYM_213_FIXED: dict[str, float] = {"day_of_week": (SINERGYM_213_YEAR - _YEAR_LO) / (_YEAR_HI - _YEAR_LO)}
#: Named normalisations: the non-weather ranges and the fixed entries of each.
NORMALIZATIONS: dict[str, tuple[dict[str, tuple[float, float]], dict[str, float]]] = {
    "weatherfit": (OTHER_RANGES, {}),
    "sinergym-2.1.3": (SINERGYM_213_RANGES, SINERGYM_213_FIXED),
}
#: What a run whose config names no normalisation used.
LEGACY_NORMALIZATION = "weatherfit"


def weather_name_of(obs_name: str) -> str | None:
    """The weather variable (``VARIABLES`` name) an observation name denotes, if any."""
    key = obs_name.lower()
    for v in VARIABLES:
        if key in (v.name, v.epw_field) or key in WEATHER_ALIASES.get(v.name, ()):
            return v.name
    return None


@dataclass(frozen=True)
class ObservationNormalizer:
    """Fixed min-max map of raw observations to [0, 1].

    Attributes
    ----------
    names : observation entry names (the environment's order).
    low, high : physical range of each entry (``high > low``).
    weather_index : positions of the five weather entries, in ``VARIABLES`` order.
    fixed : per entry, the normalised value it always takes (NaN: none); None when no
        entry is fixed.
    """

    names: tuple[str, ...]
    low: np.ndarray
    high: np.ndarray
    weather_index: tuple[int, ...]
    fixed: np.ndarray | None = None

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """Raw physical observation(s), shape (..., n) -> clipped [0, 1] float32."""
        x = np.clip((np.asarray(obs, dtype=np.float64) - self.low) / (self.high - self.low), 0.0, 1.0)
        if self.fixed is not None:
            x = np.where(np.isnan(self.fixed), x, self.fixed)
        return x.astype(np.float32)

    def normalize_entry(self, index: int, value: float) -> float:
        """One raw entry -> its clipped [0, 1] value."""
        if self.fixed is not None and not np.isnan(self.fixed[index]):
            return float(self.fixed[index])
        x = (float(value) - self.low[index]) / (self.high[index] - self.low[index])
        return float(np.clip(x, 0.0, 1.0))

    def phi(self, normalized_obs: np.ndarray) -> np.ndarray:
        """The level φ: the weather part of a normalised observation, shape (..., 5)."""
        return np.asarray(normalized_obs)[..., list(self.weather_index)]

    def to_dict(self) -> dict:
        """JSON-able description (recorded in run.json)."""
        d = {"names": list(self.names), "low": self.low.tolist(), "high": self.high.tolist(),
             "weather_index": list(self.weather_index)}
        if self.fixed is not None:
            d["fixed"] = [None if np.isnan(v) else float(v) for v in self.fixed]
        return d

    @classmethod
    def from_dict(cls, d: Mapping) -> ObservationNormalizer:
        """Inverse of :meth:`to_dict`."""
        fixed = d.get("fixed")
        return cls(tuple(d["names"]), np.asarray(d["low"], float), np.asarray(d["high"], float),
                   tuple(int(i) for i in d["weather_index"]),
                   None if fixed is None else np.array([np.nan if v is None else v for v in fixed], float))


def build_normalizer(names: Sequence[str], space: gym.spaces.Box | None = None,
                     ranges: Mapping[str, tuple[float, float]] | None = None,
                     normalization: str = LEGACY_NORMALIZATION) -> ObservationNormalizer:
    """Normaliser for an environment's observation names.

    Parameters
    ----------
    names : ``env.observation_names``.
    space : the raw observation Box; its finite bounds are the fallback range for a
        name in neither the weather table nor the normalisation's ranges.
    ranges : overrides by name (physical units).
    normalization : a :data:`NORMALIZATIONS` name (its ranges and fixed entries).

    Returns
    -------
    ObservationNormalizer. Raises ``ValueError`` naming the entry when a range is
    unknown or empty, or when a weather variable is missing or duplicated.
    """
    if normalization not in NORMALIZATIONS:
        raise ValueError(f"normalization must be one of {sorted(NORMALIZATIONS)}, got {normalization!r}")
    base_ranges, fixed_by_name = NORMALIZATIONS[normalization]
    table = dict(OTHER_RANGES)
    table.update(base_ranges)
    table.update({k.lower(): v for k, v in (ranges or {}).items()})
    bounds = {v.name: (v.lower, v.upper) for v in VARIABLES}
    low, high = np.empty(len(names)), np.empty(len(names))
    found: dict[str, int] = {}
    for i, name in enumerate(names):
        wname = weather_name_of(name)
        if wname is not None and name.lower() not in (ranges or {}):
            if wname in found:
                raise ValueError(f"observation entries {names[found[wname]]!r} and {name!r} "
                                 f"both denote weather variable {wname!r}")
            found[wname] = i
            low[i], high[i] = bounds[wname]
        elif name.lower() in table:
            low[i], high[i] = table[name.lower()]
        elif space is not None and np.isfinite(space.low[i]) and np.isfinite(space.high[i]):
            low[i], high[i] = float(space.low[i]), float(space.high[i])
        else:
            raise ValueError(f"no physical range for observation entry {i} {name!r}: add it to "
                             "training.env.normalization.OTHER_RANGES or pass ranges={name: (lo, hi)}")
        if not high[i] > low[i]:
            raise ValueError(f"empty range [{low[i]}, {high[i]}] for observation entry {name!r}")
    missing = [v.name for v in VARIABLES if v.name not in found]
    if missing:
        raise ValueError(f"observation has no entry for weather variable(s) {missing}; names were "
                         f"{list(names)}")
    fixed = None
    if fixed_by_name:
        fixed = np.array([fixed_by_name.get(n.lower(), np.nan) for n in names], float)
        if np.isnan(fixed).all():
            fixed = None
    return ObservationNormalizer(tuple(names), low, high,
                                 tuple(found[v.name] for v in VARIABLES), fixed)


class NormalizeObservation(gym.ObservationWrapper):
    """Gymnasium wrapper: raw observation -> fixed-range [0, 1] observation.

    Parameters
    ----------
    env : an environment with ``observation_names`` (e.g. ``BuildingEnv``).
    normalizer : defaults to :func:`build_normalizer` on the env's names and space.
    normalization : the :data:`NORMALIZATIONS` name for that default; None = the env's
        building's (``Building.normalization``), else ``"weatherfit"``.
    """

    def __init__(self, env: gym.Env, normalizer: ObservationNormalizer | None = None,
                 normalization: str | None = None) -> None:
        super().__init__(env)
        names = tuple(env.unwrapped.observation_names)
        if normalizer is None:
            if normalization is None:
                building = getattr(env.unwrapped, "building", None)
                normalization = getattr(building, "normalization", LEGACY_NORMALIZATION)
            # The env's building-specific ranges (e.g. the observed zone's design occupancy).
            ranges = getattr(env.unwrapped, "observation_ranges", None)
            normalizer = build_normalizer(names, env.observation_space, ranges, normalization)
        self.normalizer = normalizer
        if tuple(self.normalizer.names) != names:
            raise ValueError(f"normaliser names {self.normalizer.names} differ from the env's {names}")
        self.observation_space = gym.spaces.Box(0.0, 1.0, (len(names),), dtype=np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        """Normalise one observation."""
        return self.normalizer.normalize(observation)
