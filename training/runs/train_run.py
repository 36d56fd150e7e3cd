"""Train a PPO agent with one of the five curricula into a run folder.

``train(TrainConfig(...), out)`` is what ``python -m training --algo ...`` runs. The run
folder gets:

* ``model.zip`` — the final SB3 model (policy + optimiser);
* ``initial/`` — the untrained policy as an agent folder of its own (run.json named
  ``<name>-initial``, algo ``<algo>-initial``, model.zip), to evaluate against the final one;
* ``run.json`` — algorithm, seed, every hyperparameter (SB3 defaults included), the
  observation normaliser, the base first observation and configuration, the weather
  file's sha256, package versions, git commit, status and wall time;
* ``levels.csv`` — one row per training episode: level φ (``phi_*``, what the env
  applied), OU offsets μ (``mu_*``), source (base, uniform, ascent, replay), buffer index,
  whether the round updated θ, score, return, seed, start day (a replay starts on the
  day its level was made, so it has that episode's μ), status (ok / failed /
  discarded, with the EnergyPlus error) and ``first_obs_*``: the normalised weather of
  the episode's actual first observation (the warm-up's last hour: the OU noise starts at
  0 and reverts towards μ over τ, so this is close to φ only for the base level); for
  levels made by uncertainty ascent ``ascent_*``: the critic's uncertainty at φ0 and at
  the result, ‖∇φ uncertainty‖ at φ0, the regulariser γ‖φ − φ0‖ and ‖φ − φ0‖;
* ``progress.csv`` — SB3's log (one row per round);
* ``eval_curve.csv`` — timesteps, episode, scenario, reward_mean every ``eval_every``
  episodes (and at the start and the end);
* ``checkpoints/latest`` — see :mod:`training.runs.checkpoint`; ``resume=True`` continues
  from it bit-for-bit.

Episodes are full years (8760 hourly steps, as in the paper) unless ``episode_days`` asks
for windows with a start day drawn per episode from the run seed. A PPO rollout is one
whole episode in each of the ``n_envs`` environments (see :mod:`training.learning.curriculum_ppo`).
"""
from __future__ import annotations

import copy
import functools
import json
import math
import re
import time
import warnings
from dataclasses import asdict, dataclass, field, fields
from datetime import datetime, UTC
from pathlib import Path
from typing import Any
from collections.abc import Callable

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

from training.runs import run_files as rf
from training.env.building import DEFAULT_BUILDING
from training.runs.callbacks import (LEGACY_LEVEL_COLUMNS, LEVEL_COLUMNS, CurveEvalCallback,
                                     EpisodeProgressCallback, LevelsLogCallback, RoundHookCallback,
                                     RunCheckpointCallback, RunState, StopAfterEpisodes)
from training.learning.round_callbacks import RoundCallbackList, RoundRecord
from training.runs.checkpoint import latest_checkpoint, load_checkpoint
from training.learning.curricula import (LEGACY_CURRICULUM, CurriculumConfig, ascent_curricula, curriculum_names,
                                         make_sampler)
from training.env.normalization import NormalizeObservation, ObservationNormalizer
from training.learning.policy import MCDropoutPolicy
from training.learning.curriculum_ppo import ARITHMETICS, CurriculumPPO, RoundDriver
from training.env.wrappers import ExplicitLevelReset
from training.runs.run_folder import INITIAL_DIR, RunFolder, RunRecord, check_run_folder, read_run, write_run
from training.runs.run_lock import locked_run
from training.runs.eval_curve import CURVE_SETS, curve_scenarios
from weatherfit.plumbing.atomic import fsync_file
from weatherfit.plumbing.provenance import git_commit, package_versions, sha256_file
from weatherfit.variables import DAYS_PER_YEAR, HOURS_PER_DAY

#: A variant label (``TrainConfig.label``): one name part, no '-' (run names split on it).
LABEL_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._]*")

#: Reset seed of the base episode that gives s0 (any fixed value: the first observation
#: is the end of the warm-up, before the noise matters).
BASE_RESET_SEED = 0
BASE_RESET_TRIES = 5
#: Where the uncertainty ascent starts (``TrainConfig.anchor``): ``base``, the clean base
#: weather at the window's first hour (μ = 0 until the ascent moves); ``first-observation``,
#: the original code's: the weather of a real first observation of the base environment
#: (after the warm-up, with that episode's OU noise), so an ascent that does not move still
#: trains on a per-run offset μ (docs/environment.md, "Curriculum behaviours of the original").
ANCHORS: tuple[str, ...] = ("base", "first-observation")
#: The label a ``first-observation`` run gets when none is given (it is an ablation).
ANCHOR_LABEL = "firstobs"
#: SeedSequence stream of the base episode's reset seed under ``anchor="first-observation"``
#: (one noise draw per run seed, as each run of the original drew its own).
ANCHOR_SEED_STREAM = 0xA4C0
#: How the training envs run (:func:`make_vec_env`, ``TrainConfig.vec_env``).
VEC_ENVS: tuple[str, ...] = ("dummy", "subproc", "episodes")
#: The modes that step the envs in turn from one action stream: the same transitions bit
#: for bit, so a run made under one resumes under the other.
IN_TURN_VEC_ENVS: tuple[str, ...] = ("dummy", "subproc")

__all__ = ["LEGACY_LEVEL_COLUMNS", "LEVEL_COLUMNS", "PPOConfig", "PolicyConfig", "TrainConfig", "train"]


