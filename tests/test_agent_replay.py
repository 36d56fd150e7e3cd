"""A replayed PLR level reproduces the weather it was scored on.

A level φ is absolute weather at the episode's first hour; the OU means μ are derived
from it *and* the base weather at that hour. So a replay must be played from the same
first hour (its anchor) as the episode that made and scored it: then μ is the same
and, for the same noise draws, the episode's EPW is the same file. The test double's
first-hour weather changes with the day, so a replay anchored elsewhere would show
another μ.
"""
import csv
from pathlib import Path

import numpy as np
import pytest

import fake_building_env as fake
from training.learning.curricula import CurriculumConfig
from training.learning.curriculum_ppo import episode_start_day
from training.runs.train_run import PPOConfig, TrainConfig, train

from weatherfit.plumbing.provenance import sha256_file
from weatherfit.variables import VARIABLE_NAMES

MU_COLUMNS = tuple(f"mu_{v}" for v in VARIABLE_NAMES)


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def plr_run(tmp, episode_days, episodes, algo="activeplr", n_plr=2):
    steps = 24 * (episode_days or 365)
    cfg = TrainConfig(algo=algo, timesteps=steps * episodes, seed=7, episode_days=episode_days, n_envs=1,
                      eval_every=0, checkpoint_every=0, ppo=PPOConfig(n_epochs=1, batch_size=2048),
                      curriculum=CurriculumConfig(n_plr=n_plr, ascent_steps=3))
    out = train(cfg, tmp / f"{algo}-{episode_days}", env_factory=fake.FakeBuildingEnv, vec_env="dummy",
                quiet=True, base_level_fn=lambda day: np.clip((fake.first_hour_weather(day) - fake.LO)
                                                              / (fake.HI - fake.LO), 0, 1))
    return read_csv(out / "levels.csv")


def origins_and_replays(rows):
    made = {r["buffer_index"]: r for r in rows if r["replayed"] == "False"}
    replays = [r for r in rows if r["replayed"] == "True"]
    assert replays, "no level was replayed: the test would prove nothing"
    return [(made[r["buffer_index"]], r) for r in replays]


@pytest.mark.parametrize("algo", ["activeplr", "rplr"])
def test_replayed_windows_keep_the_mu_and_anchor_they_were_made_with(tmp_path, algo):
    rows = plr_run(tmp_path, 1, 8, algo)
    pairs = origins_and_replays(rows)
    # A replay's own episode would have started elsewhere (and so moved μ): it was moved
    # to its level's anchor.
    assert any(episode_start_day(7, int(r["episode"])) != int(r["start_day"]) for _, r in pairs)
    for made, replay in pairs:
        assert replay["start_day"] == made["start_day"]
        for col in MU_COLUMNS:
            assert replay[col] == made[col]  # the same μ, to the last digit
        for col in (c for c in made if c.startswith("phi_")):
            assert replay[col] == made[col]
    # The env double saw the replay's options: level and start day as made.
    assert len({(m["episode"], r["episode"]) for m, r in pairs}) == len(pairs)


@pytest.fixture(scope="module")
def full_year_rows(tmp_path_factory):
    """Two full-year ActivePLR episodes; N_PLR = 1, so the second replays the first's level."""
    return plr_run(tmp_path_factory.mktemp("full-year"), None, 2, n_plr=1)


def test_replayed_full_years_keep_their_mu(full_year_rows):
    for made, replay in origins_and_replays(full_year_rows):
        assert replay["start_day"] == made["start_day"] == "1"
        assert [replay[c] for c in MU_COLUMNS] == [made[c] for c in MU_COLUMNS]


def _episode_epw(options, seed, tmp, episode_days):
    """The EPW the real environment writes for an episode reset with ``options`` and ``seed``."""
    from training.env.building_env import BuildingEnv

    env = BuildingEnv(episode_days=episode_days, keep_run_dir=True, run_root=str(tmp))
    try:
        _, info = env.reset(seed=seed, options=options)
        epws = sorted(Path(info["run_dir"]).rglob("*.epw"))
        assert len(epws) == 1, epws
        return sha256_file(epws[0]), np.asarray(info["config"])[:, 1]
    finally:
        env.close()


@pytest.mark.energyplus
@pytest.mark.parametrize("episode_days", [1, None], ids=["window", "full-year"])
def test_replaying_a_level_yields_the_same_episode_epw_as_when_it_was_made(tmp_path, episode_days,
                                                                           full_year_rows):
    """The reset a replay gets (from the training run's levels.csv) writes, for the same
    noise seed, byte for byte the EPW of the episode that made the level."""
    rows = plr_run(tmp_path, 1, 8) if episode_days else full_year_rows
    made, replay = origins_and_replays(rows)[0]
    seed = int(made["seed"])

    def options(row):
        phi = [float(row[c]) for c in row if c.startswith("phi_")]
        return {"level": phi, **({"start_day": int(row["start_day"])} if episode_days else {})}

    epw_made, mu_made = _episode_epw(options(made), seed, tmp_path / "made", episode_days)
    epw_replay, mu_replay = _episode_epw(options(replay), seed, tmp_path / "replay", episode_days)
    assert epw_replay == epw_made
    np.testing.assert_array_equal(mu_replay, mu_made)
    if episode_days:  # the check can fail: the same level in another window is other weather
        other = dict(options(made), start_day=(int(made["start_day"]) + 99) % 365 + 1)
        assert _episode_epw(other, seed, tmp_path / "other", episode_days)[0] != epw_made
