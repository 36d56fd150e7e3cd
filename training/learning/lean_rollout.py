"""The lean rollout loop: SB3's ``collect_rollouts`` without its per-step Python, the same transitions.

SB3's ``OnPolicyAlgorithm.collect_rollouts`` with a ``DummyVecEnv`` spends, per vector
step, a few hundred microseconds of Python besides the envs and the policy: the VecEnv's
copies and ``deepcopy`` of every info dict, ``RolloutBuffer.add``'s array copies, the
callbacks' ``update_locals`` (a dict update per callback per step), the info-buffer scan
and the module dispatch of the policy's forward. The environments' EnergyPlus runs hand
off to Python every simulated hour, so that overhead is paid 8,760 times per year and env.

:func:`collect_rollout` is that loop written for this project's rounds: it steps each
env's wrapper stack (``Monitor`` / ``ExplicitLevelReset`` / ``NormalizeObservation``)
directly when the VecEnv is a ``DummyVecEnv`` (any other VecEnv through its ``step``),
writes straight into the rollout buffer's arrays, calls ``update_locals`` only for
callbacks that act per step, and runs the policy's forward without module dispatch
(:meth:`training.learning.policy.MCDropoutPolicy.act_batch`). Everything it computes
is what SB3's loop computes, in the same order, from the same random draws: the buffer,
the episode statistics and the model's counters come out bit for bit the same (tested,
``tests/test_lean_rollout.py``), so the two arithmetics differ only in the update.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.utils import obs_as_tensor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from training.learning.round_callbacks import acts_every_step

if TYPE_CHECKING:
    from training.learning.curriculum_ppo import CurriculumPPO


def supported(model: CurriculumPPO, env: VecEnv, rollout_buffer: RolloutBuffer) -> bool:
    """Whether :func:`collect_rollout` covers this model, env and buffer (else SB3's loop runs)."""
    from training.learning.policy import MCDropoutPolicy

    return (isinstance(model.policy, MCDropoutPolicy) and not model.use_sde
            and isinstance(model.action_space, spaces.Box) and not model.policy.squash_output
            and isinstance(model.observation_space, spaces.Box)
            and type(rollout_buffer) is RolloutBuffer)


class _DummySteps:
    """``DummyVecEnv.step_wait`` for these envs, without its copies and ``deepcopy``."""

    def __init__(self, env: DummyVecEnv) -> None:
        self.vec = env
        self.envs = env.envs

    def __call__(self, actions: np.ndarray, out_obs: np.ndarray, rewards: np.ndarray,
                 dones: np.ndarray) -> list[dict[str, Any]]:
        infos = []
        for i, e in enumerate(self.envs):
            obs, rewards[i], terminated, truncated, info = e.step(actions[i])
            done = terminated or truncated
            dones[i] = done
            info["TimeLimit.truncated"] = truncated and not terminated
            if done:  # as DummyVecEnv: keep the final observation, then the automatic reset
                info["terminal_observation"] = obs
                obs, self.vec.reset_infos[i] = e.reset()
            out_obs[i] = obs
            infos.append(info)
        # DummyVecEnv keeps its last observations in buf_obs (read by its next reset's caller)
        return infos


def collect_rollout(model: CurriculumPPO, env: VecEnv, callback: BaseCallback, rollout_buffer: RolloutBuffer,
                    n_rollout_steps: int) -> bool:
    """Fill ``rollout_buffer`` with ``n_rollout_steps`` steps of every env, as SB3's loop does.

    Parameters
    ----------
    model : the algorithm (its policy, ``_last_obs``, ``_last_episode_starts``, counters).
    env : the training VecEnv.
    callback : the callback of ``learn`` (``on_rollout_start``, ``on_step``, ``on_rollout_end``).
    rollout_buffer : SB3's rollout buffer (its arrays are written in place).
    n_rollout_steps : steps per env.

    Returns
    -------
    False when a callback stopped training during the rollout, else True.
    """
    assert model._last_obs is not None, "No previous observation was provided"
    pol = model.policy
    pol.set_training_mode(False)
    rollout_buffer.reset()
    callback.on_rollout_start()
    n = env.num_envs
    low, high = model.action_space.low, model.action_space.high
    step_envs = _DummySteps(env) if isinstance(env, DummyVecEnv) else None
    per_step_locals = acts_every_step(callback)
    buf = rollout_buffer
    obs_dtype = env.observation_space.dtype
    last_obs = np.asarray(model._last_obs)
    starts = model._last_episode_starts
    new_obs, dones = last_obs, starts
    n_steps = 0
    with th.no_grad():
        while n_steps < n_rollout_steps:
            actions, values, log_probs = pol.act_batch(last_obs)
            clipped_actions = np.clip(actions, low, high)
            if step_envs is not None:
                new_obs = np.empty((n, *env.observation_space.shape), dtype=obs_dtype)
                rewards = np.empty(n, dtype=np.float32)
                dones = np.empty(n, dtype=bool)
                infos = step_envs(clipped_actions, new_obs, rewards, dones)
            else:
                new_obs, rewards, dones, infos = env.step(clipped_actions)
            model.num_timesteps += n
            if per_step_locals:
                callback.update_locals(locals())
            if not callback.on_step():
                return False
            if dones.any():
                model._update_info_buffer(infos, dones)
                for idx, done in enumerate(dones):  # timeouts: bootstrap with the critic (SB3 #633)
                    if (done and infos[idx].get("terminal_observation") is not None
                            and infos[idx].get("TimeLimit.truncated", False)):
                        terminal_obs = pol.obs_to_tensor(infos[idx]["terminal_observation"])[0]
                        terminal_value = pol.predict_values(terminal_obs)[0]
                        rewards[idx] += model.gamma * terminal_value
            n_steps += 1
            t = buf.pos
            buf.observations[t] = last_obs
            buf.actions[t] = actions.reshape((n, buf.action_dim))
            buf.rewards[t] = rewards
            buf.episode_starts[t] = starts
            buf.values[t] = values.flatten()
            buf.log_probs[t] = log_probs
            buf.pos += 1
            if buf.pos == buf.buffer_size:
                buf.full = True
            last_obs, starts = new_obs, dones
        if step_envs is not None:
            env.buf_obs[None][:] = new_obs  # where DummyVecEnv keeps its last observations
        model._last_obs, model._last_episode_starts = new_obs, dones
        values = pol.predict_values(obs_as_tensor(new_obs, model.device))
    rollout_buffer.compute_returns_and_advantage(last_values=values, dones=dones)
    callback.update_locals(locals())
    callback.on_rollout_end()
    return True
