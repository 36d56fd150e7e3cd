"""The building environment on the real EnergyPlus engine, as Sinergym splits its own.

* :mod:`~training.env.building_env` — ``BuildingEnv``, the Gymnasium environment (Sinergym's
  ``envs/``), its observation and action contract;
* :mod:`~training.env.simulation` — one EnergyPlus run in a worker thread (``simulators/``);
* :mod:`~training.env.building` — the building models and their preparation (``config/``);
  :mod:`~training.env.model_transition` carries Sinergym 2.1.3's 9.5 IDF to EnergyPlus 25.2
  and names how a prepared model may differ from it; :mod:`~training.env.idf` reads, writes and
  compares IDF text;
* :mod:`~training.env.weather` — the episode's weather: level φ ↔ configuration, OU noise;
* :mod:`~training.env.reward` — the paper's reward;
* :mod:`~training.env.metrics` — an episode's energy and comfort metrics from the step infos;
* :mod:`~training.env.controllers` — the baseline controllers (RBC, random);
* :mod:`~training.env.normalization` — the agent side's fixed-range observation scaling
  (``utils/wrappers.py``).

``training.env`` was the environment's module before it became this package: its names
(``training.env.BuildingEnv``, ``training.env.OBSERVATION_NAMES``, ...) are re-exported,
imported on first use so that importing a sibling module does not load the environment.
"""
from __future__ import annotations

from importlib import import_module
from typing import Any

#: The public names of :mod:`training.env.building_env` (a test checks they cover them).
_ENV_NAMES = frozenset({
    "BuildingEnv", "EnergyPlusError", "Setpoints", "setpoints_to_action", "action_to_setpoints",
    "design_ranges", "HEATING_RANGE", "COOLING_RANGE", "RAW_SETPOINT_RANGE", "WEATHER_CACHE_SIZE",
    "START_DAY_STREAM", "OBSERVATION_NAMES", "OBSERVATION_UNITS", "OBSERVATION_LOW",
    "OBSERVATION_HIGH", "SITE_VARIABLES", "ZONE_VARIABLES", "PEOPLE_VARIABLES", "HVAC_METER",
    "FACILITY_HVAC_VARIABLE", "COMFORT_SCOPES",
})


def __getattr__(name: str) -> Any:
    if name in _ENV_NAMES:
        return getattr(import_module("training.env.building_env"), name)
    raise AttributeError(f"module 'training.env' has no attribute {name!r}")


__all__ = sorted(_ENV_NAMES)
