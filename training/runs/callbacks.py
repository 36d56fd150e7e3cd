"""The extras of a training run as SB3 callbacks: levels log, curve, checkpoints, stop, progress.

They subclass :class:`~training.learning.round_callbacks.RoundCallback` (the two round events
``learn`` lacks, fired by ``CurriculumPPO``) and follow stable-baselines3's
``common/callbacks.py``: :class:`CurveEvalCallback` is its ``EvalCallback`` counted in
episodes, :class:`RunCheckpointCallback` its ``CheckpointCallback`` with the run state and
:class:`StopAfterEpisodes` its ``StopTrainingOnMaxEpisodes``.

They talk only through one :class:`RunState` (as SB3's talk through the model): the levels
log counts its rounds there, the curve the episode it last evaluated, the checkpoint the
episode of its last save, and the stop is a question to it. None holds another. The
checkpoint records that state, so it is marked ``runs_last``: a ``RoundCallbackList`` gives
it every event after the others, wherever it stands in the list.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from training.runs import run_files as rf
from training.learning.ascent import DIAGNOSTIC_COLUMNS
from training.learning.round_callbacks import RoundCallback, RoundRecord
from training.runs.checkpoint import save_checkpoint
from training.runs.eval_curve import EVAL_COLUMNS, evaluate_policy
from weatherfit.variables import VARIABLE_NAMES

if TYPE_CHECKING:
    from training.learning.curricula import LevelSampler
    from training.learning.curriculum_ppo import CurriculumPPO

#: Characters of an EnergyPlus error kept in levels.csv.
ERROR_CHARS = 300

#: levels.csv before the ascent diagnostics (a run resumed from then keeps this header).
LEGACY_LEVEL_COLUMNS: tuple[str, ...] = (
    "episode", "round", "env_index", "timesteps", "source", "replayed", "buffer_index", "updated",
    *(f"phi_{v}" for v in VARIABLE_NAMES), *(f"mu_{v}" for v in VARIABLE_NAMES),
    "score", "episode_return", "episode_length", "seed", "start_day", "status", "error",
    *(f"first_obs_{v}" for v in VARIABLE_NAMES))
LEVEL_COLUMNS: tuple[str, ...] = (*LEGACY_LEVEL_COLUMNS, *DIAGNOSTIC_COLUMNS)


@dataclass
class RunState:
    """What a run's callbacks share: the curriculum's episode count and the run's counters.

    The counters are the checkpoint's ``run_state`` (:meth:`counters`), read back by
    :meth:`resumed`; their names are those every checkpoint since the first has used.

    Attributes
    ----------
    curriculum : LevelSampler
        The run's level sampler; its ``episode`` counts the episodes handed out.
    max_episodes : int, optional
        Stop once this many episodes are done (None: no stop).
    rounds : int
        Rounds logged to levels.csv.
    last_eval_episode : int
        The episode last evaluated for the curve (-1: none).
    last_ckpt_episode : int
        The episode of the last checkpoint.
    """

    curriculum: LevelSampler
    max_episodes: int | None = None
    rounds: int = 0
    last_eval_episode: int = -1
    last_ckpt_episode: int = 0

    #: The counters a checkpoint records (key ``run_state``).
    COUNTERS = ("rounds", "last_eval_episode", "last_ckpt_episode")

    @classmethod
    def resumed(cls, curriculum: LevelSampler, counters: Mapping[str, int] | None = None,
                max_episodes: int | None = None) -> RunState:
        """The state of a run starting (``counters`` None) or resumed from a checkpoint's ``run_state``."""
        saved = {k: int(v) for k, v in (counters or {}).items() if k in cls.COUNTERS}
        return cls(curriculum, max_episodes, **saved)

    @property
    def episode(self) -> int:
        """Episodes handed out so far."""
        return self.curriculum.episode

    def stop_reached(self) -> bool:
        """True once ``max_episodes`` episodes are done."""
        return self.max_episodes is not None and self.episode >= self.max_episodes

    def counters(self) -> dict[str, int]:
        """The checkpoint's ``run_state``."""
        return {k: int(getattr(self, k)) for k in self.COUNTERS}


# -- levels.csv ------------------------------------------------------------------------

