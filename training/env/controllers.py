"""Baseline controllers with the agent interface: ``act(obs) -> action``, ``reset()``, ``name``.

- :class:`RuleBasedController`: the paper's RBC, Sinergym 2.1.3's ``RBC5Zone`` as the
  original code called it, plus the paper's occupancy rule: June 1 - September 30
  heating/cooling 26/29 degC, otherwise 20/23.5 degC, and (0, 50) degC - the HVAC off -
  whenever the observed zones (SPACE1-1 for the 5Zone) have no occupants. Its actions are
  :class:`training.env.building_env.Setpoints`, sent to EnergyPlus as they are: the original's RBC
  bypassed the agent's action ranges (heating 26 degC is above the agent's 22.5).
  With ``unoccupied="sinergym-2.1.3"`` (baseline ``rbc-sinergym2.1.3``) its setpoints go
  through Sinergym 2.1.3's action transform as the original's did (:func:`sinergym_213_setpoints`):
  a setpoint inside [-1, 1] is read as a normalised action, so the night's (0, 50) became
  (18.75, 50) degC and the heating stayed on. The default is the RBC as the paper describes
  it ("the HVAC system is turned off"); the original's is the option.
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
#: What the RBC's setpoints go through: "off" (sent as they are: the night's band stops the
#: HVAC) or "sinergym-2.1.3" (Sinergym 2.1.3's transform, :func:`sinergym_213_setpoints`).
UNOCCUPIED_RULES = ("off", "sinergym-2.1.3")
#: Summer season, (month, day) inclusive.
SUMMER_START = (6, 1)
SUMMER_END = (9, 30)


def sinergym_213_setpoints(heating: float, cooling: float) -> tuple[float, float]:
    """Setpoints as Sinergym 2.1.3's continuous 5Zone env applied them (``EplusEnv._setpoints_transform``).

    Each value inside the action space [-1, 1] is rescaled as a normalised action onto its
    setpoint range (heating [15, 22.5], cooling [22.5, 30] degC); a value outside is sent
    as it is (sinergym-2.1.3 ``sinergym/envs/eplus_env.py`` lines 318-331, called from
    ``step`` via ``_get_action``, line 193; ranges ``sinergym/utils/constants.py`` 243-248).
    """
    out = []
    for value, (lo, hi) in ((heating, HEATING_RANGE), (cooling, COOLING_RANGE)):
        out.append(lo + (value + 1.0) * (hi - lo) / 2.0 if -1.0 <= value <= 1.0 else float(value))
    return out[0], out[1]


class RuleBasedController:
    """The paper's rule-based controller (see the module docstring).

    Parameters
    ----------
    unoccupied : "off" (default: the paper's "HVAC off", (0, 50) degC sent as is) or
        "sinergym-2.1.3" (the original's: through :func:`sinergym_213_setpoints`, (18.75, 50)).
    """

    name = "rbc"

    def __init__(self, unoccupied: str = "off"):
        if unoccupied not in UNOCCUPIED_RULES:
            raise ValueError(f"unoccupied must be one of {UNOCCUPIED_RULES}, got {unoccupied!r}")
        self.unoccupied = unoccupied
        if unoccupied != "off":
            self.name = f"rbc-{unoccupied.replace('-', '')}"

    def setpoints(self, obs: np.ndarray) -> tuple[float, float]:
        """The (heating, cooling) setpoints in degC for an observation, as EnergyPlus gets them."""
        if obs[OCCUPANTS] <= 0:
            heating, cooling = UNOCCUPIED_SETPOINTS
        else:
            date = (int(round(obs[MONTH])), int(round(obs[DAY])))
            heating, cooling = SUMMER_SETPOINTS if SUMMER_START <= date <= SUMMER_END else WINTER_SETPOINTS
        if self.unoccupied == "sinergym-2.1.3":
            return sinergym_213_setpoints(heating, cooling)
        return heating, cooling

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


CONTROLLERS = {"rbc": RuleBasedController, "random": RandomController,
               "rbc-sinergym2.1.3": RuleBasedController}
#: Keyword arguments a controller name implies.
CONTROLLER_OPTIONS: dict[str, dict[str, Any]] = {"rbc-sinergym2.1.3": {"unoccupied": "sinergym-2.1.3"}}


def make_controller(name: str, seed: int = 0, **kwargs: Any) -> RuleBasedController | RandomController:
    """A baseline controller by name.

    ``"rbc"``, ``"random"`` (``seed`` for the random one) or ``"rbc-sinergym2.1.3"`` (the RBC
    through Sinergym 2.1.3's action transform).
    """
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; expected one of {sorted(CONTROLLERS)}")
    if name == "random":
        return RandomController(seed=seed, **kwargs)
    return RuleBasedController(**{**CONTROLLER_OPTIONS.get(name, {}), **kwargs})
