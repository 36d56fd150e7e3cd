"""The episodes rollout: each env's whole episode played in a worker process, the buffer assembled here.

One run steps its environments in turn on one CPU (``DummyVecEnv`` and
:mod:`training.learning.lean_rollout`), and SB3's ``SubprocVecEnv`` pays a pipe round
trip per step that costs more than it gains (37.9 s against 29.8 s per rollout of three
years). Under ``--vec-env episodes`` (:class:`training.runs.episode_workers.EpisodeWorkerVecEnv`)
each env lives in a worker process that plays its round's *whole* episode with its own
copy of the policy: the weights go out once at the rollout's start, the transitions come
back once at its end, and nothing crosses a pipe in between.

* :func:`play_episode` runs in the worker: per step the policy's forward in eval mode
  (:meth:`training.learning.policy.MCDropoutPolicy.act_batch`, one observation), the
  clipped action, the env's step and, when the episode ends, ``DummyVecEnv``'s automatic
  reset (the curriculum's deferred placeholder). It is the lean loop's per-env work, op for
  op.
* :func:`collect_rollout` runs in the training process: it draws each env's action noise,
  sends out the weights, waits for the episodes and writes SB3's ``RolloutBuffer`` as the
  lean loop does: the timeout bootstrap with the critic, the episode infos into the
  Monitor statistics (``ep_info_buffer``) in the lean loop's order, the counters, the last
  values and GAE.

The only difference from the in-turn modes is the action noise: instead of one stream of
torch's generator shared by the envs step after step, each env's episode draws its
(steps, action_dim) standard normals at once from a generator seeded by the run seed and
the episode's number (:func:`episode_noise`; the number is the round's first episode plus
the env's index, so the seed is one per (run seed, round, env)). Runs under this mode are
therefore reproducible and resume bit for bit (the noise of a round depends only on the
run seed and the curriculum's episode counter, which checkpoints hold), and equivalent in
learning to the in-turn modes, not bit-identical to them. Given the same noise the
transitions are the lean loop's (tested): with one env bit for bit, with several to
float32 rounding, because a batch of one observation and a batch of three round the
network's matrix products differently.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.utils import obs_as_tensor

from training.learning.round_callbacks import acts_every_step

if TYPE_CHECKING:
    from training.learning.curriculum_ppo import CurriculumPPO
    from training.learning.policy import MCDropoutPolicy

#: SeedSequence stream of the per-episode action noise (apart from the episode and start-day streams).
ACTION_NOISE_STREAM = 0xAC7


@dataclass
class EpisodeTrace:
    """What one worker's episode produced, step by step (T steps, one env).

    Attributes
    ----------
    observations : (T, obs_dim) the observations the actions were taken on.
    actions : (T, action_dim) the sampled (unclipped) actions.
    rewards : (T,) float32 rewards as the env returned them (no bootstrap yet).
    dones : (T,) whether the step ended the episode.
    values, log_probs : (T,) the critic's value and the action's log-probability.
    final_obs : (obs_dim,) the observation after the last step (after an automatic reset).
    done_infos : (step, info) of every step that ended the episode, with
        ``terminal_observation``, ``TimeLimit.truncated`` and Monitor's ``episode``.
    """

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    dones: np.ndarray
    values: np.ndarray
    log_probs: np.ndarray
    final_obs: np.ndarray
    done_infos: list[tuple[int, dict[str, Any]]] = field(default_factory=list)


def play_episode(env: gym.Env, policy: MCDropoutPolicy, last_obs: np.ndarray, noise: th.Tensor,
                 n_steps: int) -> EpisodeTrace:
    """Play ``n_steps`` steps of ``env`` from ``last_obs`` with ``policy``'s actions (the worker's loop).

    Parameters
    ----------
    env : the training env's wrapper stack (Monitor / ExplicitLevelReset / NormalizeObservation).
    policy : the acting policy (put in eval mode here: dropout off, as the lean loop acts).
    last_obs : (obs_dim,) the observation the first action is taken on (the round's reset).
    noise : (n_steps, action_dim) float32 standard normals, one row per step.
    n_steps : steps to play (the episode length).

    Returns
    -------
    The :class:`EpisodeTrace`; when the episode ends the env is reset as ``DummyVecEnv``
    resets it (no options: the curriculum's deferred placeholder).
    """
    space = env.observation_space
    a_space = env.action_space
    low, high = a_space.low, a_space.high
    obs_buf = np.empty((n_steps, *space.shape), dtype=space.dtype)
    act_buf = np.empty((n_steps, *a_space.shape), dtype=np.float32)
    rew_buf = np.empty(n_steps, dtype=np.float32)
    done_buf = np.empty(n_steps, dtype=bool)
    val_buf = np.empty(n_steps, dtype=np.float32)
    logp_buf = np.empty(n_steps, dtype=np.float32)
    done_infos: list[tuple[int, dict[str, Any]]] = []
    policy.set_training_mode(False)
    obs_row = np.empty((1, *space.shape), dtype=space.dtype)  # the lean loop's (n_envs, obs_dim) batch, n = 1
    obs_row[0] = last_obs
    with th.no_grad():
        for t in range(n_steps):
            actions, values, log_probs = policy.act_batch(obs_row, noise[t:t + 1])
            obs_buf[t] = obs_row[0]
            act_buf[t] = actions[0]
            val_buf[t] = values.flatten()[0]
            logp_buf[t] = log_probs[0]
            obs, rew_buf[t], terminated, truncated, info = env.step(np.clip(actions, low, high)[0])
            done = terminated or truncated
            done_buf[t] = done
            info["TimeLimit.truncated"] = truncated and not terminated
            if done:  # as DummyVecEnv: keep the final observation, then the automatic reset
                info["terminal_observation"] = obs
                obs, _ = env.reset()
                done_infos.append((t, info))
            obs_row = np.empty((1, *space.shape), dtype=space.dtype)
            obs_row[0] = obs
    return EpisodeTrace(obs_buf, act_buf, rew_buf, done_buf, val_buf, logp_buf, obs_row[0].copy(), done_infos)


def noise_seed(seed: int, episode: int) -> int:
    """The 63-bit seed of the action noise of training episode ``episode`` of a run seeded ``seed``."""
    ss = np.random.SeedSequence([int(seed), int(episode), ACTION_NOISE_STREAM])
    return int(ss.generate_state(1, np.uint64)[0] >> np.uint64(1))


def episode_noise(model: CurriculumPPO, n_steps: int) -> list[th.Tensor]:
    """Each env's action noise of this round: (n_steps, action_dim) standard normals per env.

    Env ``j`` plays episode ``driver.current.choices[j].episode``; its noise comes from a
    torch generator seeded by :func:`noise_seed` of the run seed and that episode, so it
    does not depend on torch's global generator, on the other envs or on the process.
    """
    driver = model.driver
    dim = int(np.prod(model.action_space.shape))
    out = []
    for c in driver.current.choices:
        gen = th.Generator().manual_seed(noise_seed(driver.seed, c.episode))
        out.append(th.randn((n_steps, dim), generator=gen, dtype=th.float32))
    return out


def plays_episodes(env: Any) -> bool:
    """Whether ``env`` plays whole episodes in worker processes (then :func:`collect_rollout` runs).

    Such a VecEnv (:class:`training.runs.episode_workers.EpisodeWorkerVecEnv`) says so with its
    ``plays_episodes`` attribute: the algorithm asks, it does not import the run's machinery.
    """
    return getattr(type(env), "plays_episodes", False) is True


def _bootstrap(model: CurriculumPPO, rewards: np.ndarray, info: dict[str, Any], j: int) -> None:
    """A timeout's reward += γ V(terminal observation), as SB3 and the lean loop add it (SB3 #633)."""
    if info.get("terminal_observation") is not None and info.get("TimeLimit.truncated", False):
        pol = model.policy
        terminal_obs = pol.obs_to_tensor(info["terminal_observation"])[0]
        terminal_value = pol.predict_values(terminal_obs)[0]
        rewards[j] += model.gamma * terminal_value


def collect_rollout(model: CurriculumPPO, env: Any, callback: BaseCallback, rollout_buffer: RolloutBuffer,
                    n_rollout_steps: int) -> bool:
    """Fill ``rollout_buffer`` with every env's episode played in its worker (see the module docstring).

    Parameters
    ----------
    model : the algorithm (its policy, driver, ``_last_obs``, ``_last_episode_starts``, counters).
    env : the :class:`training.runs.episode_workers.EpisodeWorkerVecEnv`.
    callback : the callback of ``learn``; callbacks acting on every step cannot run here
        (the steps happen in the workers) and are refused.
    rollout_buffer : SB3's rollout buffer (its arrays are written in place).
    n_rollout_steps : steps per env.

    Returns
    -------
    False when a callback stopped training during the rollout, else True.
    """
    assert model._last_obs is not None, "No previous observation was provided"
    if acts_every_step(callback):
        raise ValueError("--vec-env episodes plays the episodes in worker processes: callbacks that act on "
                         "every step cannot run there (use --vec-env dummy)")
    pol = model.policy
    pol.set_training_mode(False)
    rollout_buffer.reset()
    callback.on_rollout_start()
    n, buf = env.num_envs, rollout_buffer
    last_obs = np.asarray(model._last_obs)
    noises = episode_noise(model, n_rollout_steps)
    traces = env.play_episodes(pol, last_obs, noises, n_rollout_steps)
    with th.no_grad():
        for j, tr in enumerate(traces):
            buf.observations[:, j] = tr.observations
            buf.actions[:, j] = tr.actions.reshape((n_rollout_steps, buf.action_dim))
            buf.values[:, j] = tr.values
            buf.log_probs[:, j] = tr.log_probs
            buf.episode_starts[0, j] = model._last_episode_starts[j]
            buf.episode_starts[1:, j] = tr.dones[:-1]
        buf.rewards[:] = np.stack([tr.rewards for tr in traces], axis=1)
        dones_all = np.stack([tr.dones for tr in traces], axis=1)
        # The lean loop's per-step order: the counter, the step event, then (on a done
        # step) the Monitor statistics env by env and each timeout's bootstrap.
        done_at: dict[int, dict[int, dict[str, Any]]] = {}
        for j, tr in enumerate(traces):
            for t, info in tr.done_infos:
                done_at.setdefault(t, {})[j] = info
        for t in range(n_rollout_steps):
            model.num_timesteps += n
            if not callback.on_step():
                return False
            if t in done_at:
                infos = [done_at[t].get(j, {}) for j in range(n)]
                model._update_info_buffer(infos, dones_all[t])
                for j, info in done_at[t].items():
                    _bootstrap(model, buf.rewards[t], info, j)
        buf.pos = n_rollout_steps
        buf.full = buf.pos == buf.buffer_size
        new_obs = np.stack([tr.final_obs for tr in traces])
        dones = dones_all[-1].copy()
        model._last_obs, model._last_episode_starts = new_obs, dones
        values = pol.predict_values(obs_as_tensor(new_obs, model.device))
    rollout_buffer.compute_returns_and_advantage(last_values=values, dones=dones)
    callback.update_locals(locals())
    callback.on_rollout_end()
    return True