def error_summary(text: str) -> str:
    """One line for levels.csv: the Severe/Fatal lines of an EnergyPlus error first."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    key = [ln for ln in lines if "Severe" in ln or "Fatal" in ln]
    return " | ".join(key[:2] + [ln for ln in lines if ln not in key][:1])[:ERROR_CHARS]


def level_rows(rec: RoundRecord, round_index: int) -> list[dict[str, Any]]:
    """The levels.csv rows of one round (one per environment), columns :data:`LEVEL_COLUMNS`."""
    rows = []
    for j, (c, info) in enumerate(zip(rec.choices, rec.reset_infos, strict=False)):
        mu = np.asarray(info["config"], float)[:, 1]
        row: dict[str, Any] = {
            "episode": c.episode, "round": round_index, "env_index": j,
            "timesteps": rec.timesteps_start, "source": c.source, "replayed": c.replayed,
            "buffer_index": "" if c.buffer_index is None else c.buffer_index,
            "updated": rec.updated, "score": repr(float(rec.scores[j])),
            "episode_return": repr(float(rec.returns[j])), "episode_length": rec.lengths[j],
            "seed": info.get("seed", ""), "start_day": info.get("start_day", ""),
            "status": "ok", "error": ""}
        if rec.failed:
            failure = rec.failures[j]
            row["status"] = "failed" if failure else "discarded"
            row["error"] = error_summary(failure or "")
            row["buffer_index"] = "" if not c.replayed else c.buffer_index
        first_known = rec.first_weather is not None and "energyplus_error" not in info
        for k, name in enumerate(VARIABLE_NAMES):
            row[f"phi_{name}"] = repr(float(c.phi[k]))
            row[f"mu_{name}"] = repr(float(mu[k]))
            row[f"first_obs_{name}"] = repr(float(rec.first_weather[j][k])) if first_known else ""
        for name in DIAGNOSTIC_COLUMNS:  # new ascent levels only (replays: see their origin row)
            row[name] = "" if c.diagnostics is None else repr(float(c.diagnostics[name]))
        rows.append(row)
    return rows


class LevelsLogCallback(RoundCallback):
    """Append each round's episodes to levels.csv and count the rounds (``state.rounds``).

    Parameters
    ----------
    path : levels.csv of the run.
    state : the run's shared state.
    columns : its header (:data:`LEVEL_COLUMNS`, or the legacy one of an older run).
    """

    def __init__(self, path: Path, state: RunState, columns: tuple[str, ...] = LEVEL_COLUMNS) -> None:
        super().__init__()
        self.columns, self.state = columns, state
        self.csv = rf.CSVAppender(path, columns)

    def _on_round_end(self, record: RoundRecord) -> None:
        rows = level_rows(record, self.state.rounds)
        self.csv.append([{k: row[k] for k in self.columns} for row in rows])
        self.state.rounds += 1


# -- the training curve ----------------------------------------------------------------

class CurveEvalCallback(RoundCallback):
    """SB3's ``EvalCallback`` counted in episodes: the curve of eval_curve.csv.

    Evaluates at the start (when nothing was evaluated yet), after the update of every
    round that crosses a multiple of ``every`` episodes, and at the end of a finished
    run (unless its last episode was just evaluated).

    Parameters
    ----------
    path : eval_curve.csv of the run.
    eval_env : a normalised single environment (not one of the training envs).
    scenarios : the curve's scenarios (empty: the callback writes nothing).
    state : the run's shared state (its ``episode``; ``last_eval_episode`` is this callback's).
    every : evaluate every this many episodes (0: never).
    seed, start_day : the evaluation episodes' reset seed and start day (None: the env's).
    total_timesteps : the run's target (``model.num_timesteps`` at it means finished).
    """

    def __init__(self, path: Path, eval_env: gym.Env, scenarios: list[Any], state: RunState, *,
                 every: int, seed: int, start_day: int | None, total_timesteps: int) -> None:
        super().__init__()
        self.csv = rf.CSVAppender(path, EVAL_COLUMNS)
        self.eval_env, self.scenarios, self.state = eval_env, scenarios, state
        self.every, self.seed, self.start_day = int(every), int(seed), start_day
        self.total_timesteps = int(total_timesteps)

    def evaluate(self, episode: int) -> None:
        """Append the curve's rows for the current policy, stamped with ``episode``."""
        if not self.scenarios:
            return
        self.csv.append(evaluate_policy(self.model, self.eval_env, self.scenarios, seed=self.seed,
                                        start_day=self.start_day, timesteps=self.model.num_timesteps,
                                        episode=episode))
        self.state.last_eval_episode = episode

    def _on_training_start(self) -> None:
        if self.every and self.state.last_eval_episode < 0:
            self.evaluate(0)

    def _on_update_end(self) -> bool:
        done = self.state.episode
        if self.every and done // self.every > self.state.last_eval_episode // self.every:
            self.evaluate(done)
        return True

    def _on_training_end(self) -> None:
        finished = self.model.num_timesteps >= self.total_timesteps
        if finished and self.every and self.state.last_eval_episode != self.state.episode:
            self.evaluate(self.state.episode)


