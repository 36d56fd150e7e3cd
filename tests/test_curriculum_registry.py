"""A new curriculum is one class and one registration, here in this file only.

The class below is not part of the project: registering it makes it a valid ``--algo``
(``TrainConfig``), ``make_sampler`` builds it, a run trains on it, and the reports show it
with the label and colour it carries.
"""
from __future__ import annotations

import csv

import numpy as np
import pytest

import fake_building_env as fake
from reports import style
from training.learning.curricula import (CURRICULA, LevelChoice, LevelContext, LevelSampler,
                                         make_sampler, register_curriculum)
from training.runs.train_run import TrainConfig, train
from weatherfit.variables import VARIABLE_NAMES


class MidpointSampler(LevelSampler):
    """Every episode at φ = 0.5 in every variable, but the first of each round at the base."""

    name, label, colour = "midpoint", "Midpoint", "#123456"

    def next_levels(self, n: int, context: LevelContext) -> list[LevelChoice]:
        """One base episode, then midpoints."""
        return [LevelChoice(self._take_episode(), None if j == 0 else np.full(5, 0.5), "midpoint")
                for j in range(n)]


@pytest.fixture
def midpoint():
    register_curriculum(MidpointSampler)
    yield MidpointSampler
    CURRICULA.pop(MidpointSampler.name, None)  # the other tests see the project's curricula only


def test_a_registered_curriculum_is_built_and_styled(midpoint):
    sampler = make_sampler("midpoint", seed=3)
    assert type(sampler) is MidpointSampler and sampler.state_dict()["name"] == "midpoint"
    TrainConfig(algo="midpoint", timesteps=48)  # a valid --algo now (refused before registration: below)
    assert style.algo_label("midpoint") == "Midpoint"
    assert style.algo_colour("midpoint", ["midpoint", "someone-else"]) == "#123456"
    # after the paper's five and the baselines; an unregistered name still sorts after it
    assert style.algo_order(["zzz", "midpoint", "rbc", "activeplr"]) == ["activeplr", "rbc", "midpoint", "zzz"]
    assert "midpoint" not in style.paper_algos()
    assert style.algo_label("midpoint-fast") == "Midpoint (fast)"  # a labelled variant of it


def test_an_unregistered_curriculum_is_refused_and_a_taken_name_too(midpoint):
    CURRICULA.pop("midpoint")
    with pytest.raises(ValueError, match="midpoint"):
        make_sampler("midpoint")
    with pytest.raises(ValueError, match="--algo must be one of"):
        TrainConfig(algo="midpoint", timesteps=48)
    assert style.algo_label("midpoint") == "midpoint"  # unknown names are shown as they are
    register_curriculum(MidpointSampler)

    class Impostor(MidpointSampler):
        pass

    with pytest.raises(ValueError, match="taken by MidpointSampler"):
        register_curriculum(Impostor)

    class Unlabelled(LevelSampler):
        name = "unlabelled"

    with pytest.raises(ValueError, match="'label'"):
        register_curriculum(Unlabelled)


def test_a_registered_curriculum_trains(midpoint, tmp_path):
    cfg = TrainConfig(algo="midpoint", timesteps=2 * 2 * 24, seed=0, episode_days=1, n_envs=2, eval_every=0)
    cfg.ppo.n_epochs = 1
    out = train(cfg, tmp_path / "run", env_factory=fake.FakeBuildingEnv, vec_env="dummy", quiet=True,
                scenarios=[], base_level_fn=lambda day: np.full(5, 0.3))
    with open(out / "levels.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["round"], r["env_index"], r["source"]) for r in rows] == [
        ("0", "0", "midpoint"), ("0", "1", "midpoint"), ("1", "0", "midpoint"), ("1", "1", "midpoint")]
    phi = [[float(r[f"phi_{v}"]) for v in VARIABLE_NAMES] for r in rows]
    assert phi[1] == phi[3] == [0.5] * 5  # the midpoints it chose were played
    assert phi[0] != [0.5] * 5  # the base level of the first slot
    assert all(np.isfinite(float(r["episode_return"])) and np.isfinite(float(r["score"])) for r in rows)
    assert (out / "model.zip").exists()
