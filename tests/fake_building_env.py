"""A tiny stand-in for BuildingEnv, for unit tests of the training plumbing only.

Same observation names, reset options and info keys as the real environment (the
contract), no EnergyPlus: the weather entries of the observation are the level's
physical values, the reward depends on the level and the action, and every real reset
is logged so tests can check what each episode actually played.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np

from training.env.building_env import OBSERVATION_NAMES
from weatherfit.variables import VARIABLES

LO = np.array([v.lower for v in VARIABLES])
HI = np.array([v.upper for v in VARIABLES])
BASE_WEATHER = np.array([10.0, 40.0, 180.0, 300.0, 3.0])  # annual mean of the "first hour"
#: Seasonal swing of the first hour's weather (drybulb, RH, direction, DNI, wind): a level
#: made in one window and replayed in another would get another mu (the replay bug).
SEASONAL = np.array([12.0, 25.0, 90.0, 250.0, 2.0])


def first_hour_weather(start_day: int | None) -> np.ndarray:
    """The base weather at the first hour of an episode starting on ``start_day`` (None: Jan 1)."""
    day = 1 if start_day is None else int(start_day)
    return BASE_WEATHER + SEASONAL * np.sin(2 * np.pi * (day - 1) / 365 + np.arange(5))
WEATHER_INDEX = [OBSERVATION_NAMES.index(n) for n in
                 ("outdoor_temp", "outdoor_rh", "wind_direction", "direct_solar", "wind_speed")]
MID = {"month": 6, "day": 15, "hour": 12, "day_of_week": 3, "diffuse_solar": 100,
       "heating_setpoint": 20, "cooling_setpoint": 25, "zone_temp": 22, "zone_mrt": 22, "zone_rh": 40,
       "clothing": 0.7, "ppd": 10, "occupants": 10, "people_air_temp": 22, "hvac_power": 2000}
LOG: list[dict] = []  # every real reset, process-wide (DummyVecEnv only)


class FakeBuildingEnv(gym.Env):
    def __init__(self, episode_days=None, timesteps_per_hour=1, run_root=None, **_):
        self.episode_steps = 24 * (episode_days or 365)
        self.observation_names = OBSERVATION_NAMES
        self.observation_space = gym.spaces.Box(-1e6, 1e6, (20,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.base = np.zeros((5, 3))
        self.base[:, 0], self.base[:, 2] = 1.0, 0.01
        self._t = None

    def _obs(self) -> np.ndarray:
        obs = np.array([MID.get(n, 0.0) for n in OBSERVATION_NAMES], np.float32)
        drift = 0.001 * self._t
        obs[WEATHER_INDEX] = LO + np.clip(self.phi + drift, 0, 1) * (HI - LO)
        return obs

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        options = dict(options or {})
        config = self.base.copy()
        first = first_hour_weather(options.get("start_day"))
        if "level" in options:
            phi = np.asarray(options["level"], float)
            if (phi < 0).any() or (phi > 1).any():
                raise ValueError("level outside [0, 1]")
            config[:, 1] = LO + phi * (HI - LO) - first
        elif "config" in options:
            config = np.asarray(options["config"], float)
        self.phi = (config[:, 1] + first - LO) / (HI - LO)
        self._t, self._return = 0, 0.0
        self._rng = np.random.default_rng(seed)
        self._entry = {"seed": seed, "level": self.phi.copy(), "start_day": options.get("start_day"),
                       "options": options, "return": None}
        LOG.append(self._entry)
        return self._obs(), {"level": self.phi.copy(), "config": config, "seed": seed,
                             "start_day": options.get("start_day", 1)}

    def step(self, action):
        if self._t is None or self._t >= self.episode_steps:
            raise RuntimeError("step before reset")
        self._t += 1
        a = np.asarray(action, float)
        reward = float(-np.abs(self.phi.sum() - 2.5) - 0.1 * ((a - 0.3) ** 2).sum()
                       + 0.01 * self._rng.standard_normal())
        self._return += reward
        truncated = self._t >= self.episode_steps
        if truncated:
            self._entry["return"] = self._return
        return self._obs(), reward, False, truncated, {}


class CrashingBuildingEnv(FakeBuildingEnv):
    """Dies like EnergyPlus (EnergyPlusError) a few hours into episodes with phi_drybulb > 0.8,
    and in the warm-up (reset) of episodes with phi_relhum < 0.1."""

    def reset(self, *, seed=None, options=None):
        obs, info = super().reset(seed=seed, options=options)
        if self.phi[1] < 0.1:
            from training.env.simulation import EnergyPlusError

            raise EnergyPlusError("EnergyPlus ended before the run period started",
                                  err_excerpt="** Severe  ** CalcHeatBalanceInsideSurf: out of bounds")
        return obs, info

    def step(self, action):
        if self.phi[0] > 0.8 and self._t == 5:
            from training.env.simulation import EnergyPlusError

            self._t = None
            raise EnergyPlusError("EnergyPlus failed", err_excerpt="** Severe  ** Temperature (high) out of bounds")
        return super().step(action)
