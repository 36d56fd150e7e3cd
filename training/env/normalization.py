"""Min-max normalisation of the environment's raw observation to [0, 1].

The environment returns raw physical values (contract); the agent side maps each entry
through a *fixed* physical range and clips, as the original code did with Sinergym's
ranges. Fixed ranges (not running statistics) matter here: the level φ is defined as the
normalised weather part of the first observation, so the map must not drift in training.

* The five outdoor weather entries use the paper's bounds table
  (:data:`weatherfit.variables.VARIABLES` ``lower``/``upper``), so φ = 0 and φ = 1 are the
  bounds of level generation.
* Every other entry uses :data:`OTHER_RANGES` (keyed by the environment's observation
  name; each range is justified beside it), or, for a name not in the table, the
  environment's own finite ``observation_space`` bounds.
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
    """

    names: tuple[str, ...]
    low: np.ndarray
    high: np.ndarray
    weather_index: tuple[int, ...]

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """Raw physical observation(s), shape (..., n) -> clipped [0, 1] float32."""
        x = (np.asarray(obs, dtype=np.float64) - self.low) / (self.high - self.low)
        return np.clip(x, 0.0, 1.0).astype(np.float32)

    def normalize_entry(self, index: int, value: float) -> float:
        """One raw entry -> its clipped [0, 1] value."""
        x = (float(value) - self.low[index]) / (self.high[index] - self.low[index])
        return float(np.clip(x, 0.0, 1.0))

    def phi(self, normalized_obs: np.ndarray) -> np.ndarray:
        """The level φ: the weather part of a normalised observation, shape (..., 5)."""
        return np.asarray(normalized_obs)[..., list(self.weather_index)]

    def to_dict(self) -> dict:
        """JSON-able description (recorded in run.json)."""
        return {"names": list(self.names), "low": self.low.tolist(), "high": self.high.tolist(),
                "weather_index": list(self.weather_index)}

    @classmethod
    def from_dict(cls, d: Mapping) -> ObservationNormalizer:
        """Inverse of :meth:`to_dict`."""
        return cls(tuple(d["names"]), np.asarray(d["low"], float), np.asarray(d["high"], float),
                   tuple(int(i) for i in d["weather_index"]))


def build_normalizer(names: Sequence[str], space: gym.spaces.Box | None = None,
                     ranges: Mapping[str, tuple[float, float]] | None = None
                     ) -> ObservationNormalizer:
    """Normaliser for an environment's observation names.

    Parameters
    ----------
    names : ``env.observation_names``.
    space : the raw observation Box; its finite bounds are the fallback range for a
        name in neither the weather table nor :data:`OTHER_RANGES`.
    ranges : overrides by name (physical units).

    Returns
    -------
    ObservationNormalizer. Raises ``ValueError`` naming the entry when a range is
    unknown or empty, or when a weather variable is missing or duplicated.
    """
    table = dict(OTHER_RANGES)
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
    return ObservationNormalizer(tuple(names), low, high,
                                 tuple(found[v.name] for v in VARIABLES))


class NormalizeObservation(gym.ObservationWrapper):
    """Gymnasium wrapper: raw observation -> fixed-range [0, 1] observation.

    Parameters
    ----------
    env : an environment with ``observation_names`` (e.g. ``BuildingEnv``).
    normalizer : defaults to :func:`build_normalizer` on the env's names and space.
    """

    def __init__(self, env: gym.Env, normalizer: ObservationNormalizer | None = None) -> None:
        super().__init__(env)
        names = tuple(env.unwrapped.observation_names)
        # The env's building-specific ranges (e.g. the observed zone's design occupancy).
        ranges = getattr(env.unwrapped, "observation_ranges", None)
        self.normalizer = normalizer or build_normalizer(names, env.observation_space, ranges)
        if tuple(self.normalizer.names) != names:
            raise ValueError(f"normaliser names {self.normalizer.names} differ from the env's {names}")
        self.observation_space = gym.spaces.Box(0.0, 1.0, (len(names),), dtype=np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        """Normalise one observation."""
        return self.normalizer.normalize(observation)
