"""Rounds of one episode per environment, with the level hand-over made explicit.

SB3's VecEnv resets an environment the moment its episode ends, inside ``step`` and
before any callback runs. At that moment the curriculum cannot know the next level yet:
PLR needs the score of the episode that just ended and ActiveRL needs the critic *after*
the PPO update. So training runs in *rounds*:

1. ``n_steps`` = the episode length, so a rollout is exactly one episode in each env;
2. :class:`training.env.wrappers.ExplicitLevelReset` (inside every env, also in subprocesses) turns the
   VecEnv's automatic reset into a cheap no-op (no EnergyPlus run is started) that
   returns a placeholder observation and forbids ``step`` until a real reset;
3. before each rollout :class:`CurriculumPPO` asks the curriculum for the round's levels
   and resets every env explicitly with ``options={"level" or "config", "seed",
   "start_day"}``; the env's reset ``info["level"]`` is checked against the choice;
4. after the rollout each env's column of the rollout buffer is scored and the score
   is recorded for the level that env played (same index), then PPO updates θ unless
   the curriculum says this round must not (RPLR's new levels).

The placeholder never reaches the policy: it only sits in ``_last_obs`` between the
end of a rollout and the explicit reset, and the value SB3 computes from it for
bootstrapping is masked by ``done``.

EnergyPlus can die on an extreme level (e.g. DR's 57 degC and 800 W/m2 of direct sun,
day and night: the attic leaves EnergyPlus' temperature bounds). The wrapper then ends
that episode (``truncated``), keeps the error in its ``failure`` attribute and fills the
rest of the rollout with inert transitions; the driver discards the whole round (no
update, no scores recorded, the timestep counter rolled back so the budget counts only
completed rounds) and writes the episodes to levels.csv with status ``failed`` /
``discarded``. The next round draws new levels.
"""
from __future__ import annotations

from typing import Any
from collections.abc import Callable

import math

import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.utils import explained_variance
from stable_baselines3.common.vec_env import VecEnv

from training.learning.round_callbacks import RoundRecord, fire_round_end, fire_update_end
from training.learning.curricula import LevelContext, LevelSampler
from training.env.normalization import ObservationNormalizer
from training.learning import episode_rollout, lean_rollout
from training.learning.lean_ppo import adapt_kl_coef, lean_update, record_loss_means
from training.learning.plr import trajectory_score
from weatherfit.variables import DAYS_PER_YEAR

#: SeedSequence stream ids (kept apart from each other and from the env's own streams).
EPISODE_SEED_STREAM = 0x5EED
START_DAY_STREAM = 0xDA7
#: Tolerance of the check that the env applied exactly the chosen level.
LEVEL_ATOL = 1e-9
#: Consecutive failed rounds after which training gives up.
MAX_CONSECUTIVE_FAILURES = 10
#: How a run computes: "lean" (:mod:`training.learning.lean_ppo` and the lean rollout
#: loop, new runs) or "sb3" (SB3's machinery, the runs made before; bit for bit as then).
ARITHMETICS: tuple[str, ...] = ("lean", "sb3")


def episode_seed(seed: int, episode: int) -> int:
    """The OU-noise seed of training episode ``episode`` of a run seeded ``seed``."""
    ss = np.random.SeedSequence([int(seed), int(episode), EPISODE_SEED_STREAM])
    return int(ss.generate_state(1)[0] & 0x7FFFFFFF)


