"""One episode of a policy in an environment: the loop every caller shares.

``python -m training simulate`` (a baseline's per-step table), the training curve
(:mod:`training.runs.eval_curve`) and the evaluation harness (:mod:`evaluation.episode`) all
play episodes through :func:`rollout`, as SB3's single ``evaluate_policy`` serves its
``EvalCallback``.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np


@dataclass
class Rollout:
    """What one episode produced, one entry per agent step.

    Attributes
    ----------
    rewards : list of float
        The env's reward of each step.
    infos : list of dict
        The env's step info of each step.
    actions : list of ndarray
        The actions taken (only when :func:`rollout` is asked to keep them).
    """

    rewards: list[float] = field(default_factory=list)
    infos: list[dict[str, Any]] = field(default_factory=list)
    actions: list[np.ndarray] = field(default_factory=list)

    @property
    def steps(self) -> int:
        """Agent steps played."""
        return len(self.rewards)


def rollout(act: Callable[[np.ndarray], np.ndarray], env: gym.Env, *, seed: int | None = None,
            options: dict[str, Any] | None = None, after_reset: Callable[[], None] | None = None,
            on_step: Callable[[], None] | None = None, keep_actions: bool = False) -> Rollout:
    """Reset ``env`` and step it with ``act`` until the episode terminates or is truncated.

    Parameters
    ----------
    act : callable
        Observation -> action.
    env : gymnasium.Env
        The environment (its observations are what ``act`` expects).
    seed : int or None
        Reset seed.
    options : dict or None
        Reset options (``config``, ``weather_path``, ``start_day``, ...).
    after_reset : callable or None
        Called once the env is reset, before the first action (a controller's ``reset``).
    on_step : callable or None
        Called after every step (a progress bar).
    keep_actions : bool
        Also record the actions.

    Returns
    -------
    Rollout
    """
    obs, _ = env.reset(seed=seed, options=options)
    if after_reset is not None:
        after_reset()
    out = Rollout()
    while True:
        action = act(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        out.rewards.append(float(reward))
        out.infos.append(info)
        if keep_actions:
            out.actions.append(action)
        if on_step is not None:
            on_step()
        if terminated or truncated:
            return out
