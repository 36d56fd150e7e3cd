"""The extras of a training run as SB3 callbacks: levels log, curve, checkpoints, stop, progress.

SB3's loop (``OnPolicyAlgorithm.learn``) has no event between two rounds of a curriculum:
after the episodes are scored (levels.csv) and after the PPO update (evaluation,
checkpoint, stop). :class:`RoundCallback` adds those two events to
``BaseCallback``; :class:`training.learning.curriculum_ppo.CurriculumPPO` fires them on every
``RoundCallback`` inside the callback passed to ``learn`` (also inside a
``CallbackList``). The rest follows stable-baselines3's ``common/callbacks.py``:
:class:`CurveEvalCallback` is its ``EvalCallback`` counted in episodes,
:class:`RunCheckpointCallback` its ``CheckpointCallback`` with the run state and
:class:`StopAfterEpisodes` its ``StopTrainingOnMaxEpisodes``.

Order matters where one callback reads another's state: the checkpoint records the
levels log's round count and the curve's last evaluated episode, so in the list
``CurveEvalCallback`` comes before ``RunCheckpointCallback`` (as the run's single
after-update step did: evaluate, then checkpoint).
"""
from __future__ import annotations

from collections.abc import Callable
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
    """Append each round's episodes to levels.csv and count the rounds.

    Parameters
    ----------
    path : levels.csv of the run.
    columns : its header (:data:`LEVEL_COLUMNS`, or the legacy one of an older run).
    rounds : rounds already logged (a resumed run's checkpoint value).
    """

    def __init__(self, path: Path, columns: tuple[str, ...] = LEVEL_COLUMNS, rounds: int = 0) -> None:
        super().__init__()
        self.columns = columns
        self.csv = rf.CSVAppender(path, columns)
        self.rounds = int(rounds)

    def _on_round_end(self, record: RoundRecord) -> None:
        self.csv.append([{k: row[k] for k in self.columns} for row in level_rows(record, self.rounds)])
        self.rounds += 1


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
    curriculum : the run's level sampler (its ``episode`` counts training episodes).
    every : evaluate every this many episodes (0: never).
    seed, start_day : the evaluation episodes' reset seed and start day (None: the env's).
    total_timesteps : the run's target (``model.num_timesteps`` at it means finished).
    last_episode : the episode last evaluated (-1: none; a resumed run's checkpoint value).
    """

    def __init__(self, path: Path, eval_env: gym.Env, scenarios: list[Any], curriculum: LevelSampler, *,
                 every: int, seed: int, start_day: int | None, total_timesteps: int,
                 last_episode: int = -1) -> None:
        super().__init__()
        self.csv = rf.CSVAppender(path, EVAL_COLUMNS)
        self.eval_env, self.scenarios, self.curriculum = eval_env, scenarios, curriculum
        self.every, self.seed, self.start_day = int(every), int(seed), start_day
        self.total_timesteps = int(total_timesteps)
        self.last_episode = int(last_episode)

    def evaluate(self, episode: int) -> None:
        """Append the curve's rows for the current policy, stamped with ``episode``."""
        if not self.scenarios:
            return
        self.csv.append(evaluate_policy(self.model, self.eval_env, self.scenarios, seed=self.seed,
                                        start_day=self.start_day, timesteps=self.model.num_timesteps,
                                        episode=episode))
        self.last_episode = episode

    def _on_training_start(self) -> None:
        if self.every and self.last_episode < 0:
            self.evaluate(0)

    def _on_update_end(self) -> bool:
        done = self.curriculum.episode
        if self.every and done // self.every > self.last_episode // self.every:
            self.evaluate(done)
        return True

    def _on_training_end(self) -> None:
        finished = self.model.num_timesteps >= self.total_timesteps
        if finished and self.every and self.last_episode != self.curriculum.episode:
            self.evaluate(self.curriculum.episode)


# -- checkpoints, the final model, the stop ----------------------------------------------

class RunCheckpointCallback(RoundCallback):
    """SB3's ``CheckpointCallback`` for a run folder (see :mod:`training.runs.checkpoint`).

    Checkpoints after the update of every round that crosses a multiple of ``every``
    episodes and of the round at which ``stop`` says to stop; at the end of a finished
    run checkpoints (unless just done) and writes ``model.zip``.

    Parameters
    ----------
    out : the run folder.
    curriculum : the run's level sampler (its state goes into the checkpoint).
    levels, curve : the levels log and curve callbacks (their counters are run state).
    save_model : ``save_model(model, path)`` writes a model zip atomically.
    every : checkpoint every this many episodes (0: only at a stop and at the end).
    total_timesteps : the run's target (``model.num_timesteps`` at it means finished).
    stop : the stop callback whose decision forces a checkpoint (None: no stop).
    last_episode : episode of the last checkpoint (a resumed run's checkpoint value).
    """

    def __init__(self, out: Path, curriculum: LevelSampler, levels: LevelsLogCallback,
                 curve: CurveEvalCallback, save_model: Callable[[CurriculumPPO, Path], None], *,
                 every: int, total_timesteps: int, stop: StopAfterEpisodes | None = None,
                 last_episode: int = 0) -> None:
        super().__init__()
        self.out, self.curriculum, self.levels, self.curve = Path(out), curriculum, levels, curve
        self.save_model = save_model
        self.every, self.total_timesteps, self.stop = int(every), int(total_timesteps), stop
        self.last_episode = int(last_episode)

    def run_state(self) -> dict[str, int]:
        """The counters a resumed run starts from (checkpoint key ``run_state``)."""
        return {"rounds": self.levels.rounds, "last_eval_episode": self.curve.last_episode,
                "last_ckpt_episode": self.last_episode}

    def save(self) -> None:
        """Checkpoint the model, the curriculum, the run state and the CSVs' row counts."""
        episode = self.curriculum.episode
        save_checkpoint(self.out, self.model, self.curriculum.state_dict(), {
            "episodes": episode, "run_state": dict(self.run_state(), last_ckpt_episode=episode),
            "csv_rows": {rf.LEVELS_CSV: self.levels.csv.n_rows(), rf.EVAL_CSV: self.curve.csv.n_rows(),
                         rf.PROGRESS_CSV: rf.count_rows(self.out / rf.PROGRESS_CSV)}})
        self.last_episode = episode

    def _on_update_end(self) -> bool:
        done = self.curriculum.episode
        stopping = self.stop is not None and self.stop.reached()
        if stopping or (self.every and done // self.every > self.last_episode // self.every):
            self.save()
        return True

    def _on_training_end(self) -> None:
        if self.model.num_timesteps < self.total_timesteps:
            return  # stopped early: the stop's checkpoint is the run's state
        if self.last_episode != self.curriculum.episode or not (self.out / rf.MODEL_ZIP).exists():
            self.save()
        self.save_model(self.model, self.out / rf.MODEL_ZIP)


class StopAfterEpisodes(RoundCallback):
    """SB3's ``StopTrainingOnMaxEpisodes`` for rounds: stop once ``max_episodes`` are done.

    For splitting a run over sessions; the stop is checked after each round's update,
    so the run stops at a round boundary (with a checkpoint, see
    :class:`RunCheckpointCallback`).
    """

    def __init__(self, curriculum: LevelSampler, max_episodes: int | None) -> None:
        super().__init__()
        self.curriculum, self.max_episodes = curriculum, max_episodes

    def reached(self) -> bool:
        """True once the curriculum has handed out ``max_episodes`` episodes."""
        return self.max_episodes is not None and self.curriculum.episode >= self.max_episodes

    def _on_update_end(self) -> bool:
        return not self.reached()


class EpisodeProgressCallback(RoundCallback):
    """A tqdm bar of training episodes, moved after each round's update.

    Parameters
    ----------
    curriculum : the run's level sampler (its ``episode`` is the bar's position).
    total : episodes of the whole run.
    desc : the bar's label.
    quiet : no bar.
    """

    def __init__(self, curriculum: LevelSampler, total: int, desc: str, quiet: bool = False) -> None:
        super().__init__()
        from tqdm import tqdm

        self.curriculum = curriculum
        self.bar = tqdm(total=total, initial=curriculum.episode, unit="episode", desc=desc, disable=quiet)

    def _on_update_end(self) -> bool:
        self.bar.update(self.curriculum.episode - self.bar.n)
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
