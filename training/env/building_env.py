"""``BuildingEnv``: a Gymnasium environment on the real EnergyPlus engine.

The building is one of :data:`training.env.building.BUILDINGS` (default ``"5zone"``,
Sinergym 2.1.3's 5ZoneAutoDXVAV, the paper's; ``"5zone-sinergym3.5.1"`` Sinergym 3.5.1's, with
its outdoor air cut; ``"small_office"`` the DOE small office), sized
for the base weather (Tucson); each episode runs EnergyPlus on the base EPW (or
``weather_path``) plus OU noise drawn from the reset seed (:mod:`training.env.weather`).

Observation: ``Box`` of 20 raw physical values (:data:`OBSERVATION_NAMES`,
:data:`OBSERVATION_UNITS`): the calendar, then the 16 variables of Sinergym 2.1.3's 5Zone
environment (the original code's). Zone entries describe the building's observed zones
(:attr:`training.env.building.Building.observed_zones`: SPACE1-1 for the 5Zone, as in the
original; the floor-area mean of all five zones for the small office), PPD is weighted by
occupants, the occupant count is summed.

====  ==================  =========  ==========================================
idx   name                unit       source
====  ==================  =========  ==========================================
0     month               1-12       calendar of the hour just simulated
1     day                 1-31
2     hour                0-23       hour of day (0 = 00:00-01:00)
3     day_of_week         1-7        1 = Sunday (the weather file's, or 1991's
                                     for the 2.1.3 5Zone; in place of Sinergym's
                                     year, constant in TMY)
4     outdoor_temp        degC       Site Outdoor Air Drybulb Temperature
5     outdoor_rh          %          Site Outdoor Air Relative Humidity
6     wind_speed          m/s        Site Wind Speed
7     wind_direction      deg        Site Wind Direction
8     diffuse_solar       W/m2       Site Diffuse Solar Radiation Rate per Area
9     direct_solar        W/m2       Site Direct Solar Radiation Rate per Area
10    heating_setpoint    degC       Zone Thermostat Heating Setpoint Temperature
11    cooling_setpoint    degC       Zone Thermostat Cooling Setpoint Temperature
12    zone_temp           degC       Zone Air Temperature
13    zone_mrt            degC       Zone Thermal Comfort Mean Radiant Temperature
14    zone_rh             %          Zone Air Relative Humidity
15    clothing            clo        Zone Thermal Comfort Clothing Value
16    ppd                 %          Zone Thermal Comfort Fanger Model PPD
17    occupants           people     Zone People Occupant Count
18    people_air_temp     degC       People Air Temperature
19    hvac_power          W          HVAC electric power (see ``power_source``)
====  ==================  =========  ==========================================

At 4 time steps per hour the observation is the state at the end of the hour (last
sub-step); ``hvac_power`` is the hour mean with ``reward_aggregation="mean"`` and the
last sub-step's with ``"last"`` (the original's convention: observation and reward of the
last sub-step). The reset observation is the state at the end of EnergyPlus' warm-up
(the state the first hour starts from), dated the hour before the episode's first hour;
EnergyPlus computes no comfort model and no meters during warm-up, so ``clothing``,
``ppd``, ``people_air_temp`` and ``hvac_power`` may read 0 in it. Every one of the
``days * 24`` steps then controls one real simulated hour.

Action: ``Box(-1, 1, (2,))`` mapped linearly to heating [15, 22.5] degC and cooling
[22.5, 30] degC for all conditioned zones (``Zone Temperature Control`` actuators); with
``raw_setpoints=True`` the action is the two setpoints in degC (clamped to 5..40). A
:class:`Setpoints` action is sent to EnergyPlus as is, whatever the mode (the RBC's:
Sinergym's RBC5Zone sends raw setpoints, e.g. (0, 50) degC to switch the HVAC off).
Heating is always clamped to <= cooling (EnergyPlus dies on heating > cooling). The
agent acts hourly; at 4 time steps per hour an action is held for 4 time steps.

Reward (:class:`training.env.reward.Reward`, the paper's): energy term + comfort term, the
comfort term on the observed zones' PPD and occupancy (``comfort="building"``: the
occupant-weighted PPD of every conditioned zone and the building's occupants); at 4
steps per hour the hourly reward is the mean of the sub-step rewards
(``reward_aggregation="mean"``) or the last one (``"last"``, the original's).

``step`` info keys: ``power_w`` (HVAC electric W, hour mean), ``ppd`` (%),
``occupants`` (count), ``energy_term``, ``comfort_term`` (reward = their sum),
``comfort_violation`` (the hour carries a comfort penalty: occupied and PPD > 20),
``month``, ``day``, ``hour``, ``day_of_week``, ``heating_setpoint``,
``cooling_setpoint`` (applied, degC), ``zone_temp``, ``outdoor_temp`` (degC), ``step``;
at the last hour also ``energyplus_warnings`` (excerpt of the Severe messages the run
tolerated, :data:`training.env.simulation.TOLERATED_SEVERE`, or None).
``ppd``/``occupants``/terms are those of the reward, aggregated like it. ``reset`` info
keys: ``level`` (phi used or implied), ``config`` ((5, 3) array), ``seed`` (episode
seed), ``start_day``, ``episode_days``, ``weather_path``, ``run_dir``, ``power_source``,
``building``.

An episode ends by time limit: ``truncated=True`` at its last hour (never ``terminated``).
Failures raise :class:`EnergyPlusError` (``run_dir``, ``err_excerpt``); the run folder
of a failed episode is kept, others are removed unless ``keep_run_dir``.
"""
from __future__ import annotations