@dataclass
class PPOConfig:
    """PPO settings: the original code's (RLlib 2.2 PPO as the original ran it).

    The original (Demosthen/ActiveRL) trained with lr 5e-5, clip 0.3, γ 0.8, 40 SGD
    epochs of minibatch 128 over train batches of 26,280 transitions, and RLlib's
    defaults for the rest: GAE λ 1.0, value-loss coefficient 1.0, the value *loss*
    clipped at 10 (``vf_clip_param``), an adaptive KL penalty (coefficient 0.2,
    target 0.01), advantages standardised over the whole train batch, no gradient
    clipping, Adam with torch's eps. ``update="rllib"`` is that loss
    (:meth:`training.learning.curriculum_ppo.CurriculumPPO.train`); ``update="sb3"`` is SB3's own
    ``PPO.train`` (what runs made before this schedule used: their run.json lacks
    ``update`` and reads back as "sb3").

    Where this differs from RLlib 2.2 (SB3's machinery kept): the Gaussian's log std is
    a state-independent parameter (RLlib: a second output of the network); weights start
    from SB3's orthogonal init (RLlib: normc); each epoch draws a fresh permutation of
    all samples; a year's end is a truncation, bootstrapped with the critic's value of
    the last observation (RLlib's old-gym ``done`` ends it; with γ = 0.8 this weighs
    one step); Adam is torch's fused kernel (the same rule).

    Attributes
    ----------
    vf_loss_clip : RLlib's ``vf_clip_param``: each sample's squared value error is
        clamped to at most this (None: no clamp). Not SB3's ``clip_range_vf``, which
        clips the value *prediction* around the old one (kept as an option).
    kl_coef, kl_target : initial coefficient of the KL(old || new) penalty and its
        target; after each update the coefficient is ×1.5 when the update's mean KL
        exceeded 2·target and ×0.5 when it was below target/2 (0 disables).
    max_grad_norm : gradient-norm clip (None: none, as RLlib's default).
    adam_eps : Adam's eps (torch's default, as RLlib; SB3's default is 1e-5).
    """

    learning_rate: float = 5e-5
    clip_range: float = 0.3
    gamma: float = 0.8
    n_epochs: int = 40
    batch_size: int = 128
    gae_lambda: float = 1.0
    ent_coef: float = 0.0
    vf_coef: float = 1.0
    max_grad_norm: float | None = None
    normalize_advantage: bool = True
    clip_range_vf: float | None = None
    target_kl: float | None = None
    update: str = "rllib"
    vf_loss_clip: float | None = 10.0
    kl_coef: float = 0.2
    kl_target: float = 0.01
    adam_eps: float = 1e-8

    def __post_init__(self) -> None:
        if self.update not in PPO_UPDATES:
            raise ValueError(f"--ppo-update must be one of {PPO_UPDATES}, got {self.update!r}")
        if self.update == "sb3" and (self.kl_coef or self.vf_loss_clip is not None):
            raise ValueError("--ppo-update sb3 has no KL penalty or value-loss clip: "
                             "pass --kl-coef 0 --vf-loss-clip none, or use --ppo-update rllib")
        if self.n_epochs < 1 or self.batch_size < 1:
            raise ValueError(f"--n-epochs and --batch-size must be >= 1, got {self.n_epochs}, {self.batch_size}")
        if self.kl_coef < 0 or self.kl_target <= 0:
            raise ValueError(f"--kl-coef must be >= 0 and --kl-target > 0, got {self.kl_coef}, {self.kl_target}")


#: PPO update rules: the original's RLlib loss, or SB3's PPO.train unchanged.
PPO_UPDATES: tuple[str, ...] = ("rllib", "sb3")
#: What a run.json written before the model hash meant by its normalisation and clipping.
LEGACY_NORMALIZATION = "weatherfit"
LEGACY_CLIPPING = "bounds-table"
#: What a run.json written before the RLlib loss existed meant (SB3's loss and defaults).
LEGACY_PPO = {"update": "sb3", "vf_loss_clip": None, "kl_coef": 0.0, "adam_eps": 1e-5,
              "max_grad_norm": 0.5}


@dataclass
class PolicyConfig:
    """Network settings (the original code: 2 x 256, Tanh then Dropout(0.1), one shared trunk).

    The paper's text says ReLU and separate actor and critic networks; the original
    code (RLlib ``MODEL_DEFAULTS``: ``vf_share_layers=True``, ``fcnet_activation`` =
    Tanh + Dropout) is the default; ``activation="relu", shared_trunk=False`` is the
    paper's wording.
    """

    hidden_sizes: tuple[int, ...] = (256, 256)
    activation: str = "tanh"
    dropout: float = 0.1
    shared_trunk: bool = True
    ortho_init: bool = True
    log_std_init: float = 0.0