def episode_start_day(seed: int, episode: int) -> int:
    """The start day (1..365) of training episode ``episode`` for windowed episodes."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(episode), START_DAY_STREAM]))
    return int(rng.integers(1, DAYS_PER_YEAR + 1))


class RoundDriver:
    """Chooses, hands over and scores the levels of each round.

    Parameters
    ----------
    curriculum : the level sampler.
    normalizer : the observation normaliser (φ positions).
    seed : run seed (episode seeds and start days derive from it).
    base_obs : normalised base first observation (start day 1), s0 of the ascent.
    base_config : (5, 3) base configuration (vanilla episodes reset with it).
    episode_days : None (full years from Jan 1) or the window length (random start).
    base_level_fn : start day -> φ0 of that window (the base weather at its first hour).
    calendar_fn : start day -> (month, day, hour, day_of_week) of the window's first
        observation, written into s0's calendar entries (None: keep base_obs').
    score_function : PLR score kind.
    anchor_level_fn : start day -> φ0 the ascent starts from, when it is not the base
        level (``TrainConfig.anchor="first-observation"``); None: ``base_level_fn``.

    Notes
    -----
    :meth:`end_round` returns the finished :class:`RoundRecord`; the model hands it to
    the ``on_round_end`` of its round callbacks (:mod:`training.learning.round_callbacks`).
    """

    def __init__(self, curriculum: LevelSampler, normalizer: ObservationNormalizer, seed: int,
                 base_obs: np.ndarray, base_config: np.ndarray, episode_days: int | None,
                 base_level_fn: Callable[[int], np.ndarray],
                 calendar_fn: Callable[[int], tuple[float, ...]] | None = None,
                 score_function: str = "value_loss",
                 anchor_level_fn: Callable[[int], np.ndarray] | None = None) -> None:
        self.curriculum, self.normalizer, self.seed = curriculum, normalizer, int(seed)
        self.anchor_level_fn = anchor_level_fn
        self.base_obs = np.asarray(base_obs, np.float32)
        self.base_config = np.asarray(base_config, float)
        self.episode_days = episode_days
        self.base_level_fn, self.calendar_fn = base_level_fn, calendar_fn
        self.score_function = score_function
        self.current: RoundRecord | None = None
        self.consecutive_failures = 0

    def start_day(self, episode: int) -> int:
        """Start day of a training episode (1 for full years)."""
        return 1 if self.episode_days is None else episode_start_day(self.seed, episode)

    def s0(self, episode: int) -> np.ndarray:
        """Normalised s0 = [φ0, s̄0] of the episode's window."""
        day = self.start_day(episode)
        s0 = self.base_obs.copy()
        phi0 = (self.anchor_level_fn or self.base_level_fn)(day)
        s0[list(self.normalizer.weather_index)] = np.asarray(phi0, np.float32)
        if self.calendar_fn is not None and self.episode_days is not None:
            names = self.normalizer.names
            for name, value in zip(("month", "day", "hour", "day_of_week"), self.calendar_fn(day), strict=False):
                if name in names:
                    i = names.index(name)
                    s0[i] = self.normalizer.normalize_entry(i, value)
        return s0

    def begin_round(self, model: CurriculumPPO, env: VecEnv) -> RoundRecord:
        """Choose the round's levels and reset every env with its own."""
        n = env.num_envs
        first = self.curriculum.episode
        context = LevelContext(
            s0=np.stack([self.s0(first + j) for j in range(n)]),
            phi_index=self.normalizer.weather_index,
            uncertainty_fn=model.policy.value_uncertainty, module=model.policy)
        choices = self.curriculum.next_levels(n, context)
        if [c.episode for c in choices] != list(range(first, first + n)):
            raise RuntimeError(f"curriculum numbered the round {[c.episode for c in choices]}, "
                               f"expected {list(range(first, first + n))}")
        options = []
        for c in choices:
            opt: dict[str, Any] = {"seed": episode_seed(self.seed, c.episode)}
            if c.start_day is None:  # a new level: anchored at its own episode's first hour
                c.start_day = self.start_day(c.episode)
            if self.episode_days is not None:
                # A replay starts where its level was made: same first hour, same μ.
                opt["start_day"] = c.start_day
            if c.phi is None:
                opt["config"] = self.base_config.copy()
            else:
                # Clip at reset too: the env rejects levels outside [0, 1].
                c.phi = np.clip(np.asarray(c.phi, float), 0.0, 1.0)
                opt["level"] = c.phi.copy()
            options.append(opt)
        env.set_options(options)
        obs = env.reset()
        infos = list(env.reset_infos)
        for c, info, opt in zip(choices, infos, options, strict=True):
            if info.get("deferred"):
                raise RuntimeError(f"episode {c.episode}: the env deferred an explicit reset")
            if "energyplus_error" in info:  # died in the warm-up: end_round discards the round
                if c.phi is None:
                    c.phi = np.asarray(self.base_level_fn(c.start_day), float)
                info["config"] = opt.get("config", np.full((len(c.phi), 3), np.nan))
                continue
            applied = np.asarray(info["level"], float)
            if c.phi is None:
                c.phi = applied.copy()  # the base level of this window
            elif not np.allclose(applied, c.phi, atol=LEVEL_ATOL, rtol=0):
                raise RuntimeError(f"episode {c.episode}: env applied level {applied.tolist()}, "
                                   f"curriculum chose {c.phi.tolist()}")
        model._last_obs = obs
        model._last_episode_starts = np.ones(n, dtype=bool)
        self.current = RoundRecord(choices, infos, int(model.num_timesteps),
                                   first_weather=self.normalizer.phi(np.asarray(obs)))
        return self.current

    def end_round(self, model: CurriculumPPO, env: VecEnv) -> RoundRecord:
        """Check the rollout was one whole episode per env; score and record each."""
        rec, buf = self.current, model.rollout_buffer
        n = buf.n_envs
        rec.failures = list(env.get_attr("failure"))
        if rec.failed:
            self.consecutive_failures += 1
            if self.consecutive_failures >= MAX_CONSECUTIVE_FAILURES:
                raise RuntimeError(f"{self.consecutive_failures} rounds in a row failed in EnergyPlus; "
                                   f"last error: {next(f for f in rec.failures if f)}")
            model.num_timesteps = rec.timesteps_start  # only completed rounds count
            model.logger.record("rollout/failed_round", 1)
            nan = float("nan")
            rec.scores, rec.returns, rec.lengths = [nan] * n, [nan] * n, [0] * n
            rec.updated = False
            return rec
        self.consecutive_failures = 0
        starts = np.asarray(buf.episode_starts)
        if not (starts[0].all() and not starts[1:].any() and np.asarray(model._last_episode_starts).all()):
            raise RuntimeError(
                f"a rollout of {buf.buffer_size} steps was not exactly one episode per env; "
                "n_steps must equal the episode length (24 x episode_days at 1 step per hour)")
        episodes = list(model.ep_info_buffer)[-n:]
        rec.scores = [trajectory_score(buf.returns[:, j], buf.values[:, j], self.score_function)
                      for j in range(n)]
        rec.returns = [float(e["r"]) for e in episodes]
        rec.lengths = [int(e["l"]) for e in episodes]
        self.curriculum.record(rec.choices, rec.scores)
        rec.updated = self.curriculum.round_updates(rec.choices)
        return rec