import itertools
import math
import os
import shutil
import tempfile
import uuid
from pathlib import Path
from typing import Any, NamedTuple
from collections.abc import Callable, Mapping, Sequence

import gymnasium as gym
import numpy as np

from training.env.building import (DEFAULT_BUILDING, Building, day_of_year_to_date, design_conditions,
                                   get_building, load_model, model_json, people_by_zone, prepare_model,
                                   write_model)
from training.env.reward import POWER_SOURCES, Reward
from training.env.simulation import Actuator, EnergyPlusError, Sensor, Simulation
from training.env.weather import (CLIPPINGS, EpisodeWeatherWriter, base_at, config_to_level, level_to_config,
                                  perturb)
from weatherfit.epw import read_epw
from weatherfit.fidelities import FIDELITIES
from weatherfit.ou import as_config
from weatherfit.scenarios import base_config
from weatherfit.variables import DAYS_PER_YEAR, HOURS_PER_DAY

__all__ = ["BuildingEnv", "EnergyPlusError", "Setpoints", "setpoints_to_action", "action_to_setpoints",
           "OBSERVATION_NAMES", "OBSERVATION_UNITS", "OBSERVATION_LOW", "OBSERVATION_HIGH"]

HEATING_RANGE = (15.0, 22.5)
COOLING_RANGE = (22.5, 30.0)
#: Setpoint limits in ``raw_setpoints`` mode, degC.
RAW_SETPOINT_RANGE = (5.0, 40.0)
#: Parsed weather files kept per env (the base one plus a few scenario files).
WEATHER_CACHE_SIZE = 4
#: Prepared episode models kept as epJSON bytes (one per distinct start day and length).
MODEL_CACHE_SIZE = 16
#: Stream id of the start-day draw (kept apart from the weather-noise stream).
START_DAY_STREAM = 1

OBSERVATION_NAMES: tuple[str, ...] = (
    "month", "day", "hour", "day_of_week", "outdoor_temp", "outdoor_rh", "wind_speed",
    "wind_direction", "diffuse_solar", "direct_solar", "heating_setpoint", "cooling_setpoint",
    "zone_temp", "zone_mrt", "zone_rh", "clothing", "ppd", "occupants", "people_air_temp", "hvac_power",
)
OBSERVATION_UNITS: tuple[str, ...] = (
    "month", "day", "h", "day (1=Sunday)", "degC", "%", "m/s", "deg", "W/m2", "W/m2", "degC", "degC",
    "degC", "degC", "%", "clo", "%", "people", "degC", "W",
)
#: Nominal bounds of the observation Box (the weather is clipped to the outdoor ones).
OBSERVATION_LOW = np.array([1, 1, 0, 1, -70, 0, 0, 0, 0, 0, 0, 0, -70, -70, 0, 0, 0, 0, -70, 0], dtype=np.float32)
OBSERVATION_HIGH = np.array([12, 31, 23, 7, 70, 100, 40, 360, 1500, 1500, 50, 50, 100, 100, 100, 3, 100,
                             200, 100, 2e5], dtype=np.float32)

SITE_VARIABLES: tuple[str, ...] = (
    "Site Outdoor Air Drybulb Temperature", "Site Outdoor Air Relative Humidity", "Site Wind Speed",
    "Site Wind Direction", "Site Diffuse Solar Radiation Rate per Area",
    "Site Direct Solar Radiation Rate per Area",
)
#: Keyed by zone, read for each zone the observation or the reward needs.
ZONE_VARIABLES: tuple[str, ...] = (
    "Zone Air Temperature", "Zone Air Relative Humidity", "Zone People Occupant Count",
    "Zone Thermostat Heating Setpoint Temperature", "Zone Thermostat Cooling Setpoint Temperature",
)
#: Keyed by the zone's People object.
PEOPLE_VARIABLES: tuple[str, ...] = (
    "Zone Thermal Comfort Mean Radiant Temperature", "Zone Thermal Comfort Clothing Value",
    "Zone Thermal Comfort Fanger Model PPD", "People Air Temperature",
)
HVAC_METER = "Electricity:HVAC"
FACILITY_HVAC_VARIABLE = ("Facility Total HVAC Electricity Demand Rate", "Whole Building")
#: Scopes of the reward's comfort term: the observed zones, or every conditioned zone.
COMFORT_SCOPES = ("zone", "building")

