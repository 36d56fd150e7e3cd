"""One episode: one agent on one scenario at one fidelity and evaluation seed.

:func:`run_episode` is what the executors run in their worker processes. It never
raises for a failing simulation: the failure becomes a results row with
``status="failed"`` and the error (with the EnergyPlus .err excerpt), so one bad
episode cannot stop the others.
"""
from __future__ import annotations

import datetime as dt
import os
import sys
import time
import traceback
from dataclasses import dataclass
from typing import Any

from evaluation.agents import AgentSpec, bind_env, build_policy
from evaluation.schema import ACTION_MODES, REWARD_AGGREGATIONS
from evaluation.store import episode_key
from training.env.building import DEFAULT_BUILDING
from training.runs.rollout import rollout
from weatherfit.fidelities import FIDELITIES
from weatherfit.scenarios import WEATHER_MODES

ERROR_CHARS = 2000  # error text kept in the row; the full traceback goes to errors/
#: An upper estimate of one episode's wall time: start-up plus seconds per simulated day.
#: Measured on the zoo's 4,692 episodes (2 cores): median 0.054 s/day at 1 h and 0.070 s/day
#: at 15 min, at most 0.43 s/day; the estimate takes a few times that, for a loaded
#: machine or a larger building.
EPISODE_STARTUP_S = 30.0
#: Seconds per simulated day and EnergyPlus step per hour (0.25 s/day at 1 h, 1.0 at 15 min).
EPISODE_S_PER_DAY_AND_STEP = 0.25
#: The default wall-clock limit is this many times the estimate.
TIMEOUT_FACTOR = 10.0


@dataclass(frozen=True)
class EpisodeSettings:
    """How the episodes of an evaluation are played: the same for every one of its tasks.

    Attributes
    ----------
    episode_days : int or None
        None = full year.
    start_day : int or None
        Day of year 1..365; None = drawn by the env from the reset seed.
    weather : {"ou", "real"}
        How the scenarios were loaded (recorded; the scenario already holds its weather).
    reward_aggregation : {"mean", "last"}
        How the 4 sub-step rewards of an hour combine at 15 min.
    actions : {"deterministic", "stochastic"}
        A trained agent's action: the policy mean, or a sample from its Gaussian with a
        generator seeded from (eval seed, scenario) (the same noise stream for every agent).
    traces : bool
        Return per-step traces too.
    building : str
        ``training.env.building.BUILDINGS`` key. Not a key column: one results folder holds one
        building (its manifest records which and refuses another).
    """

    episode_days: int | None = None
    start_day: int | None = None
    weather: str = "ou"
    reward_aggregation: str = "mean"
    actions: str = "deterministic"
    traces: bool = False
    building: str = DEFAULT_BUILDING


#: The paper's settings: full-year episodes, OU weather, deterministic actions, the 15 min mean.
DEFAULT_SETTINGS = EpisodeSettings()


@dataclass(frozen=True, kw_only=True)
class EpisodeTask(EpisodeSettings):
    """Everything a worker needs to run one episode (picklable, no open resources).

    The episode settings are the :class:`EpisodeSettings` fields; the task adds:

    Attributes
    ----------
    agent : AgentSpec
    scenario : weatherfit.scenarios.Scenario
        Carries the (5, 3) OU config, the EPW to perturb, set name and station info.
    fidelity : a name of :data:`weatherfit.fidelities.FIDELITIES`
    eval_seed : int
        Reset seed: the OU noise realisation (common to all agents).
    """

    agent: AgentSpec
    scenario: Any
    fidelity: str
    eval_seed: int

    def __post_init__(self) -> None:
        if self.fidelity not in FIDELITIES:
            raise ValueError(f"fidelity must be one of {list(FIDELITIES)}, got {self.fidelity!r}")
        if self.reward_aggregation not in REWARD_AGGREGATIONS:
            raise ValueError(f"reward_aggregation must be one of {REWARD_AGGREGATIONS}, "
                             f"got {self.reward_aggregation!r}")
        if self.actions not in ACTION_MODES:
            raise ValueError(f"actions must be one of {ACTION_MODES}, got {self.actions!r}")
        if self.weather not in WEATHER_MODES:
            raise ValueError(f"weather must be one of {WEATHER_MODES}, got {self.weather!r}")
        if self.episode_days is not None and not 1 <= self.episode_days <= 365:
            raise ValueError(f"episode_days must be in 1..365 (or None for the full year), got {self.episode_days}")
        if self.start_day is not None and not 1 <= self.start_day <= 365:
            raise ValueError(f"start_day must be a day of year in 1..365, got {self.start_day}")

    def key_fields(self) -> dict[str, object]:
        """The episode's key columns (see :data:`evaluation.schema.KEY_COLUMNS`)."""
        return {
            "agent": self.agent.name,
            "scenario": self.scenario.name,
            "fidelity": self.fidelity,
            "eval_seed": int(self.eval_seed),
            "episode_days": self.episode_days,
            "start_day": self.start_day,
            "weather": self.weather,
            "reward_aggregation": self.reward_aggregation,
            "actions": self.actions,
        }

    @property
    def key(self) -> str:
        """The episode's key (hash of :meth:`key_fields`), its file name in the store."""
        return episode_key(self.key_fields())

    def describe(self) -> dict[str, object]:
        """Key columns plus the descriptive columns of the results row."""
        s = self.scenario
        return {
            "key": self.key,
            **self.key_fields(),
            "algo": self.agent.algo,
            "train_seed": self.agent.train_seed,
            "scenario_set": s.scenario_set,
            "station": getattr(s, "station", None),
            "latitude": _float_or_none(getattr(s, "latitude", None)),
            "longitude": _float_or_none(getattr(s, "longitude", None)),
        }