#: log(sqrt(2 pi)), for the diagonal Gaussian's log-density and entropy.
_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


def rllib_ppo_loss(mean: th.Tensor, log_std: th.Tensor, values: th.Tensor, actions: th.Tensor,
                   old_log_prob: th.Tensor, old_mean: th.Tensor, old_log_std: th.Tensor,
                   advantages: th.Tensor, returns: th.Tensor, *, clip_range: float,
                   vf_coef: float, ent_coef: float, kl_coef: float,
                   vf_loss_clip: float | None) -> tuple[th.Tensor, dict[str, th.Tensor]]:
    """RLlib 2.2's PPO loss (``ppo_torch_policy.loss``) for a diagonal Gaussian policy.

    Parameters
    ----------
    mean, log_std : the current policy's action mean (B, A) and log std (A,) or (B, A).
    values : (B,) the critic's current predictions.
    actions, old_log_prob : (B, A) actions taken and (B,) their log-probability when taken.
    old_mean, old_log_std : the acting policy's mean and log std (for the KL penalty).
    advantages, returns : (B,) advantages (already standardised) and value targets.
    clip_range, vf_coef, ent_coef, kl_coef : ε, value-loss and entropy weights, KL weight.
    vf_loss_clip : clamp of each squared value error (RLlib ``vf_clip_param``; None: off).

    Returns
    -------
    (loss, stats): the scalar loss and detached statistics (policy_loss, value_loss,
    entropy, kl, approx_kl, clip_fraction).
    """
    inv_std = th.exp(-log_std)
    logp = (-0.5 * ((actions - mean) * inv_std) ** 2 - log_std - _LOG_SQRT_2PI).sum(-1)
    log_ratio = logp - old_log_prob
    ratio = th.exp(log_ratio)
    surrogate = th.min(advantages * ratio, advantages * th.clamp(ratio, 1.0 - clip_range, 1.0 + clip_range))
    vf_loss = (values - returns) ** 2
    if vf_loss_clip is not None:
        vf_loss = th.clamp(vf_loss, 0.0, vf_loss_clip)
    entropy = th.broadcast_to(log_std + 0.5 + _LOG_SQRT_2PI, mean.shape).sum(-1)
    # KL(old || new) of diagonal Gaussians, summed over action dimensions.
    kl = (log_std - old_log_std + (th.exp(2.0 * old_log_std) + (old_mean - mean) ** 2) * inv_std ** 2 / 2.0
          - 0.5).sum(-1).mean()
    loss = (-surrogate + vf_coef * vf_loss - ent_coef * entropy).mean()
    if kl_coef > 0.0:
        loss = loss + kl_coef * kl
    with th.no_grad():
        stats = {"policy_loss": -surrogate.mean(), "value_loss": vf_loss.mean(), "entropy": entropy.mean(),
                 "kl": kl.detach(), "approx_kl": ((ratio - 1.0) - log_ratio).mean(),
                 "clip_fraction": ((ratio - 1.0).abs() > clip_range).float().mean()}
    return loss, stats