# Columns of the per-sub-step aggregate (readings @ mix): the six site values, then the
# observed zones' means and sums, the power, and the comfort zones' occupants and area-mean PPD.
(_A_HEAT, _A_COOL, _A_TEMP, _A_MRT, _A_RH, _A_CLO, _A_PPD_AREA, _A_OCC, _A_PAT, _A_POWER,
 _A_C_OCC, _A_C_PPD_AREA) = range(6, 18)
_N_AGG = 18
#: Observation entries 4..18 taken from the last sub-step's aggregate (PPD column holds
#: the occupant-weighted PPD by then).
_OBS_FROM_AGG = np.array([0, 1, 2, 3, 4, 5, _A_HEAT, _A_COOL, _A_TEMP, _A_MRT, _A_RH, _A_CLO,
                          _A_PPD_AREA, _A_OCC, _A_PAT])

_episode_counter = itertools.count()


class Setpoints(NamedTuple):
    """An action given as setpoints in degC, sent to EnergyPlus unclamped (heating <= cooling kept).

    The rule-based controller's actions: Sinergym's RBC5Zone sends its setpoints as they
    are, outside the agent's ranges (e.g. heating 26 degC in summer, (0, 50) degC off).
    """

    heating: float
    cooling: float


def setpoints_to_action(heating: float, cooling: float) -> np.ndarray:
    """The action in [-1, 1]^2 for heating/cooling setpoints in degC (clipped to their ranges)."""
    h = np.clip((heating - HEATING_RANGE[0]) / (HEATING_RANGE[1] - HEATING_RANGE[0]), 0.0, 1.0)
    c = np.clip((cooling - COOLING_RANGE[0]) / (COOLING_RANGE[1] - COOLING_RANGE[0]), 0.0, 1.0)
    return np.array([2 * h - 1, 2 * c - 1], dtype=np.float32)


