"""Baseline controllers with the agent interface: ``act(obs) -> action``, ``reset()``, ``name``.

- :class:`RuleBasedController`: the paper's RBC, Sinergym 2.1.3's ``RBC5Zone`` as the
  original code called it, plus the paper's occupancy rule: June 1 - September 30
  heating/cooling 26/29 degC, otherwise 20/23.5 degC, and (0, 50) degC - the HVAC off -
  whenever the observed zones (SPACE1-1 for the 5Zone) have no occupants. Its actions are
  :class:`training.env.building_env.Setpoints`, sent to EnergyPlus as they are: the original's RBC
  bypassed the agent's action ranges (heating 26 degC is above the agent's 22.5).
- :class:`RandomController`: heating ~ U(15, 22.5), cooling ~ U(22.5, 30) degC.

Observations are the raw ones of :class:`training.env.building_env.BuildingEnv` (index 0 month,
1 day, 17 occupants).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from training.env.building_env import COOLING_RANGE, HEATING_RANGE, OBSERVATION_NAMES, Setpoints, setpoints_to_action

MONTH, DAY, OCCUPANTS = (OBSERVATION_NAMES.index(n) for n in ("month", "day", "occupants"))
#: (heating, cooling) degC of the RBC.
SUMMER_SETPOINTS = (26.0, 29.0)
WINTER_SETPOINTS = (20.0, 23.5)
#: With nobody in the observed zones: a band so wide the HVAC stays off.
UNOCCUPIED_SETPOINTS = (0.0, 50.0)
#: Summer season, (month, day) inclusive.
SUMMER_START = (6, 1)
SUMMER_END = (9, 30)


class RuleBasedController:
    """The paper's rule-based controller (see the module docstring)."""

    name = "rbc"

    def setpoints(self, obs: np.ndarray) -> tuple[float, float]:
        """The (heating, cooling) setpoints in degC for an observation."""
        if obs[OCCUPANTS] <= 0:
            return UNOCCUPIED_SETPOINTS
        date = (int(round(obs[MONTH])), int(round(obs[DAY])))
        return SUMMER_SETPOINTS if SUMMER_START <= date <= SUMMER_END else WINTER_SETPOINTS

    def act(self, obs: np.ndarray) -> Setpoints:
        """The raw setpoints for ``obs`` (any env mode applies them unclamped)."""
        return Setpoints(*self.setpoints(np.asarray(obs)))

    def reset(self) -> None:
        """Nothing to reset: the RBC has no state."""


class RandomController:
    """Uniformly random setpoints (heating in [15, 22.5], cooling in [22.5, 30] degC).

    Parameters
    ----------
    seed : seed of the controller's generator (it carries on across episodes).
    raw_setpoints : return degC instead of an action in [-1, 1]^2.
    """

    name = "random"

    def __init__(self, seed: int = 0, raw_setpoints: bool = False):
        self.rng = np.random.default_rng(seed)
        self.raw_setpoints = raw_setpoints

    def act(self, obs: np.ndarray) -> np.ndarray:
        """A random action (the observation is ignored)."""
        heating = self.rng.uniform(*HEATING_RANGE)
        cooling = self.rng.uniform(*COOLING_RANGE)
        if self.raw_setpoints:
            return np.array([heating, cooling], dtype=np.float32)
        return setpoints_to_action(heating, cooling)

    def reset(self) -> None:
        """Nothing to reset: the stream of random actions carries on."""


CONTROLLERS = {"rbc": RuleBasedController, "random": RandomController}


def make_controller(name: str, seed: int = 0, **kwargs: Any) -> RuleBasedController | RandomController:
    """A baseline controller by name: ``"rbc"`` or ``"random"`` (``seed`` for the random one)."""
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; expected one of {sorted(CONTROLLERS)}")
    if name == "random":
        return RandomController(seed=seed, **kwargs)
    return RuleBasedController(**kwargs)
