"""A run's callbacks share one RunState and hold none of each other; the checkpoint, which
records that state, gets every event last wherever it stands; the state's counters are the
checkpoint's ``run_state`` every committed checkpoint holds."""
from __future__ import annotations

import json
from pathlib import Path

from stable_baselines3.common.callbacks import BaseCallback

from training.learning.round_callbacks import RoundCallbackList
from training.runs.callbacks import (EpisodeProgressCallback, LevelsLogCallback, RunCheckpointCallback, RunState,
                                     StopAfterEpisodes)

REPO = Path(__file__).resolve().parents[1]
COMMITTED_STATES = sorted(REPO.glob("runs/*/*/checkpoints/latest/state.json"))


class Counter:
    """The part of a level sampler the run state reads."""

    episode = 0

    def state_dict(self):
        return {"name": "counter", "episode": self.episode}


def test_the_callbacks_share_one_state_and_the_checkpoint_runs_last(tmp_path):
    curriculum = Counter()
    state = RunState.resumed(curriculum, {"rounds": 2, "last_eval_episode": 4, "last_ckpt_episode": 4}, max_episodes=8)
    checkpoint = RunCheckpointCallback(tmp_path, state, lambda model, path: None, every=4, total_timesteps=100)
    levels = LevelsLogCallback(tmp_path / "levels.csv", state)
    stop = StopAfterEpisodes(state)
    progress = EpisodeProgressCallback(state, 8, "test", quiet=True)
    callbacks = RoundCallbackList([checkpoint, levels, stop, progress])
    assert callbacks.callbacks == [levels, stop, progress, checkpoint]  # the others keep their order
    for cb in callbacks.callbacks:
        assert cb.state is state
        assert not [k for k, v in vars(cb).items() if isinstance(v, BaseCallback) and k not in ("parent",)]
    assert state.counters() == {"rounds": 2, "last_eval_episode": 4, "last_ckpt_episode": 4}
    curriculum.episode = 6
    assert state.episode == 6 and not state.stop_reached() and stop.on_update_end()
    curriculum.episode = 8
    assert state.stop_reached() and not stop.on_update_end()
    progress.close()


def test_a_fresh_state_and_unknown_counters():
    state = RunState.resumed(Counter(), None)
    assert state.counters() == {"rounds": 0, "last_eval_episode": -1, "last_ckpt_episode": 0}
    assert not state.stop_reached()  # no max_episodes: never
    # A key no checkpoint of this code writes is left out rather than breaking the resume.
    assert RunState.resumed(Counter(), {"rounds": 3, "other": 9}).counters()["rounds"] == 3


def test_committed_checkpoints_resume_into_the_state_they_recorded():
    assert len(COMMITTED_STATES) >= 18
    for path in COMMITTED_STATES:
        saved = json.loads(path.read_text())["run_state"]
        assert RunState.resumed(Counter(), saved).counters() == saved, path