def action_to_setpoints(action: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """Heating and cooling setpoints (degC) of an action in [-1, 1]^2 (clipped), heating <= cooling."""
    a0, a1 = min(max(float(action[0]), -1.0), 1.0), min(max(float(action[1]), -1.0), 1.0)
    heating = HEATING_RANGE[0] + (a0 + 1) / 2 * (HEATING_RANGE[1] - HEATING_RANGE[0])
    cooling = COOLING_RANGE[0] + (a1 + 1) / 2 * (COOLING_RANGE[1] - COOLING_RANGE[0])
    return min(heating, cooling), cooling


def design_ranges(model: dict[str, Any], zones: Sequence[str]) -> dict[str, tuple[float, float]]:
    """Building-specific observation ranges for the normaliser, from the model.

    ``occupants``: 0 to the design number of people in ``zones`` when every one of their
    ``People`` objects gives a count (SPACE1-1 of the 5Zone: 11); otherwise nothing (the
    normaliser's default range applies).
    """
    total = 0.0
    for obj in model.get("People", {}).values():
        if obj.get("zone_or_zonelist_or_space_or_spacelist_name") not in zones:
            continue
        if obj.get("number_of_people_calculation_method") != "People" or "number_of_people" not in obj:
            return {}
        total += float(obj["number_of_people"])
    return {"occupants": (0.0, total)} if total > 0 else {}


class BuildingEnv(gym.Env):
    """A building on EnergyPlus with OU weather per episode (see the module docstring).

    Parameters
    ----------
    weather_path : EPW perturbed each episode; ``None`` = the base EPW (Tucson).
    config : (5, 3) OU configuration or Sinergym ``weather_variability`` dict; ``None`` =
        the base configuration.
    timesteps_per_hour : EnergyPlus time steps per hour, 1 or 4 (the agent acts hourly).
    reward_aggregation : ``"mean"`` or ``"last"`` of the sub-step rewards.
    episode_days : ``None`` = a full year (8760 steps), else the window length in days.
    start_day : day of year 1..365 of the episode start; ``None`` = Jan 1 for a full year,
        a random day from the reset seed for windows.
    level_provider : callable returning a level phi, used at reset when ``options`` give
        neither ``config`` nor ``level``.
    keep_run_dir : keep each episode's run folder (model, weather, EnergyPlus output).
    run_root : parent of the run folders; ``None`` = the system temp folder.
    reward : reward weights.
    power_source : ``"facility"`` (Facility Total HVAC Electricity Demand Rate, the paper's),
        ``"meter"`` (Electricity:HVAC over the time step) or ``None`` = the building's default
        (5Zone: facility; small office: meter, its facility rate holds a water heater).
    raw_setpoints : actions are (heating, cooling) in degC instead of [-1, 1].
    base_weather_path : EPW whose design conditions size the HVAC (``None`` = the base EPW).
    building : a :data:`training.env.building.BUILDINGS` key (default ``"5zone"``, the
        paper's), the path of an own building's config (``.json``) or a
        :class:`~training.env.building.Building` (``Building.from_config(...)``).
    comfort : ``"zone"`` (the observed zones' PPD and occupants, the paper's) or
        ``"building"`` (occupant-weighted PPD of every conditioned zone).
    weather_clipping : clipping of the perturbed weather (``training.env.weather.CLIPPINGS``);
        ``None`` = the building's (2.1.3 5Zone: ``"epw-ranges"``; the 3.5.1 5Zone and the small
        office: ``"bounds-table"``, as every run made on them).
    """

    metadata = {"render_modes": []}

    def __init__(self, weather_path: str | os.PathLike | None = None,
                 config: np.ndarray | Mapping[str, Sequence[float]] | None = None,
                 timesteps_per_hour: int = 1, reward_aggregation: str = "mean",
                 episode_days: int | None = None, start_day: int | None = None,
                 level_provider: Callable[[], Sequence[float]] | None = None,
                 keep_run_dir: bool = False, run_root: str | os.PathLike | None = None, *,
                 reward: Reward | None = None, power_source: str | None = None,
                 raw_setpoints: bool = False, base_weather_path: str | os.PathLike | None = None,
                 building: str | Building = DEFAULT_BUILDING, comfort: str = "zone",
                 weather_clipping: str | None = None):
        super().__init__()
        self.building = get_building(building)
        self.weather_clipping = weather_clipping or self.building.weather_clipping
        if self.weather_clipping not in CLIPPINGS:
            raise ValueError(f"weather_clipping must be one of {CLIPPINGS}, got {weather_clipping!r}")
        if power_source is None:
            power_source = self.building.power_source
        if comfort not in COMFORT_SCOPES:
            raise ValueError(f"comfort must be one of {COMFORT_SCOPES}, got {comfort!r}")
        if timesteps_per_hour not in FIDELITIES.values():
            raise ValueError(f"timesteps_per_hour must be {' or '.join(map(str, FIDELITIES.values()))}, "
                             f"got {timesteps_per_hour}")
        if reward_aggregation not in ("mean", "last"):
            raise ValueError(f"reward_aggregation must be 'mean' or 'last', got {reward_aggregation!r}")
        if power_source not in POWER_SOURCES:
            raise ValueError(f"power_source must be one of {POWER_SOURCES}, got {power_source!r}")
        if episode_days is not None and not 1 <= int(episode_days) <= DAYS_PER_YEAR:
            raise ValueError(f"episode_days must be 1..365 or None, got {episode_days}")
        if start_day is not None and not 1 <= int(start_day) <= DAYS_PER_YEAR:
            raise ValueError(f"start_day must be a day of year 1..365, got {start_day}")
        self.weather_path = Path(weather_path) if weather_path is not None else None
        self.config = as_config(config) if config is not None else None
        self.timesteps_per_hour = int(timesteps_per_hour)
        self.reward_aggregation = reward_aggregation
        self.episode_days = int(episode_days) if episode_days is not None else None
        self.start_day = int(start_day) if start_day is not None else None
        self.level_provider = level_provider
        self.keep_run_dir = bool(keep_run_dir)
        self.run_root = Path(run_root) if run_root is not None else Path(tempfile.gettempdir()) / "weatherfit-runs"
        self.reward = reward or Reward()
        self.power_source = power_source
        self.comfort = comfort
        b = self.building
        #: Zones whose values are read: the observed ones first, then (comfort="building") the rest.
        self.sensed_zones = b.observed_zones + tuple(
            z for z in (b.zones if comfort == "building" else ()) if z not in b.observed_zones)
        self.raw_setpoints = bool(raw_setpoints)
        self._base_weather_path = Path(base_weather_path) if base_weather_path is not None else None

        self.observation_names = OBSERVATION_NAMES
        self.observation_units = OBSERVATION_UNITS
        self.observation_space = gym.spaces.Box(OBSERVATION_LOW, OBSERVATION_HIGH, dtype=np.float32)

        if self.raw_setpoints:
            lo, hi = RAW_SETPOINT_RANGE
            self.action_space = gym.spaces.Box(np.float32(lo), np.float32(hi), shape=(2,), dtype=np.float32)
        else:
            self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

        self._weather_cache: dict[Path, tuple[Any, dict[str, Any]]] = {}
        self._writers: dict[Path, EpisodeWeatherWriter] = {}
        self._model_base: dict[str, Any] | None = None
        #: Episode models as epJSON bytes by (start day, days). Once the base weather is
        #: loaded an episode's model depends on nothing else, and preparing (a deep copy)
        #: plus serialising it was about a sixth of a reset (0.11 of 0.63 s, loaded machine).
        self._model_files: dict[tuple[int, int], bytes] = {}
        self._sensors_ready = False
        self._people: tuple[str, ...] = ()
        self._sim: Simulation | None = None
        self._run_dir: Path | None = None
        self._steps = 0
        #: Agent steps of the current episode (``days * 24``), set at reset.
        self.episode_steps = 0
        #: Episodes started by this env (EnergyPlus leaks ~0.9 MB each: recycle the process).
        self.episodes_run = 0
        #: Per-sub-step values of the last step (arrays of ``timesteps_per_hour``):
        #: power_w, ppd, occupants, heating_setpoint, cooling_setpoint, zone_temp, reward.
        self.substeps: dict[str, np.ndarray] = {}

    # -- set-up ---------------------------------------------------------------------
    def _weather(self, path: Path) -> tuple[Any, dict[str, Any]]:
        """``read_epw`` of ``path``, keeping the last few files (each ~4 MB parsed)."""
        if path in self._weather_cache:
            self._weather_cache[path] = self._weather_cache.pop(path)  # most recent last
        else:
            if len(self._weather_cache) >= WEATHER_CACHE_SIZE:
                oldest = next(iter(self._weather_cache))
                del self._weather_cache[oldest]
                self._writers.pop(oldest, None)
            self._weather_cache[path] = read_epw(path)
        return self._weather_cache[path]

    def _base_path(self) -> Path:
        if self._base_weather_path is None:
            from weatherfit.basefile import base_weather_path

            self._base_weather_path = base_weather_path()
        return self._base_weather_path

    def _episode_model(self, start_day: int, days: int) -> bytes:
        """The episode's prepared model as epJSON bytes (cached: see ``_model_files``)."""
        key = (start_day, days)
        data = self._model_files.get(key)
        if data is None:
            if len(self._model_files) >= MODEL_CACHE_SIZE:
                del self._model_files[next(iter(self._model_files))]
            data = self._model_files[key] = model_json(prepare_model(
                self._model_base, design=self._design, site=self._site,
                timesteps_per_hour=self.timesteps_per_hour, start_day=start_day, days=days,
                building=self.building))
        return data

    def _load_model(self) -> dict[str, Any]:
        if self._model_base is None:
            self._model_base = load_model(self.building)
        return self._model_base

    @property
    def observation_ranges(self) -> dict[str, tuple[float, float]]:
        """Building-specific physical ranges by observation name, for the normaliser.

        :func:`design_ranges`: the observed zones' design occupancy.
        """
        return design_ranges(self._load_model(), self.building.observed_zones)

    def _ensure_model(self) -> None:
        if self._sensors_ready:
            return
        base_df, base_meta = self._weather(self._base_path())
        self._design = design_conditions(base_meta)
        self._site = base_meta
        self._load_model()
        self._people = people_by_zone(self._model_base, self.sensed_zones)
        if self.config is None:
            self.config = self.base_config()
        self._sensors, self._actuators = self._probes()
        self._sensors_ready = True

    def _probes(self) -> tuple[list[Sensor], list[Actuator]]:
        sensors = [Sensor(v, "Environment") for v in SITE_VARIABLES]
        sensors += [Sensor(v, z) for v in ZONE_VARIABLES for z in self.sensed_zones]
        sensors += [Sensor(v, p) for v in PEOPLE_VARIABLES for p in self._people]
        # Only the power signal the reward uses is requested (every variable costs per step).
        b = self.building
        sensors.append(Sensor(b.power_meter or HVAC_METER, meter=True) if self.power_source == "meter"
                       else Sensor(*(b.power_variable or FACILITY_HVAC_VARIABLE)))
        heating = b.heating_actuators or tuple(("Zone Temperature Control", "Heating Setpoint", z) for z in b.zones)
        cooling = b.cooling_actuators or tuple(("Zone Temperature Control", "Cooling Setpoint", z) for z in b.zones)
        self._n_heating, self._n_cooling = len(heating), len(cooling)
        return sensors, [Actuator(*a) for a in heating + cooling]

    def _substep_sensors(self) -> list[int]:
        """Sensors the per-sub-step quantities need (reward inputs and :attr:`substeps`).

        The outdoor dry-bulb, the zones' setpoints, air temperature, occupants and PPD, the
        power. The observation's other entries come from the last sub-step alone.
        """
        n = len(self.sensed_zones)
        z0, p0 = len(SITE_VARIABLES), len(SITE_VARIABLES) + len(ZONE_VARIABLES) * n
        idx = [0, len(self._sensors) - 1]
        for v in ("Zone Air Temperature", "Zone People Occupant Count",
                  "Zone Thermostat Heating Setpoint Temperature", "Zone Thermostat Cooling Setpoint Temperature"):
            start = z0 + ZONE_VARIABLES.index(v) * n
            idx += range(start, start + n)
        start = p0 + PEOPLE_VARIABLES.index("Zone Thermal Comfort Fanger Model PPD") * n
        idx += range(start, start + n)
        return idx

    def base_config(self) -> np.ndarray:
        """The base configuration (sigma, 0, tau) used for levels and when ``config`` is None."""
        if not hasattr(self, "_base_cfg"):
            self._base_cfg = as_config(base_config())
        return self._base_cfg.copy()

    # -- Gymnasium API --------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: a new EnergyPlus run on this episode's weather, warmed up.

        Options ``level`` or ``config``, ``weather_path`` and ``start_day`` choose the episode;
        ``seed`` fixes its OU noise. Returns the first observation and the info
        (``level``, ``config``, ``seed``, ``start_day``, ...).
        """
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"config", "level", "weather_path", "start_day"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; "
                             "expected config, level, weather_path, start_day")
        self._end_episode()
        self._ensure_model()
        episode_seed = int(seed) if seed is not None else int(self.np_random.integers(0, 2**31 - 1))

        days = self.episode_days or DAYS_PER_YEAR
        start_day = options.get("start_day", self.start_day)
        if start_day is None:
            if self.episode_days is None:
                start_day = 1
            else:
                rng = np.random.default_rng(np.random.SeedSequence([episode_seed, START_DAY_STREAM]))
                start_day = int(rng.integers(1, DAYS_PER_YEAR + 1))
        start_day = int(start_day)
        if not 1 <= start_day <= DAYS_PER_YEAR:
            raise ValueError(f"start_day must be a day of year 1..365, got {start_day}")
        weather_path = Path(options.get("weather_path") or self.weather_path or self._base_path())
        weather_df, weather_meta = self._weather(weather_path)
        start_hour = (start_day - 1) * HOURS_PER_DAY
        first_hour = base_at(weather_df, start_hour)

        if "config" in options and "level" in options:
            raise ValueError("reset options hold both 'config' and 'level'; give one")
        if "config" in options:
            config = as_config(options["config"])
        elif "level" in options:
            config = level_to_config(options["level"], self.base_config(), first_hour)
        elif self.level_provider is not None:
            config = level_to_config(self.level_provider(), self.base_config(), first_hour)
        else:
            config = self.config.copy()
        level = config_to_level(config, first_hour)

        self._run_dir = run_dir = self.run_root / (
            f"episode-{os.getpid()}-{next(_episode_counter):05d}-{uuid.uuid4().hex[:8]}")
        run_dir.mkdir(parents=True, exist_ok=True)
        try:
            if weather_path not in self._writers:
                self._writers[weather_path] = EpisodeWeatherWriter(weather_df, weather_meta)
            episode_weather = self._writers[weather_path].write(
                perturb(weather_df, config, episode_seed, start_hour, clipping=self.weather_clipping),
                run_dir / "weather.epw")
            model_path = write_model(self._episode_model(start_day, days), run_dir / "model.epJSON")
            self.episode_steps = days * HOURS_PER_DAY
            self._sim = Simulation(model_path, episode_weather, run_dir / "eplus", self._sensors,
                                   self._actuators, [("Zone Floor Area", z) for z in self.sensed_zones],
                                   steps_per_handoff=self.timesteps_per_hour, n_handoffs=self.episode_steps,
                                   substep_sensors=self._substep_sensors())
            readings = self._sim.start()
        except BaseException:
            self._model_files.pop((start_day, days), None)  # nothing of a failed start is reused
            self._abandon(failed=True)
            raise
        self._steps = 0
        self.episodes_run += 1
        self._mixing(self._sim.internals)
        obs, _ = self._observe(readings)
        # Warm-up ends on the start day; date the observation the hour before the episode.
        month, day = day_of_year_to_date((start_day - 2) % DAYS_PER_YEAR + 1)
        obs[0], obs[1], obs[2], obs[3] = month, day, 23, (self._sim.calendar[3] - 2) % 7 + 1
        info = {"level": level, "config": config, "seed": episode_seed, "start_day": start_day,
                "episode_days": days, "weather_path": str(weather_path), "run_dir": str(run_dir),
                "power_source": self.power_source, "building": self.building.key,
                "weather_clipping": self.weather_clipping}
        return obs, info

    def _setpoints(self, action: Sequence[float] | np.ndarray) -> tuple[float, float]:
        # Plain floats: this runs every step and numpy on two numbers costs more than EnergyPlus' hand-off.
        if isinstance(action, Setpoints):
            heating, cooling = float(action.heating), float(action.cooling)
            if not (math.isfinite(heating) and math.isfinite(cooling)):
                raise ValueError(f"setpoints must be finite, got {tuple(action)}")
            return min(heating, cooling), cooling
        try:
            a0, a1 = float(action[0]), float(action[1])
            if len(action) != 2:
                raise ValueError
        except (TypeError, ValueError, IndexError):
            raise ValueError(f"an action is 2 numbers, got {action!r}") from None
        if not (math.isfinite(a0) and math.isfinite(a1)):
            raise ValueError(f"an action is 2 finite numbers, got {[a0, a1]}")
        if not self.raw_setpoints:
            return action_to_setpoints((a0, a1))
        lo, hi = RAW_SETPOINT_RANGE
        heating, cooling = min(max(a0, lo), hi), min(max(a1, lo), hi)
        return min(heating, cooling), cooling

    def step(self, action: Sequence[float] | np.ndarray
             ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply the setpoints for one hour (held over its sub-steps) and return the transition."""
        if self._sim is None or self._sim.done:
            raise RuntimeError("call reset() before step() (the episode has ended or not started)")
        heating, cooling = self._setpoints(action)
        try:
            readings = self._sim.step([heating] * self._n_heating + [cooling] * self._n_cooling)
        except BaseException:
            self._abandon(failed=True)
            raise
        self._steps += 1
        obs, sub = self._observe(readings)
        k = len(readings)
        if k == 1:
            # Plain floats: numpy on 1-element arrays costs more here than it computes.
            power, ppd, occupants = float(sub["power_w"][0]), float(sub["ppd"][0]), float(sub["occupants"][0])
            energy_term, comfort_term = self.reward.scalar_terms(power, ppd, occupants)
            self.substeps = {**sub, "reward": np.array([energy_term + comfort_term])}
        else:
            energy, comfort = self.reward.terms(sub["power_w"], sub["ppd"], sub["occupants"])
            self.substeps = {**sub, "reward": energy + comfort}
            power = float(sub["power_w"].sum()) / k
            if self.reward_aggregation == "last":
                energy_term, comfort_term = float(energy[-1]), float(comfort[-1])
                ppd, occupants = float(sub["ppd"][-1]), float(sub["occupants"][-1])
            else:
                # the energy term is linear in power: its mean is the mean power's term
                energy_term = self.reward.scalar_terms(power, 0.0, 0.0)[0]
                comfort_term = float(comfort.sum()) / k
                ppd, occupants = float(sub["ppd"].sum()) / k, float(sub["occupants"].sum()) / k
        cal = self._sim.calendar.tolist()
        info = {
            "power_w": power, "ppd": ppd,
            "occupants": occupants, "energy_term": energy_term,
            "comfort_term": comfort_term, "comfort_violation": comfort_term < 0,
            "month": cal[0], "day": cal[1], "hour": cal[2], "day_of_week": cal[3],
            "heating_setpoint": heating, "cooling_setpoint": cooling,
            "zone_temp": float(obs[12]), "outdoor_temp": float(obs[4]), "step": self._steps,
        }
        truncated = self._sim.done
        if truncated:
            # Tolerated EnergyPlus messages (a warm-up that hit its cap with settled temperatures).
            info["energyplus_warnings"] = self._sim.warnings
            self._end_episode()
        return obs, energy_term + comfort_term, False, truncated, info

    def _mixing(self, areas: np.ndarray) -> None:
        """Precompute the sensor -> building aggregation (one matrix product per step).

        ``areas``: floor areas of :attr:`sensed_zones`. Observation columns are floor-area
        means (sums for occupants) over the observed zones; the comfort columns cover the
        comfort zones (the observed ones, or all sensed ones for ``comfort="building"``).
        """
        n = len(self.sensed_zones)
        n_obs = len(self.building.observed_zones)
        observed = np.zeros(n)
        observed[:n_obs] = areas[:n_obs] / areas[:n_obs].sum()
        c_zones = n if self.comfort == "building" else n_obs
        comfort_w = np.zeros(n)
        comfort_w[:c_zones] = areas[:c_zones] / areas[:c_zones].sum()
        z0, p0 = len(SITE_VARIABLES), len(SITE_VARIABLES) + len(ZONE_VARIABLES) * n
        zone = {v: z0 + k * n for k, v in enumerate(ZONE_VARIABLES)}
        people = {v: p0 + k * n for k, v in enumerate(PEOPLE_VARIABLES)}
        mix = np.zeros((len(self._sensors), _N_AGG))
        mix[np.arange(6), np.arange(6)] = 1.0
        ppd = people["Zone Thermal Comfort Fanger Model PPD"]
        occ = zone["Zone People Occupant Count"]
        for col, start in ((_A_HEAT, zone["Zone Thermostat Heating Setpoint Temperature"]),
                           (_A_COOL, zone["Zone Thermostat Cooling Setpoint Temperature"]),
                           (_A_TEMP, zone["Zone Air Temperature"]),
                           (_A_MRT, people["Zone Thermal Comfort Mean Radiant Temperature"]),
                           (_A_RH, zone["Zone Air Relative Humidity"]),
                           (_A_CLO, people["Zone Thermal Comfort Clothing Value"]),
                           (_A_PAT, people["People Air Temperature"]),
                           (_A_PPD_AREA, ppd)):
            mix[start:start + n, col] = observed
        mix[occ:occ + n_obs, _A_OCC] = 1.0
        mix[occ:occ + c_zones, _A_C_OCC] = 1.0
        mix[ppd:ppd + n, _A_C_PPD_AREA] = comfort_w
        power = len(self._sensors) - 1
        # The meter reads J per time step -> W; the facility rate is W already.
        mix[power, _A_POWER] = self.timesteps_per_hour / 3600.0 if self.power_source == "meter" else 1.0
        self._mix = mix
        self._occ_cols = np.arange(occ, occ + n_obs)
        self._ppd_cols = np.arange(ppd, ppd + n_obs)
        self._c_occ_cols = np.arange(occ, occ + c_zones)
        self._c_ppd_cols = np.arange(ppd, ppd + c_zones)
        self._comfort_is_observed = c_zones == n_obs
        # One observed zone and comfort on it (the 5Zone's default): every entry is one
        # reading, so a gather replaces the matrix product.
        self._direct = n_obs == 1 and self._comfort_is_observed
        if self._direct:
            cols = np.argmax(mix != 0, axis=0)  # the one sensor behind each aggregate column
            self._obs_idx = cols[_OBS_FROM_AGG]
            self._power_idx, self._power_scale = power, mix[power, _A_POWER]
            self._ppd_idx, self._occ_idx = ppd, occ
            self._heat_idx = zone["Zone Thermostat Heating Setpoint Temperature"]
            self._cool_idx = zone["Zone Thermostat Cooling Setpoint Temperature"]
            self._temp_idx = zone["Zone Air Temperature"]

    @staticmethod
    def _occupant_weighted(readings: np.ndarray, agg: np.ndarray, ppd_cols: np.ndarray, occ_cols: np.ndarray,
                           area_col: int, occ_col: int) -> np.ndarray:
        """PPD weighted by occupants over some zones; by floor area when they are empty."""
        if len(ppd_cols) == 1:
            return agg[:, area_col]  # one zone: its own PPD either way
        occupants = agg[:, occ_col]
        weighted = (readings[:, ppd_cols] * readings[:, occ_cols]).sum(axis=1)
        empty = occupants <= 0
        return np.where(empty, agg[:, area_col], weighted / (occupants + empty))

    def _observe(self, readings: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Observation (end of the interval) and per-sub-step quantities from raw readings.

        Few numpy calls on purpose: this runs between two EnergyPlus hand-offs, on caches
        EnergyPlus has just evicted, and every call costs several microseconds there.
        """
        if self._direct:
            obs = np.empty(20, dtype=np.float32)
            obs[0:4] = self._sim.calendar
            obs[4:19] = readings[-1, self._obs_idx]
            power = readings[:, self._power_idx] * self._power_scale
            obs[19] = power[-1] if len(power) == 1 or self.reward_aggregation == "last" else power.sum() / len(power)
            return obs, {"power_w": power, "ppd": readings[:, self._ppd_idx],
                         "occupants": readings[:, self._occ_idx],
                         "heating_setpoint": readings[:, self._heat_idx],
                         "cooling_setpoint": readings[:, self._cool_idx],
                         "zone_temp": readings[:, self._temp_idx], "outdoor_temp": readings[:, 0]}
        agg = readings @ self._mix
        ppd = self._occupant_weighted(readings, agg, self._ppd_cols, self._occ_cols, _A_PPD_AREA, _A_OCC)
        agg[:, _A_PPD_AREA] = ppd
        if self._comfort_is_observed:
            c_ppd, c_occ = ppd, agg[:, _A_OCC]
        else:
            c_ppd = self._occupant_weighted(readings, agg, self._c_ppd_cols, self._c_occ_cols,
                                            _A_C_PPD_AREA, _A_C_OCC)
            c_occ = agg[:, _A_C_OCC]
        obs = np.empty(20, dtype=np.float32)
        obs[0:4] = self._sim.calendar
        obs[4:19] = agg[-1, _OBS_FROM_AGG]
        power = agg[:, _A_POWER]
        obs[19] = power[-1] if len(power) == 1 or self.reward_aggregation == "last" else power.sum() / len(power)
        return obs, {"power_w": power, "ppd": c_ppd, "occupants": c_occ,
                     "heating_setpoint": agg[:, _A_HEAT], "cooling_setpoint": agg[:, _A_COOL],
                     "zone_temp": agg[:, _A_TEMP], "outdoor_temp": agg[:, 0]}

    # -- episode end and clean-up ---------------------------------------------------
    def _end_episode(self) -> None:
        """Stop a running episode (if any) and remove its folder unless kept or failed."""
        self._abandon(failed=False)

    def _abandon(self, failed: bool) -> None:
        sim, run_dir = self._sim, self._run_dir
        self._sim, self._run_dir = None, None
        if sim is not None:
            failed = failed or sim.failed
            sim.close()
        if run_dir is not None and not failed and not self.keep_run_dir:
            shutil.rmtree(run_dir, ignore_errors=True)

    def close(self) -> None:
        """Stop EnergyPlus cleanly and remove the run folder (unless kept or failed)."""
        self._end_episode()
        super().close()

    def __del__(self) -> None:  # a forgotten env must not keep the process' EnergyPlus slot
        try:
            self._end_episode()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass
