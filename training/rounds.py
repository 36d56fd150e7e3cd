"""Rounds of one episode per environment, with the level hand-over made explicit.

SB3's VecEnv resets an environment the moment its episode ends, inside ``step`` and
before any callback runs. At that moment the curriculum cannot know the next level yet:
PLR needs the score of the episode that just ended and ActiveRL needs the critic *after*
the PPO update. So training runs in *rounds*:

1. ``n_steps`` = the episode length, so a rollout is exactly one episode in each env;
2. :class:`ExplicitLevelReset` (inside every env, also in subprocesses) turns the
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

from dataclasses import dataclass, field
from typing import Any, Callable

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecEnv

from training.curricula import LevelChoice, LevelContext, LevelSampler
from training.normalization import ObservationNormalizer
from training.plr import trajectory_score

#: SeedSequence stream ids (kept apart from each other and from the env's own streams).
EPISODE_SEED_STREAM = 0x5EED
START_DAY_STREAM = 0xDA7
DAYS_PER_YEAR = 365
#: Tolerance of the check that the env applied exactly the chosen level.
LEVEL_ATOL = 1e-9
#: Consecutive failed rounds after which training gives up.
MAX_CONSECUTIVE_FAILURES = 10
#: Characters of an EnergyPlus error kept in levels.csv.
ERROR_CHARS = 300


def _is_energyplus_error(exc: BaseException) -> bool:
    from training.simulation import EnergyPlusError

    return isinstance(exc, EnergyPlusError)


def episode_seed(seed: int, episode: int) -> int:
    """The OU-noise seed of training episode ``episode`` of a run seeded ``seed``."""
    ss = np.random.SeedSequence([int(seed), int(episode), EPISODE_SEED_STREAM])
    return int(ss.generate_state(1)[0] & 0x7FFFFFFF)


def episode_start_day(seed: int, episode: int) -> int:
    """The start day (1..365) of training episode ``episode`` for windowed episodes."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(episode), START_DAY_STREAM]))
    return int(rng.integers(1, DAYS_PER_YEAR + 1))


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

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):  # noqa: D102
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

    def step(self, action):  # noqa: D102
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


@dataclass
class RoundRecord:
    """What one round played: the choices and what the envs reported."""

    choices: list[LevelChoice]
    reset_infos: list[dict[str, Any]]
    timesteps_start: int
    scores: list[float] = field(default_factory=list)
    returns: list[float] = field(default_factory=list)
    lengths: list[int] = field(default_factory=list)
    updated: bool = True
    failures: list[str | None] = field(default_factory=list)
    first_weather: np.ndarray | None = None  # (n, 5) normalised weather of each first obs

    @property
    def failed(self) -> bool:
        """True when an episode of the round died in EnergyPlus (the round is discarded)."""
        return any(f is not None for f in self.failures)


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
    on_round_end : called with each finished RoundRecord (writes levels.csv).
    """

    def __init__(self, curriculum: LevelSampler, normalizer: ObservationNormalizer, seed: int,
                 base_obs: np.ndarray, base_config: np.ndarray, episode_days: int | None,
                 base_level_fn: Callable[[int], np.ndarray],
                 calendar_fn: Callable[[int], tuple[float, ...]] | None = None,
                 score_function: str = "value_loss",
                 on_round_end: Callable[[RoundRecord], None] | None = None) -> None:
        self.curriculum, self.normalizer, self.seed = curriculum, normalizer, int(seed)
        self.base_obs = np.asarray(base_obs, np.float32)
        self.base_config = np.asarray(base_config, float)
        self.episode_days = episode_days
        self.base_level_fn, self.calendar_fn = base_level_fn, calendar_fn
        self.score_function = score_function
        self.on_round_end = on_round_end
        self.current: RoundRecord | None = None
        self.after_update: Callable[["CurriculumPPO"], bool] | None = None
        self.consecutive_failures = 0

    def start_day(self, episode: int) -> int:
        """Start day of a training episode (1 for full years)."""
        return 1 if self.episode_days is None else episode_start_day(self.seed, episode)

    def s0(self, episode: int) -> np.ndarray:
        """Normalised s0 = [φ0, s̄0] of the episode's window."""
        day = self.start_day(episode)
        s0 = self.base_obs.copy()
        s0[list(self.normalizer.weather_index)] = np.asarray(self.base_level_fn(day), np.float32)
        if self.calendar_fn is not None and self.episode_days is not None:
            names = self.normalizer.names
            for name, value in zip(("month", "day", "hour", "day_of_week"), self.calendar_fn(day)):
                if name in names:
                    i = names.index(name)
                    s0[i] = self.normalizer.normalize_entry(i, value)
        return s0

    def begin_round(self, model: "CurriculumPPO", env: VecEnv) -> RoundRecord:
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
            if self.episode_days is not None:
                opt["start_day"] = self.start_day(c.episode)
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
        for c, info, opt in zip(choices, infos, options):
            if info.get("deferred"):
                raise RuntimeError(f"episode {c.episode}: the env deferred an explicit reset")
            if "energyplus_error" in info:  # died in the warm-up: end_round discards the round
                if c.phi is None:
                    c.phi = np.asarray(self.base_level_fn(self.start_day(c.episode)), float)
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

    def end_round(self, model: "CurriculumPPO", env: VecEnv) -> RoundRecord:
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
            if self.on_round_end is not None:
                self.on_round_end(rec)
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
        if self.on_round_end is not None:
            self.on_round_end(rec)
        return rec


class CurriculumPPO(PPO):
    """PPO whose rollouts are curriculum rounds (see the module docstring).

    Set :attr:`driver` before ``learn``. ``driver.after_update(model) -> bool`` runs after
    each round's update (evaluation, checkpoints); returning False stops training
    before the next round.
    """

    driver: RoundDriver | None = None
    _stop = False

    def _excluded_save_params(self) -> list[str]:
        # The driver holds the curriculum, closures and the evaluation env: run state
        # that belongs in checkpoints (JSON), never in the model zip's pickled data.
        return [*super()._excluded_save_params(), "driver", "_stop"]

    def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps):  # noqa: D102
        if self.driver is None:
            raise RuntimeError("CurriculumPPO.driver is not set")
        if self._stop:
            return False
        self.driver.begin_round(self, env)
        ok = super().collect_rollouts(env, callback, rollout_buffer, n_rollout_steps)
        if ok:
            self.driver.end_round(self, env)
        return ok

    def train(self) -> None:  # noqa: D102
        rec = self.driver.current
        if rec is not None and not rec.updated:
            # Robust PLR: the new-level round is scored but θ and the optimiser state
            # stay exactly as they are (no zero-gradient Adam step).
            self.logger.record("train/skipped_update", 1)
        else:
            super().train()
        if self.driver.after_update is not None and not self.driver.after_update(self):
            self._stop = True
