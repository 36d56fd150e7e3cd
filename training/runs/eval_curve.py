"""The training curve: the deterministic policy's mean reward on φ0 and the extremes.

Every K training episodes the current policy (eval mode: dropout off, mean action)
plays one episode in each of the scenarios (``weatherfit.scenarios``: ``phi0`` and the
five ``extreme`` ones) with a fixed evaluation seed (common random numbers across
evaluations), in an environment of its own in the training process. The rows go to
``eval_curve.csv``: timesteps, episode, scenario, reward_mean.

An episode EnergyPlus cannot finish (extreme weather) gets ``reward_mean`` NaN.
Evaluation draws nothing from torch's, numpy's or the curriculum's random streams, so
it does not change the training that follows (resumes stay bit-for-bit).
"""
from __future__ import annotations

from typing import Any
from collections.abc import Callable

import gymnasium as gym
import numpy as np

EVAL_COLUMNS: tuple[str, ...] = ("timesteps", "episode", "scenario", "reward_mean")
#: Scenario sets of the training curve (the paper's Fig. 3: φ0 and the five extremes).
CURVE_SETS: tuple[str, ...] = ("phi0", "extreme")


def curve_scenarios(sets: tuple[str, ...] = CURVE_SETS) -> list[Any]:
    """The scenarios of the training curve, in a stable order."""
    from weatherfit.scenarios import load_scenarios

    return load_scenarios(sets)


def play_episode(act: Callable[[np.ndarray], np.ndarray], env: gym.Env, *, seed: int,
                 options: dict[str, Any]) -> dict[str, float]:
    """One episode with ``act`` (normalised obs -> action); returns reward mean and sum."""
    from training.runs.rollout import rollout

    rewards = rollout(act, env, seed=seed, options=options).rewards
    return {"reward_mean": float(np.mean(rewards)), "reward_sum": float(np.sum(rewards)),
            "steps": len(rewards)}


def evaluate_policy(model: Any, env: gym.Env, scenarios: list[Any], *, seed: int,
                    start_day: int | None, timesteps: int, episode: int) -> list[dict[str, Any]]:
    """Rows of eval_curve.csv for the current policy.

    Parameters
    ----------
    model : the SB3 model (``predict(obs, deterministic=True)``; an MCDropoutPolicy acts through
        its equivalent ``act_deterministic``).
    env : a *normalised* single environment (``NormalizeObservation``-wrapped).
    scenarios : ``weatherfit.scenarios.Scenario`` objects (config, weather).
    seed : evaluation reset seed (the same for every evaluation: CRN).
    start_day : episode start day (None: the env's default).
    timesteps, episode : training progress stamped on the rows.
    """
    was_training = model.policy.training

    lean = getattr(model.policy, "act_deterministic", None)  # MCDropoutPolicy: predict, bit for bit

    def act(obs: np.ndarray) -> np.ndarray:
        return lean(obs) if lean is not None else model.predict(obs, deterministic=True)[0]

    rows = []
    try:
        for sc in scenarios:
            options: dict[str, Any] = {"config": np.asarray(sc.config, float),
                                       "weather_path": str(sc.weather)}
            if start_day is not None:
                options["start_day"] = int(start_day)
            try:
                reward_mean = play_episode(act, env, seed=seed, options=options)["reward_mean"]
            except Exception as exc:  # EnergyPlus may die on an extreme scenario
                from training.env.simulation import EnergyPlusError

                if not isinstance(exc, EnergyPlusError):
                    raise
                reward_mean = float("nan")  # recorded as a gap in the curve, not as a number
            rows.append({"timesteps": int(timesteps), "episode": int(episode), "scenario": sc.name,
                         "reward_mean": reward_mean})
    finally:
        model.policy.set_training_mode(was_training)
    return rows