# -- checkpoints, the final model, the stop ----------------------------------------------

class RunCheckpointCallback(RoundCallback):
    """SB3's ``CheckpointCallback`` for a run folder (see :mod:`training.runs.checkpoint`).

    Checkpoints after the update of every round that crosses a multiple of ``every``
    episodes and of the round at which the run state says to stop; at the end of a
    finished run checkpoints (unless just done) and writes ``model.zip``. It records the
    run state and the CSVs' row counts the other callbacks leave, so it runs last
    (``runs_last``).

    Parameters
    ----------
    out : the run folder.
    state : the run's shared state (its counters go into the checkpoint).
    save_model : ``save_model(model, path)`` writes a model zip atomically.
    every : checkpoint every this many episodes (0: only at a stop and at the end).
    total_timesteps : the run's target (``model.num_timesteps`` at it means finished).
    """

    runs_last = True

    def __init__(self, out: Path, state: RunState, save_model: Callable[[CurriculumPPO, Path], None], *,
                 every: int, total_timesteps: int) -> None:
        super().__init__()
        self.out, self.state, self.save_model = Path(out), state, save_model
        self.every, self.total_timesteps = int(every), int(total_timesteps)

    def save(self) -> None:
        """Checkpoint the model, the curriculum, the run state and the CSVs' row counts."""
        episode = self.state.episode
        save_checkpoint(self.out, self.model, self.state.curriculum.state_dict(), {
            "episodes": episode, "run_state": dict(self.state.counters(), last_ckpt_episode=episode),
            "csv_rows": {name: rf.count_rows(self.out / name)
                         for name in (rf.LEVELS_CSV, rf.EVAL_CSV, rf.PROGRESS_CSV)}})
        self.state.last_ckpt_episode = episode

    def _on_update_end(self) -> bool:
        done, last = self.state.episode, self.state.last_ckpt_episode
        if self.state.stop_reached() or (self.every and done // self.every > last // self.every):
            self.save()
        return True

    def _on_training_end(self) -> None:
        if self.model.num_timesteps < self.total_timesteps:
            return  # stopped early: the stop's checkpoint is the run's state
        if self.state.last_ckpt_episode != self.state.episode or not (self.out / rf.MODEL_ZIP).exists():
            self.save()
        self.save_model(self.model, self.out / rf.MODEL_ZIP)


class StopAfterEpisodes(RoundCallback):
    """SB3's ``StopTrainingOnMaxEpisodes`` for rounds: stop once ``state.max_episodes`` are done.

    For splitting a run over sessions; the stop is checked after each round's update,
    so the run stops at a round boundary (with a checkpoint, see
    :class:`RunCheckpointCallback`, which asks the same state).
    """

    def __init__(self, state: RunState) -> None:
        super().__init__()
        self.state = state

    def _on_update_end(self) -> bool:
        return not self.state.stop_reached()


class EpisodeProgressCallback(RoundCallback):
    """A tqdm bar of training episodes, moved after each round's update.

    Parameters
    ----------
    state : the run's shared state (its ``episode`` is the bar's position).
    total : episodes of the whole run.
    desc : the bar's label.
    quiet : no bar.
    """

    def __init__(self, state: RunState, total: int, desc: str, quiet: bool = False) -> None:
        super().__init__()
        from tqdm import tqdm

        self.state = state
        self.bar = tqdm(total=total, initial=state.episode, unit="episode", desc=desc, disable=quiet)

    def _on_update_end(self) -> bool:
        self.bar.update(self.state.episode - self.bar.n)
        return True

    def close(self) -> None:
        """Close the bar (also when training raised)."""
        self.bar.close()


class RoundHookCallback(RoundCallback):
    """Call ``hook(model, round_record)`` after each round's update (instrumentation, tests)."""

    def __init__(self, hook: Callable[[CurriculumPPO, RoundRecord], None]) -> None:
        super().__init__()
        self.hook = hook
        self.record: RoundRecord | None = None

    def _on_round_end(self, record: RoundRecord) -> None:
        self.record = record

    def _on_update_end(self) -> bool:
        self.hook(self.model, self.record)
        return True