@dataclass
class TrainConfig:
    """One training run.

    Attributes
    ----------
    algo : vanilla, dr, rplr, activerl or activeplr.
    timesteps : environment steps to train for (rounded up to whole rounds).
    seed : fixes torch, numpy, the curriculum and the OU noise.
    episode_days : None = full-year episodes; else windows of this many days.
    n_envs : environments; > 1 runs them in subprocesses (default 3: with full years,
        3 x 8,760 = 26,280 transitions per update, the original's train batch).
    timesteps_per_hour : EnergyPlus fidelity of training (1, as in the paper).
    building : ``training.env.building.BUILDINGS`` key (``5zone``, the paper's 2.1.3 model,
        ``5zone-sinergym3.5.1`` or ``small_office``), or the absolute path of an own building's
        config file (``training.env.building.Building.from_config``).
    model_sha256 : sha256 of the building's model file (None: the building's, filled in).
    building_config : an own building's config as read from its file (None: filled in; a
        built-in building has none).
    normalization : observation normalisation (``training.env.normalization.NORMALIZATIONS``;
        None: the building's). Runs whose config lacks it used ``"weatherfit"``.
    weather_clipping : clipping of the perturbed weather (``training.env.weather.CLIPPINGS``;
        None: the building's). Runs whose config lacks it used ``"bounds-table"``.
    eval_every : training-curve evaluation every this many episodes (0 = never).
    eval_sets : scenario sets of the training curve ("phi0", "extreme"; default both, the
        paper's Fig. 3); ("phi0",) makes each evaluation one episode instead of six.
    eval_seed : reset seed of the evaluation episodes.
    eval_start_day : start day of evaluation episodes (windows); None = 1.
    checkpoint_every : checkpoint every this many episodes (0 = only at the end).
    label : names a variant of ``algo`` (e.g. ``"gamma0.005"`` for an ablation of the
        ascent's γ): evaluation reports the run as algorithm ``<algo>-<label>``, apart
        from ``algo``'s own runs; empty (default) for the algorithm as specified.
    anchor : the ascent's starting point s0 (:data:`ANCHORS`): ``"base"`` (default, and
        every run.json without the field) or ``"first-observation"`` (the original code's;
        ActiveRL and ActivePLR only; an ablation: without a label the run is labelled
        :data:`ANCHOR_LABEL`).
    arithmetic : how the run computes (``training.learning.curriculum_ppo.ARITHMETICS``):
        "lean" (default for new runs): the hand-written PPO update of
        :mod:`training.learning.lean_ppo` and the lean rollout loop, equivalent in
        learning to "sb3", not bit for bit; "sb3": SB3's machinery, as every run made
        before "lean" existed (their run.json lacks the field and reads back as "sb3", so
        they resume bit for bit). SB3's loss (``ppo.update="sb3"``) has only "sb3".
    vec_env : how the training envs run (:data:`VEC_ENVS`, :func:`make_vec_env`): "dummy"
        (default, and every run.json without the field) or "subproc" step them in turn
        from one stream of action noise (the same transitions bit for bit); "episodes" plays
        each env's whole episode in a worker process of its own, all in parallel, with
        per-episode action noise (:mod:`training.learning.episode_rollout`): reproducible
        and resumable bit for bit within the mode, equivalent in learning to the others,
        not bit-identical. Lean arithmetic only.
    torch_threads : torch intra-op threads of the PPO update (fixed so results are
        reproducible). Default 1: on this shared 2-core machine a second thread made one
        epoch of 205 minibatches 26 s instead of 1.4 s (each layer waits at a barrier for
        a thread the scheduler has given away). Acting, ascent and evaluation always use
        one thread.
    """

    algo: str
    timesteps: int
    seed: int = 0
    episode_days: int | None = None
    n_envs: int = 3
    timesteps_per_hour: int = 1
    building: str = DEFAULT_BUILDING
    model_sha256: str | None = None
    building_config: dict[str, Any] | None = None
    normalization: str | None = None
    weather_clipping: str | None = None
    eval_every: int = 10
    eval_sets: tuple[str, ...] = CURVE_SETS
    eval_seed: int = 0
    eval_start_day: int | None = None
    checkpoint_every: int = 10
    torch_threads: int = 1
    label: str = ""
    anchor: str = "base"
    arithmetic: str = "lean"
    vec_env: str = "dummy"
    ppo: PPOConfig = field(default_factory=PPOConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)

    def __post_init__(self) -> None:
        if self.algo not in curriculum_names():
            raise ValueError(f"--algo must be one of {curriculum_names()}, got {self.algo!r}")
        if self.timesteps < 1:
            raise ValueError(f"--timesteps must be >= 1, got {self.timesteps}")
        if self.episode_days is not None and not 1 <= self.episode_days <= DAYS_PER_YEAR:
            raise ValueError(f"--episode-days must be 1..365, got {self.episode_days}")
        if self.n_envs < 1:
            raise ValueError(f"--n-envs must be >= 1, got {self.n_envs}")
        self._resolve_environment()
        if self.label and not LABEL_PATTERN.fullmatch(self.label):
            raise ValueError(f"--label must be letters, digits, '.' or '_' (it becomes part of run "
                             f"and algorithm names), got {self.label!r}")
        if self.eval_every < 0 or self.checkpoint_every < 0:
            raise ValueError("--eval-every and --checkpoint-every must be >= 0")
        if self.anchor not in ANCHORS:
            raise ValueError(f"--anchor must be one of {ANCHORS}, got {self.anchor!r}")
        if self.anchor != "base":
            if self.algo not in ascent_curricula():
                raise ValueError(f"--anchor {self.anchor} changes only where the uncertainty ascent "
                                 f"starts ({', '.join(ascent_curricula())}); {self.algo} runs no ascent")
            self.label = self.label or ANCHOR_LABEL
        if self.arithmetic not in ARITHMETICS:
            raise ValueError(f"--arithmetic must be one of {ARITHMETICS}, got {self.arithmetic!r}")
        if self.arithmetic == "lean" and self.ppo.update != "rllib":
            raise ValueError(f"--arithmetic lean computes the rllib loss; --ppo-update {self.ppo.update} "
                             "needs --arithmetic sb3")
        if self.vec_env not in VEC_ENVS:
            raise ValueError(f"--vec-env must be one of {VEC_ENVS}, got {self.vec_env!r}")
        if self.vec_env == "episodes" and self.arithmetic != "lean":
            raise ValueError("--vec-env episodes plays the episodes with the lean rollout; "
                             f"--arithmetic {self.arithmetic} needs --vec-env dummy or subproc")
        self.curriculum = self.curriculum.resolved(self.algo)
        self.policy.hidden_sizes = tuple(int(h) for h in self.policy.hidden_sizes)
        self.eval_sets = tuple(self.eval_sets)
        unknown = [s for s in self.eval_sets if s not in CURVE_SETS]
        if unknown or not self.eval_sets:
            raise ValueError(f"--eval-scenarios must be some of {CURVE_SETS}, got {list(self.eval_sets)}")

    def _resolve_environment(self) -> None:
        """Check the building and fill in its model hash, normalisation and clipping."""
        from training.env.building import building_key, get_building
        from training.env.normalization import NORMALIZATIONS
        from training.env.weather import CLIPPINGS

        self.building = building_key(self.building)  # a key or a config's absolute path; one line if neither
        b = get_building(self.building)
        if b.config is not None:
            if self.building_config is None:
                self.building_config = b.config_dict
            elif self.building_config != b.config_dict:
                raise ValueError(f"building {self.building}: the config file changed since the run was made "
                                 f"(recorded {json.dumps(self.building_config, sort_keys=True)}); restore it")
        actual = b.model_sha256()  # hashed once: a user building's model is read from disk
        if self.model_sha256 is None:
            self.model_sha256 = actual
        elif self.model_sha256 != actual:
            raise ValueError(f"building {self.building!r}: model sha256 {self.model_sha256} is not this code's "
                             f"{actual} ({b.model_origin()})")
        self.normalization = self.normalization or b.normalization
        if self.normalization not in NORMALIZATIONS:
            raise ValueError(f"--normalization must be one of {sorted(NORMALIZATIONS)}, got {self.normalization!r}")
        self.weather_clipping = self.weather_clipping or b.weather_clipping
        if self.weather_clipping not in CLIPPINGS:
            raise ValueError(f"--weather-clipping must be one of {CLIPPINGS}, got {self.weather_clipping!r}")

    @property
    def episode_steps(self) -> int:
        """Agent steps (hours) per episode."""
        return HOURS_PER_DAY * (self.episode_days or DAYS_PER_YEAR)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (recorded in run.json, compared on resume)."""
        d = asdict(self)
        d["policy"]["hidden_sizes"] = list(self.policy.hidden_sizes)
        d["eval_sets"] = list(self.eval_sets)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        """Inverse of :meth:`to_dict`."""
        d = dict(d)
        from training.env.building import building_of_record

        # Runs recorded before the building option ran the small office; before the model
        # hash, "5zone" was the Sinergym 3.5.1 model, normalised and clipped as it was then.
        d["building"] = building_of_record(d.get("building"), d.get("model_sha256"))
        if d.get("model_sha256") is None:
            d.setdefault("normalization", LEGACY_NORMALIZATION)
            d.setdefault("weather_clipping", LEGACY_CLIPPING)
        # Runs recorded before the lean arithmetic ran SB3's machinery (resumed as they ran).
        d.setdefault("arithmetic", "sb3")
        # Runs recorded before the episodes mode stepped their envs in turn.
        d.setdefault("vec_env", "dummy")
        sub = {"ppo": PPOConfig, "policy": PolicyConfig, "curriculum": CurriculumConfig}
        for key, klass in sub.items():
            names = {f.name for f in fields(klass)}
            given = {k: v for k, v in d.get(key, {}).items() if k in names}
            if key == "ppo" and "update" not in given:
                given = {**LEGACY_PPO, **given}  # a run made with SB3's loss stays one
            if key == "curriculum":
                given = {**LEGACY_CURRICULUM, **given}  # rescoring, population variance
            d[key] = klass(**given)
        return cls(**d)


# -- environments ----------------------------------------------------------------------

def default_env_factory(**kwargs: Any) -> gym.Env:
    """The real environment: ``training.env.building_env.BuildingEnv(**kwargs)``."""
    from training.env.building_env import BuildingEnv

    return BuildingEnv(**kwargs)


def _training_env(env_factory: Callable[..., gym.Env], env_kwargs: dict[str, Any],
                  normalizer: ObservationNormalizer | None = None) -> gym.Env:
    # Monitor outermost so SB3 sees episode returns; ExplicitLevelReset inside it so
    # the VecEnv's automatic reset becomes a no-op (see training.learning.curriculum_ppo).
    return Monitor(ExplicitLevelReset(NormalizeObservation(env_factory(**env_kwargs), normalizer)))


def make_vec_env(env_factory: Callable[..., gym.Env], env_kwargs: dict[str, Any], n_envs: int,
                 vec_env: str = "dummy", normalizer: ObservationNormalizer | None = None) -> VecEnv:
    """The training VecEnv: the envs stepped in turn in this process, or in subprocesses.

    "dummy" (default) gives SB3's ``DummyVecEnv``: every env's EnergyPlus run lives in
    this process and all of them share the CPU of the agent thread, so a hand-off never
    wakes another CPU or crosses a pipe (one run's rollout of 3 full years: 29.8 s against
    37.9 s with ``SubprocVecEnv``, the same transitions bit for bit; see
    ``benchmarks/bench_training.py``), and a run keeps to one core, which leaves the other
    to a second run of a sweep. "subproc" gives ``SubprocVecEnv`` (forkserver): one
    process per env. "episodes" gives :class:`training.runs.episode_workers.EpisodeWorkerVecEnv`:
    one process per env, each playing its round's whole episode with its own copy of the
    policy (one run on all CPUs; :mod:`training.learning.episode_rollout`).
    ``normalizer``: the run's (None: each env's building default).
    """
    if vec_env not in VEC_ENVS:
        raise ValueError(f"vec_env must be one of {VEC_ENVS}, got {vec_env!r}")
    fns = [functools.partial(_training_env, env_factory, dict(env_kwargs), normalizer) for _ in range(n_envs)]
    if vec_env == "dummy":
        return DummyVecEnv(fns)
    if vec_env == "episodes":
        from training.runs.episode_workers import EpisodeWorkerVecEnv

        return EpisodeWorkerVecEnv(fns)
    return SubprocVecEnv(fns, start_method="forkserver")


# -- base level ------------------------------------------------------------------------

def _window_level_fn(base_config: np.ndarray, weather_path: Path) -> Callable[[int], np.ndarray]:
    """Start day -> φ0 of that window: the level the base configuration implies there."""
    from training.env.weather import base_at, config_to_level
    from weatherfit.epw import read_epw

    df, _ = read_epw(weather_path)

    def fn(day: int) -> np.ndarray:
        return np.clip(config_to_level(base_config, base_at(df, (int(day) - 1) * HOURS_PER_DAY)), 0.0, 1.0)

    return fn


def _calendar_fn(base_day_of_week: float) -> Callable[[int], tuple[float, ...]]:
    """Start day -> calendar entries of its first observation (dated the hour before)."""
    from training.env.building import day_of_year_to_date

    def fn(day: int) -> tuple[float, ...]:
        prev = (int(day) - 2) % DAYS_PER_YEAR + 1
        month, dom = day_of_year_to_date(prev)
        dow = (int(round(base_day_of_week)) - 1 + (int(day) - 1)) % 7 + 1
        return float(month), float(dom), 23.0, float(dow)

    return fn


def base_reset_seed(cfg: TrainConfig) -> int:
    """Reset seed of the base episode whose first observation gives s0.

    ``anchor="base"``: :data:`BASE_RESET_SEED` for every run (its weather is replaced by the
    clean base weather, so the noise does not matter). ``"first-observation"``: one seed per
    run seed, so each run starts its ascents from its own noisy first observation, as each
    run of the original did.
    """
    if cfg.anchor == "base":
        return BASE_RESET_SEED
    ss = np.random.SeedSequence([int(cfg.seed), ANCHOR_SEED_STREAM])
    return int(ss.generate_state(1)[0] & 0x7FFFFFFF)


def _anchor_level_fn(anchor: str, base: BaseEpisode, normalizer: ObservationNormalizer,
                     base_level_fn: Callable[[int], np.ndarray]) -> Callable[[int], np.ndarray] | None:
    """Start day -> the ascent's φ0 under ``anchor`` (None for "base": the base level itself).

    "first-observation": the weather of the base episode's real first observation (Jan 1),
    i.e. the base level of day 1 plus that observation's offset from it; a window starting on
    another day gets the same offset on its own base level (for full years, exactly the
    observation's weather).
    """
    if anchor == "base":
        return None
    offset = normalizer.phi(base.obs).astype(float) - np.asarray(base_level_fn(1), float)

    def fn(day: int) -> np.ndarray:
        return np.clip(np.asarray(base_level_fn(day), float) + offset, 0.0, 1.0)

    return fn


def _base_reset(env: gym.Env, seed: int = BASE_RESET_SEED) -> tuple[np.ndarray, dict[str, Any]]:
    """The base environment's first observation (Jan 1); retried on EnergyPlus failures."""
    from training.env.simulation import EnergyPlusError, EnergyPlusNameError

    errors = []
    for k in range(BASE_RESET_TRIES):
        try:
            return env.reset(seed=seed + k, options={"start_day": 1})
        except EnergyPlusNameError:
            raise  # a name the model lacks (an own building's config): no retry helps
        except EnergyPlusError as exc:
            errors.append(str(exc).splitlines()[0])
    raise RuntimeError(f"the base environment failed to start {BASE_RESET_TRIES} times: {errors}")


# -- the run ---------------------------------------------------------------------------

def _sb3_hyperparameters(model: CurriculumPPO) -> dict[str, Any]:
    """Every PPO setting as the model holds it (SB3 defaults included)."""
    pol = model.policy
    return {
        "learning_rate": float(model.lr_schedule(1.0)), "n_steps": model.n_steps,
        "batch_size": model.batch_size, "n_epochs": model.n_epochs, "gamma": model.gamma,
        "gae_lambda": model.gae_lambda, "clip_range": float(model.clip_range(1.0)),
        "clip_range_vf": None if model.clip_range_vf is None else float(model.clip_range_vf(1.0)),
        "normalize_advantage": model.normalize_advantage, "ent_coef": model.ent_coef,
        "vf_coef": model.vf_coef, "max_grad_norm": model.max_grad_norm, "use_sde": model.use_sde,
        "sde_sample_freq": model.sde_sample_freq, "target_kl": model.target_kl,
        "update": model.update, "arithmetic": model.arithmetic, "vf_loss_clip": model.vf_loss_clip,
        "kl_coef": model.kl_coef_init, "kl_target": model.kl_target,
        "stats_window_size": model._stats_window_size, "device": str(model.device),
        "policy_class": f"{type(pol).__module__}.{type(pol).__name__}",  # its home, as the zip pickles it
        "optimizer_class": f"{type(pol.optimizer).__module__}.{type(pol.optimizer).__name__}",
        "optimizer_kwargs": dict(pol.optimizer_kwargs),
        "ortho_init": pol.ortho_init, "log_std_init": pol.log_std_init,
        "hidden_sizes": list(pol.hidden_sizes), "activation": pol.activation_name,
        "dropout": pol.dropout, "shared_trunk": pol.shared_trunk,
        "share_features_extractor": pol.share_features_extractor,
    }


def _merge_unique(*dicts: dict[str, Any]) -> dict[str, Any]:
    """Merge dicts whose keys must not collide (a collision would hide a setting)."""
    out: dict[str, Any] = {}
    for d in dicts:
        clash = set(out) & set(d)
        if clash:
            raise ValueError(f"hyperparameter names collide: {sorted(clash)}")
        out.update(d)
    return out


def _policy_kwargs(cfg: TrainConfig) -> dict[str, Any]:
    p = cfg.policy
    return {"hidden_sizes": tuple(p.hidden_sizes), "activation": p.activation, "dropout": p.dropout,
            "shared_trunk": p.shared_trunk, "ortho_init": p.ortho_init, "log_std_init": p.log_std_init}


def _build_model(cfg: TrainConfig, env: VecEnv, driver: RoundDriver | None = None) -> CurriculumPPO:
    p = cfg.ppo
    n_steps = cfg.episode_steps
    with warnings.catch_warnings():
        # 26,280 % 128 != 0: SB3 warns that the last minibatch of each epoch is smaller;
        # expected with whole-year rollouts (the RLlib loss leaves that remainder out).
        warnings.filterwarnings("ignore", message="You have specified a mini-batch size")
        return _new_model(cfg, env, p, n_steps, driver)


def _new_model(cfg: TrainConfig, env: VecEnv, p: PPOConfig, n_steps: int,
               driver: RoundDriver | None = None) -> CurriculumPPO:
    policy_kwargs = _policy_kwargs(cfg)
    # Fused Adam: the same update rule in one kernel (measured 4.7 vs 5.3 ms per minibatch).
    policy_kwargs["optimizer_kwargs"] = {"eps": p.adam_eps, **({"fused": True} if p.update == "rllib" else {})}
    return CurriculumPPO(
        MCDropoutPolicy, env, driver=driver, learning_rate=p.learning_rate, n_steps=n_steps,
        batch_size=min(p.batch_size, n_steps * cfg.n_envs), n_epochs=p.n_epochs, gamma=p.gamma,
        gae_lambda=p.gae_lambda, clip_range=p.clip_range, clip_range_vf=p.clip_range_vf,
        normalize_advantage=p.normalize_advantage, ent_coef=p.ent_coef, vf_coef=p.vf_coef,
        max_grad_norm=p.max_grad_norm, target_kl=p.target_kl, policy_kwargs=policy_kwargs,
        update=p.update, vf_loss_clip=p.vf_loss_clip, kl_coef=p.kl_coef, kl_target=p.kl_target,
        arithmetic=cfg.arithmetic, seed=cfg.seed, device="cpu", verbose=0)


def _save_model(model: CurriculumPPO, path: Path) -> None:
    """``model.save`` to ``path`` atomically (a partial zip never takes its name)."""
    tmp_zip = path.with_name(f".{path.stem}.part")
    model.save(tmp_zip)
    # SB3 appends ".zip" only when the name lacks it; the name has no .zip suffix.
    saved = tmp_zip if tmp_zip.exists() else tmp_zip.with_name(tmp_zip.name + ".zip")
    fsync_file(saved)  # on disk before it replaces the model
    saved.replace(path)


def _save_initial(out: Path, model: CurriculumPPO) -> None:
    """``out/initial``: the untrained policy as an agent folder of its own.

    So the initial policy can be evaluated like any run (``python -m evaluation run
    --agents RUN RUN/initial ...``): its run.json is the run's, named ``<name>-initial``
    with algo ``<algo>-initial`` (kept apart from trained agents in the results).
    """
    run = RunFolder(out)
    record = run.record()
    run.initial.path.mkdir(exist_ok=True)
    _save_model(model, run.initial.model_path())
    run.initial.write_record(record.initial())


def _csv_header(path: Path) -> list[str]:
    import csv

    with open(path, newline="") as fh:
        return next(csv.reader(fh), [])


#: Run counters of a run that has not started (checkpoint key ``run_state``).
FRESH_RUN_STATE: dict[str, int] = {"rounds": 0, "last_eval_episode": -1, "last_ckpt_episode": 0}


def _with_vec_env(cfg: TrainConfig, vec_env: str | None) -> TrainConfig:
    """``cfg`` with ``vec_env`` (a copy; None or the same: ``cfg`` itself), checked as the config checks it."""
    if vec_env is None or vec_env == cfg.vec_env:
        return cfg
    if vec_env not in VEC_ENVS:
        raise ValueError(f"--vec-env must be one of {VEC_ENVS}, got {vec_env!r}")
    if vec_env == "episodes" and cfg.arithmetic != "lean":
        raise ValueError("--vec-env episodes plays the episodes with the lean rollout; "
                         f"--arithmetic {cfg.arithmetic} needs --vec-env dummy or subproc")
    out = copy.copy(cfg)
    out.vec_env = vec_env
    return out


def _check_resume(cfg: TrainConfig, out: Path, resume: bool) -> None:
    """Refuse to overwrite a run, or to resume one with a different configuration."""
    run_json = out / rf.RUN_JSON
    if run_json.exists() and not resume:
        raise FileExistsError(f"{out} already holds a run ({run_json}); pass --resume to continue it "
                              "or choose another --out")
    if resume and run_json.exists():
        old = TrainConfig.from_dict(read_run(run_json).config).to_dict()
        new = cfg.to_dict()
        old.pop("timesteps"), new.pop("timesteps")
        for d in (old, new):  # the in-turn modes play the same transitions: either resumes the other
            if d["vec_env"] in IN_TURN_VEC_ENVS:
                d["vec_env"] = IN_TURN_VEC_ENVS[0]
        if old != new:
            diff = sorted(k for k in new if new[k] != old.get(k))
            raise ValueError(f"{run_json}: --resume with a different configuration (differs in {diff})")


@dataclass
class BaseEpisode:
    """The base environment's first observation and what it was made from (s0 of every round)."""

    obs: np.ndarray
    config: np.ndarray
    level: np.ndarray
    weather_path: Path
    day_of_week: float


def _base_episode(eval_env: NormalizeObservation, run_json: Path | None,
                  reset_seed: int = BASE_RESET_SEED) -> BaseEpisode:
    """Play the base episode's warm-up in ``eval_env``, or read it back from ``run_json`` (resume)."""
    normalizer: ObservationNormalizer = eval_env.normalizer
    if run_json is not None:
        record = read_run(run_json)
        base_obs = np.asarray(record.base_observation, np.float32)
        base_config = np.asarray(record.base_config, float)
        base_level = np.asarray(record.base_level, float)
        weather_path = Path(record.weather["path"])
    else:
        base_obs, base_info = _base_reset(eval_env, reset_seed)
        eval_env.close()  # its warm-up is all the base episode needs
        base_config = np.asarray(base_info["config"], float)
        base_level = np.asarray(base_info["level"], float)
        weather_path = Path(base_info.get("weather_path", ""))
    base_raw = normalizer.low + base_obs.astype(float) * (normalizer.high - normalizer.low)
    names = list(normalizer.names)
    dow = base_raw[names.index("day_of_week")] if "day_of_week" in names else 1.0
    return BaseEpisode(base_obs, base_config, base_level, weather_path, dow)


def _restore(model: CurriculumPPO, curriculum: Any, ckpt: Path | None) -> tuple[dict[str, int], dict[str, int]]:
    """Load the latest checkpoint into ``model`` and ``curriculum``; returns run state and CSV rows.

    Without a checkpoint (a run stopped before its first one) every CSV goes back to its header.
    """
    if ckpt is None:
        return dict(FRESH_RUN_STATE), {rf.LEVELS_CSV: 0, rf.EVAL_CSV: 0, rf.PROGRESS_CSV: 0}
    saved = load_checkpoint(ckpt, model)
    curriculum.load_state_dict(saved["curriculum"])
    return {**FRESH_RUN_STATE, **saved["run_state"]}, saved["csv_rows"]


def _level_columns(levels_path: Path, resume: bool) -> tuple[str, ...]:
    """levels.csv's header: the current one, or the legacy one a resumed older run has."""
    if resume and rf.count_rows(levels_path) and _csv_header(levels_path) == list(LEGACY_LEVEL_COLUMNS):
        return LEGACY_LEVEL_COLUMNS  # a run from before the ascent diagnostics
    return LEVEL_COLUMNS


def _run_record(cfg: TrainConfig, out: Path, model: CurriculumPPO, env: VecEnv,
                normalizer: ObservationNormalizer, base: BaseEpisode, scenarios: list[Any]) -> RunRecord:
    """run.json of a new run (status "running"; the end of training adds its counters)."""
    return RunRecord.new(
        name=out.name, algo=cfg.algo, seed=cfg.seed, timesteps=cfg.timesteps, config=cfg.to_dict(),
        hyperparameters=_merge_unique(_sb3_hyperparameters(model), asdict(cfg.curriculum), {
            "episode_days": cfg.episode_days, "episode_steps": cfg.episode_steps,
            "n_envs": cfg.n_envs, "timesteps_per_hour": cfg.timesteps_per_hour,
            "building": cfg.building,
            "eval_every": cfg.eval_every, "eval_sets": list(cfg.eval_sets),
            "eval_seed": cfg.eval_seed,
            "eval_start_day": cfg.eval_start_day,
            "checkpoint_every": cfg.checkpoint_every,
            "torch_threads": cfg.torch_threads, "anchor": cfg.anchor, "vec_env": cfg.vec_env}),
        policy_kwargs={k: (list(v) if isinstance(v, tuple) else v) for k, v in _policy_kwargs(cfg).items()},
        observation_space={"low": 0.0, "high": 1.0, "shape": [len(normalizer.names)]},
        action_space={"low": env.action_space.low.tolist(), "high": env.action_space.high.tolist()},
        normalizer=normalizer.to_dict(), base_observation=base.obs.tolist(),
        base_config=base.config.tolist(), base_level=base.level.tolist(),
        # The ascent's φ0 on day 1 and the base episode's reset seed that produced it.
        anchor={"mode": cfg.anchor, "base_reset_seed": base_reset_seed(cfg),
                "phi0": (normalizer.phi(base.obs).astype(float) if cfg.anchor != "base"
                         else np.clip(base.level, 0.0, 1.0)).tolist()},
        weather={"path": str(base.weather_path),
                 "sha256": sha256_file(base.weather_path) if base.weather_path.is_file() else None},
        scenarios=[sc.name for sc in scenarios], packages=package_versions(), git_commit=git_commit(),
        model_file=rf.MODEL_ZIP, started=datetime.now(UTC).isoformat(),
    )


@locked_run  # one process per run folder
def train(cfg: TrainConfig, out: str | Path, *, resume: bool = False,
          stop_after_episodes: int | None = None, quiet: bool = False,
          env_factory: Callable[..., gym.Env] | None = None, env_kwargs: dict[str, Any] | None = None,
          vec_env: str | None = None, scenarios: list[Any] | None = None,
          base_level_fn: Callable[[int], np.ndarray] | None = None,
          round_hook: Callable[[CurriculumPPO, RoundRecord], None] | None = None) -> Path:
    """Train, writing the run folder ``out``; returns its path.

    Parameters
    ----------
    cfg : the run's configuration.
    out : run folder (created; must not hold another run unless ``resume``).
    resume : continue from the folder's latest checkpoint (bit-for-bit).
    stop_after_episodes : stop (with a checkpoint) once this many episodes are done;
        for splitting a run over sessions.
    quiet : no progress bar.
    env_factory, env_kwargs : environment constructor and extra keywords (default
        ``BuildingEnv``); tests pass a double here.
    vec_env : how the envs run (:data:`VEC_ENVS`, :func:`make_vec_env`); None: ``cfg.vec_env``
        (a resumed run's recorded mode). "dummy" and "subproc" may stand in for each other
        (the same transitions); "episodes" only for a run made with it.
    scenarios : training-curve scenarios (default φ0 and the five extremes).
    base_level_fn : start day -> φ0 of a window (default: from the base EPW).
    round_hook : called as ``hook(model, round_record)`` after each round's update
        (instrumentation and tests).
    """
    out = Path(out)
    started = time.time()
    run_json = out / rf.RUN_JSON
    cfg = _with_vec_env(cfg, vec_env)
    vec_env = cfg.vec_env
    _check_resume(cfg, out, resume)
    check_run_folder(out)  # nothing foreign is overwritten or deleted
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)  # acting and evaluation; the update takes cfg.torch_threads

    factory = env_factory or default_env_factory
    kwargs = {"episode_days": cfg.episode_days, "timesteps_per_hour": cfg.timesteps_per_hour,
              "building": cfg.building, "weather_clipping": cfg.weather_clipping, "run_root": str(out / "tmp"),
              **(env_kwargs or {})}
    # The evaluation env (main process) also plays the base episode that gives s0. A resumed
    # run keeps the normaliser its run.json records.
    recorded = read_run(run_json).normalizer if resume and run_json.exists() else None
    eval_env = NormalizeObservation(factory(**kwargs),
                                    ObservationNormalizer.from_dict(recorded) if recorded else None,
                                    normalization=cfg.normalization)
    ckpt = latest_checkpoint(out) if resume else None
    base = _base_episode(eval_env, run_json if ckpt is not None else None, base_reset_seed(cfg))
    if scenarios is None:
        scenarios = curve_scenarios(cfg.eval_sets) if cfg.eval_every else []

    env = make_vec_env(factory, kwargs, cfg.n_envs, vec_env, normalizer=eval_env.normalizer)
    curriculum = make_sampler(cfg.algo, cfg.seed, cfg.curriculum)
    if base_level_fn is None:
        base_level_fn = (_window_level_fn(base.config, base.weather_path) if cfg.episode_days
                         else (lambda day: base.level))
    driver = RoundDriver(curriculum, eval_env.normalizer, cfg.seed, base.obs, base.config, cfg.episode_days,
                         base_level_fn, _calendar_fn(base.day_of_week), cfg.curriculum.score_function,
                         anchor_level_fn=_anchor_level_fn(cfg.anchor, base, eval_env.normalizer, base_level_fn))
    model = _build_model(cfg, env, driver)
    model.update_threads = cfg.torch_threads  # the update only; acting uses one thread
    run_state, csv_rows = _restore(model, curriculum, ckpt) if resume else (dict(FRESH_RUN_STATE), None)
    if csv_rows is not None:
        for name, n in csv_rows.items():
            rf.truncate_rows(out / name, n)
    # SB3's progress log, continued (after being cut back) on resume.
    model.set_logger(Logger(str(out), [rf.ResumableCSVOutputFormat(str(out / rf.PROGRESS_CSV))]))

    total_rounds = math.ceil(cfg.timesteps / (cfg.episode_steps * cfg.n_envs))
    total_steps = total_rounds * cfg.episode_steps * cfg.n_envs
    state = RunState.resumed(curriculum, run_state, max_episodes=stop_after_episodes)
    levels = LevelsLogCallback(out / rf.LEVELS_CSV, state, _level_columns(out / rf.LEVELS_CSV, resume))
    curve = CurveEvalCallback(
        out / rf.EVAL_CSV, eval_env, scenarios, state, every=cfg.eval_every, seed=cfg.eval_seed,
        start_day=cfg.eval_start_day if cfg.eval_start_day is not None else (1 if cfg.episode_days else None),
        total_timesteps=total_steps)
    checkpoints = RunCheckpointCallback(out, state, _save_model, every=cfg.checkpoint_every,
                                        total_timesteps=total_steps)
    progress = EpisodeProgressCallback(state, total_rounds * cfg.n_envs, f"{cfg.algo} seed {cfg.seed}",
                                       quiet=quiet)
    # The callbacks share `state` only; the checkpoint, which records it, gets every event last.
    callbacks = RoundCallbackList([*([RoundHookCallback(round_hook)] if round_hook else []),
                                   levels, progress, curve, StopAfterEpisodes(state), checkpoints])

    if not (resume and run_json.exists()):
        write_run(run_json, _run_record(cfg, out, model, env, eval_env.normalizer, base, scenarios))
    if not (out / INITIAL_DIR / rf.RUN_JSON).exists() and model.num_timesteps == 0:
        _save_initial(out, model)

    try:
        _learn(model, total_steps - model.num_timesteps, callbacks, stopped=state.stop_reached())
    except BaseException as exc:
        write_run(run_json, read_run(run_json).replace(
            status="failed", error=f"{type(exc).__name__}: {str(exc)[:2000]}", updated=datetime.now(UTC).isoformat()))
        raise
    finally:
        progress.close()
        env.close()
        eval_env.close()
    record = read_run(run_json)
    write_run(run_json, record.replace(
        status="complete" if model.num_timesteps >= total_steps else "stopped",
        episodes=curriculum.episode,
        num_timesteps=int(model.num_timesteps), timesteps=cfg.timesteps,
        rounds=state.rounds, updated=datetime.now(UTC).isoformat(),
        kl_coef_final=float(model.kl_coef),  # the adaptive KL penalty's coefficient now
        wall_time_s=record.wall_time_s + (time.time() - started),
    ))
    return out


def _learn(model: CurriculumPPO, remaining: int, callbacks: RoundCallbackList, *, stopped: bool) -> None:
    """``model.learn`` for the remaining steps, or only the start and end events when none are left.

    With nothing left to play (a finished or stopped run resumed) the callbacks still
    see training start and end: the first curve point and the final checkpoint and
    model are written if they are missing.
    """
    if remaining > 0 and not stopped:
        model.learn(total_timesteps=remaining, callback=callbacks,
                    reset_num_timesteps=model.num_timesteps == 0, progress_bar=False)
        return
    callbacks.init_callback(model)
    callbacks.on_training_start({}, {})
    callbacks.on_training_end()
