"""Wrappers of the building environment, beside it (as Sinergym's ``utils/wrappers.py``).

:class:`ExplicitLevelReset` makes the curriculum's level hand-over explicit: SB3's VecEnv
resets an environment the moment its episode ends, before the curriculum can know the next
level, so only resets with options start an episode (see
:mod:`training.learning.curriculum_ppo` for the rounds it serves). The observation scaling
wrapper is :class:`training.env.normalization.NormalizeObservation`.
"""
from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np


def _is_energyplus_error(exc: BaseException) -> bool:
    from training.env.simulation import EnergyPlusError

    return isinstance(exc, EnergyPlusError)



class ExplicitLevelReset(gym.Wrapper):
    """Only explicit resets (with options) start an episode; automatic ones are deferred.

    ``reset()`` without options returns a placeholder observation (zeros) and info
    ``{"deferred": True}`` without touching the wrapped env; ``step`` then raises until a
    reset with options. The option ``seed`` is taken out and passed as the reset seed
    (so each env of a VecEnv gets its own episode seed).

    An ``EnergyPlusError`` in ``reset`` (warm-up) or ``step`` ends the episode (``truncated=True``, info
    ``energyplus_error``), is kept in :attr:`failure`, and until the next explicit reset
    ``step`` returns inert transitions (placeholder, reward 0) so the VecEnv's rollout
    can finish; the driver then discards the round.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.pending = True
        self.failure: str | None = None

    def _placeholder(self) -> np.ndarray:
        return np.zeros(self.observation_space.shape, self.observation_space.dtype)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start the episode the options choose; without options defer (placeholder, no run)."""
        if not options:
            self.pending = True
            return self._placeholder(), {"deferred": True}
        options = dict(options)
        seed = options.pop("seed", seed)
        self.failure = None
        try:
            obs, info = self.env.reset(seed=seed, options=options)
        except Exception as exc:  # EnergyPlus can also die in the warm-up
            if not _is_energyplus_error(exc):
                raise
            self.failure = str(exc)
            self.pending = True
            return self._placeholder(), {"energyplus_error": self.failure, "seed": seed,
                                         "start_day": options.get("start_day", "")}
        self.pending = False
        return obs, info

    def step(self, action):
        """Step the env; after an EnergyPlus failure an inert transition, before a real reset an error."""
        if self.failure is not None:
            return self._placeholder(), 0.0, False, False, {}
        if self.pending:
            raise RuntimeError("this environment's episode was not started by the curriculum: "
                               "reset it with options (level/config) before stepping")
        try:
            return self.env.step(action)
        except Exception as exc:
            if not _is_energyplus_error(exc):
                raise
            self.failure = str(exc)
            self.pending = True
            return self._placeholder(), 0.0, False, True, {"energyplus_error": self.failure}