@dataclass
class EpisodeResult:
    """A results row, optional traces (pyarrow.Table) and the full error text of a failure."""

    row: dict
    traces: Any = None
    error_text: str | None = None


def _float_or_none(x: object) -> float | None:
    return None if x is None else float(x)


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


def default_timeout(task: EpisodeTask) -> float:
    """The default wall-clock limit of ``task``'s episode, in seconds.

    :data:`TIMEOUT_FACTOR` times (start-up + days x seconds per day at its fidelity):
    e.g. 1,212 s for a full year at 1 h, 3,950 s at 15 min, 440 s for 14 days at 15 min.
    """
    days = task.episode_days or 365
    return TIMEOUT_FACTOR * (EPISODE_STARTUP_S + days * EPISODE_S_PER_DAY_AND_STEP * FIDELITIES[task.fidelity])


def failed_result(task: EpisodeTask, exc: BaseException, wall_time_s: float = float("nan")) -> EpisodeResult:
    """The results row of an episode that raised ``exc`` (or whose worker died).

    Parameters
    ----------
    task : EpisodeTask
    exc : BaseException
        ``training.env.building_env.EnergyPlusError`` carries ``err_excerpt`` (the .err file's severe lines).
    wall_time_s : float
        Time spent before the failure.
    """
    excerpt = getattr(exc, "err_excerpt", None)
    text = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    # A wall-clock limit has its own reason, "timeout", first in the error column.
    reason = "timeout" if isinstance(exc, TimeoutError) else type(exc).__name__
    if excerpt:
        text += "\n--- EnergyPlus .err excerpt ---\n" + str(excerpt)
    row = {
        **task.describe(),
        "status": "failed",
        "error": f"{reason}: {exc}"[:ERROR_CHARS],
        "err_excerpt": None if excerpt is None else str(excerpt)[:ERROR_CHARS],
        "wall_time_s": wall_time_s,
        "finished_at": _now(),
    }
    return EpisodeResult(row=row, error_text=text)


def _limit_threads() -> None:
    # One episode per core: BLAS/torch threads would only fight over the same cores.
    # (Baselines never import torch; don't pay for the import just to configure it.)
    os.environ["OMP_NUM_THREADS"] = "1"
    torch = sys.modules.get("torch")
    if torch is not None and torch.get_num_threads() != 1:
        torch.set_num_threads(1)


# Per-process env cache: the env converts the building model and reads the base EPW on its
# first reset; a worker running many episodes with the same constructor settings reuses it
# (reset(options=...) sets each episode's config and weather). Dropped after a failure.
_ENV: dict[tuple, Any] = {}


def _env_for(task: EpisodeTask) -> Any:
    from training.env.building_env import BuildingEnv

    settings = (FIDELITIES[task.fidelity], task.reward_aggregation, task.episode_days, task.start_day,
                task.building)
    if settings not in _ENV:
        for old in _ENV.values():
            old.close()
        _ENV.clear()
        _ENV[settings] = BuildingEnv(timesteps_per_hour=settings[0], reward_aggregation=settings[1],
                                     episode_days=settings[2], start_day=settings[3], building=settings[4])
    return _ENV[settings]


def _drop_env() -> None:
    for env in _ENV.values():
        try:
            env.close()
        except Exception:  # noqa: BLE001 - closing a failed simulation must not mask its error
            pass
    _ENV.clear()


def run_episode(task: EpisodeTask) -> EpisodeResult:
    """Run one episode with ``training.env.building_env.BuildingEnv`` and return its metrics row.

    The env is reset with ``seed=task.eval_seed`` and the scenario's config and weather
    file; the agent acts once per hour (at 15 min the env holds the action for the
    four sub-steps).

    Parameters
    ----------
    task : EpisodeTask

    Returns
    -------
    EpisodeResult
        ``row["status"]`` is "ok", or "failed" with ``error``/``err_excerpt``.
    """
    from evaluation.metrics import episode_traces
    from training.env.metrics import episode_metrics

    t0 = time.perf_counter()
    try:
        _limit_threads()
        policy = build_policy(task.agent, task.eval_seed, task.actions, task.scenario.name)
        _limit_threads()  # loading a trained agent imports torch
        env = _env_for(task)
        bind_env(policy, env)
        options = {"config": task.scenario.config, "weather_path": str(task.scenario.weather)}
        reset = getattr(policy, "reset", None)  # optional in the Policy protocol
        played = rollout(policy.act, env, seed=int(task.eval_seed), options=options,
                         after_reset=reset if callable(reset) else None, keep_actions=task.traces)
        metrics = episode_metrics(played.rewards, played.infos)
        # An ok episode's err_excerpt holds the EnergyPlus messages its run tolerated, if any.
        warnings = played.infos[-1].get("energyplus_warnings") if played.infos else None
        row = {**task.describe(), **metrics, "status": "ok", "wall_time_s": time.perf_counter() - t0,
               "err_excerpt": None if warnings is None else str(warnings)[:ERROR_CHARS], "finished_at": _now()}
        traces = episode_traces(row, played.rewards, played.infos, played.actions) if task.traces else None
        return EpisodeResult(row=row, traces=traces)
    except Exception as exc:  # noqa: BLE001 - every failure becomes a recorded row
        _drop_env()
        return failed_result(task, exc, time.perf_counter() - t0)