class CurriculumPPO(PPO):
    """PPO whose rollouts are curriculum rounds (see the module docstring).

    ``driver`` (a :class:`RoundDriver`) chooses, hands over and scores each round's
    levels. The run's extras are callbacks passed to ``learn``: every
    :class:`training.learning.round_callbacks.RoundCallback` in it gets ``on_round_end(record)`` once
    the round is scored and ``on_update_end()`` after its update; one returning False
    stops training before the next round.

    ``update="rllib"`` (default) replaces SB3's ``PPO.train`` by the loss of RLlib 2.2's
    ``ppo_torch_policy`` (what the original code ran):

    * advantages standardised once over the whole train batch (SB3: per minibatch);
    * per epoch one random permutation, cut into ``batch_size`` minibatches; the
      remainder (fewer than ``batch_size`` samples) is left out, as RLlib does;
    * loss = mean(-min(r A, clip(r) A) + vf_coef · min((V - R)², vf_loss_clip)
      - ent_coef · H) + kl_coef · mean KL(π_old || π_new), the KL analytic for the
      diagonal Gaussian, π_old recomputed once per update (eval mode, as it acted);
    * after the update ``kl_coef`` adapts (:func:`adapt_kl_coef`) from the mean KL
      over all minibatches of all epochs (RLlib's learner statistics);
    * gradient-norm clipping only when ``max_grad_norm`` is set (RLlib: none).

    The minibatch loop indexes tensors gathered once per update (no SB3 RolloutBuffer
    generator, no torch.distributions objects), so its Python cost per minibatch is a
    few tensor calls.
    """

    driver: RoundDriver | None = None
    _stop = False
    #: The callback of the running ``learn`` (its round callbacks get the round events).
    _round_callback: Any = None

    def __init__(self, *args: Any, driver: RoundDriver | None = None, update: str = "rllib",
                 vf_loss_clip: float | None = 10.0, kl_coef: float = 0.2, kl_target: float = 0.01,
                 arithmetic: str = "sb3", **kwargs: Any) -> None:
        if arithmetic not in ARITHMETICS:
            raise ValueError(f"arithmetic must be one of {ARITHMETICS}, got {arithmetic!r}")
        if arithmetic == "lean" and update != "rllib":
            raise ValueError("the lean arithmetic computes the rllib loss; SB3's loss runs with arithmetic='sb3'")
        self.driver = driver
        self.update = update
        self.arithmetic = arithmetic
        self.vf_loss_clip = None if vf_loss_clip is None else float(vf_loss_clip)
        self.kl_coef_init = float(kl_coef)
        self.kl_coef = float(kl_coef)
        self.kl_target = float(kl_target)
        super().__init__(*args, **kwargs)

    def _excluded_save_params(self) -> list[str]:
        # The driver holds the curriculum, closures and the evaluation env: run state
        # that belongs in checkpoints (JSON), never in the model zip's pickled data.
        return [*super()._excluded_save_params(), "driver", "_stop", "update_threads", "_round_callback"]

    def algorithm_state(self) -> dict[str, float]:
        """What a checkpoint must hold beyond the policy and optimiser (the KL coefficient)."""
        return {"kl_coef": self.kl_coef}

    def load_algorithm_state(self, state: dict[str, float]) -> None:
        """Restore :meth:`algorithm_state`'s output."""
        self.kl_coef = float(state.get("kl_coef", self.kl_coef_init))

    #: torch threads of the PPO update (None: leave torch's setting alone). Acting, level
    #: generation and evaluation run one sample (or a few) at a time and use one thread:
    #: a second one only adds a barrier per layer, which costs milliseconds per step
    #: when the other core is busy (measured: a fake-env year 6 s with 1, 22 s with 2).
    update_threads: int | None = None

    #: Run the PPO update's Adam steps with PyTorch's multi-tensor ("foreach") kernels:
    #: the same arithmetic as the per-parameter loop, bit for bit (tested), in fewer
    #: Python-level calls -- a 2.4x faster step for this network, where the per-tensor loop
    #: was a fifth of each minibatch. The optimiser's saved options are left as they were.
    optimizer_foreach: bool = True

    def _threads(self, n: int | None) -> None:
        if n is not None and th.get_num_threads() != n:
            th.set_num_threads(n)

    def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps):
        """One round: choose and hand over the levels, play one episode per env, score them."""
        if self.driver is None:
            raise RuntimeError("CurriculumPPO.driver is not set")
        if self._stop:
            return False
        self._threads(1 if self.update_threads is not None else None)
        self._round_callback = callback
        self.driver.begin_round(self, env)
        if self.arithmetic == "lean" and lean_rollout.supported(self, env, rollout_buffer):
            # --vec-env episodes: each env's episode played whole in its worker process
            collect = episode_rollout.collect_rollout if episode_rollout.plays_episodes(env) else \
                lean_rollout.collect_rollout
            ok = collect(self, env, callback, rollout_buffer, n_rollout_steps)
        else:
            ok = super().collect_rollouts(env, callback, rollout_buffer, n_rollout_steps)
        if ok:
            fire_round_end(callback, self.driver.end_round(self, env))
        return ok

    def train(self) -> None:
        """Update θ (unless the round says not to), then fire the round callbacks' update event."""
        rec = self.driver.current if self.driver is not None else None
        if rec is not None and not rec.updated:
            # Robust PLR: the new-level round is scored but θ and the optimiser state
            # stay exactly as they are (no zero-gradient Adam step).
            self.logger.record("train/skipped_update", 1)
        else:
            self._threads(self.update_threads)
            groups = self.policy.optimizer.param_groups
            saved = [g.get("foreach") for g in groups]
            if self.optimizer_foreach and isinstance(self.policy.optimizer, th.optim.Adam):
                for g in groups:
                    g["foreach"] = True
            try:
                if self.update == "sb3":
                    super().train()
                elif self.arithmetic == "lean":
                    lean_update(self)
                else:
                    self._rllib_update()
            finally:
                for g, f in zip(groups, saved, strict=True):
                    g["foreach"] = f
                self._threads(1 if self.update_threads is not None else None)
        if not fire_update_end(self._round_callback):
            self._stop = True

    # -- the RLlib loss ------------------------------------------------------------
    def _latents(self, obs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        pol = self.policy
        features = pol.extract_features(obs)
        if pol.share_features_extractor:
            return pol.mlp_extractor(features)
        pi_features, vf_features = features
        return pol.mlp_extractor.forward_actor(pi_features), pol.mlp_extractor.forward_critic(vf_features)

    def _rllib_update(self) -> None:
        pol, buf = self.policy, self.rollout_buffer
        if not isinstance(pol.action_dist, DiagGaussianDistribution):
            raise TypeError("update='rllib' needs a diagonal Gaussian policy (Box actions, no gSDE)")
        self._update_learning_rate(pol.optimizer)
        clip = float(self.clip_range(self._current_progress_remaining))
        clip_vf = None if self.clip_range_vf is None else float(self.clip_range_vf(self._current_progress_remaining))
        flat = RolloutBuffer.swap_and_flatten
        obs = th.as_tensor(flat(buf.observations)).float()
        actions = th.as_tensor(flat(buf.actions)).float()
        old_values = th.as_tensor(flat(buf.values)).flatten().float()
        old_logp = th.as_tensor(flat(buf.log_probs)).flatten().float()
        returns = th.as_tensor(flat(buf.returns)).flatten().float()
        adv = th.as_tensor(flat(buf.advantages)).flatten().float()
        if self.normalize_advantage and adv.numel() > 1:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        n = obs.shape[0]
        with th.no_grad():  # π_old: the policy as it acted (eval mode: dropout off)
            pol.set_training_mode(False)
            old_mean = pol.action_net(self._latents(obs)[0])
            old_log_std = pol.log_std.detach().clone()
        pol.set_training_mode(True)
        bs = self.batch_size
        n_batches = max(1, n // bs)
        bs = min(bs, n)
        params = list(pol.parameters())
        names = ("policy_loss", "value_loss", "entropy", "kl", "approx_kl", "clip_fraction")
        sums = th.zeros(len(names))
        count = 0
        stop = False
        for _epoch in range(self.n_epochs):
            perm = th.randperm(n)
            for b in range(n_batches):
                idx = perm[b * bs:(b + 1) * bs]
                latent_pi, latent_vf = self._latents(obs[idx])
                values = pol.value_net(latent_vf).flatten()
                if clip_vf is not None:  # SB3's prediction clip, off by default
                    values = old_values[idx] + th.clamp(values - old_values[idx], -clip_vf, clip_vf)
                loss, stats = rllib_ppo_loss(
                    pol.action_net(latent_pi), pol.log_std, values, actions[idx], old_logp[idx],
                    old_mean[idx], old_log_std, adv[idx], returns[idx], clip_range=clip,
                    vf_coef=self.vf_coef, ent_coef=self.ent_coef, kl_coef=self.kl_coef,
                    vf_loss_clip=self.vf_loss_clip)
                sums += th.stack([stats[k] for k in names])
                count += 1
                if self.target_kl is not None and float(stats["approx_kl"]) > 1.5 * self.target_kl:
                    stop = True  # SB3's optional early stop (off by default, as in RLlib)
                    break
                pol.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                if self.max_grad_norm is not None:
                    th.nn.utils.clip_grad_norm_(params, self.max_grad_norm)
                pol.optimizer.step()
            self._n_updates += 1
            if stop:
                break
        means = dict(zip(names, (sums / max(count, 1)).tolist(), strict=True))
        used = self.kl_coef
        if self.kl_coef > 0.0:
            self.kl_coef = adapt_kl_coef(self.kl_coef, means["kl"], self.kl_target)
        explained = explained_variance(buf.values.flatten(), buf.returns.flatten())
        log = self.logger.record
        record_loss_means(log, means, used, self.kl_coef)
        log("train/loss", float(loss.detach()))
        log("train/explained_variance", explained)
        log("train/std", float(th.exp(pol.log_std.detach()).mean()))
        log("train/n_updates", self._n_updates, exclude="tensorboard")
        log("train/clip_range", clip)
        log("train/minibatches", count)
