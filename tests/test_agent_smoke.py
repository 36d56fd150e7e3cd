"""Smoke: every curriculum trains on the real EnergyPlus environment (2-day windows),
saves, loads, and the loaded agent acts exactly like the saved SB3 model."""
import base64
import csv
import json
import zipfile

import numpy as np
import pytest
import torch

from training.runs.trained_agent import load_agent
from training.learning.curricula import ALGORITHMS
from training.learning.curriculum_ppo import CurriculumPPO
from training.runs.train_run import TrainConfig, train

pytestmark = pytest.mark.energyplus

SOURCES = {"vanilla": {"base"}, "dr": {"uniform"}, "rplr": {"uniform", "replay"},
           "activerl": {"ascent"}, "activeplr": {"ascent", "replay"}}


@pytest.fixture(scope="module")
def real_observations():
    """Raw observations from a real episode (RBC actions), 12 hours of July."""
    from training.env.controllers import make_controller
    from training.env.building_env import BuildingEnv

    env = BuildingEnv(episode_days=1)
    ctl = make_controller("rbc")
    try:
        obs, _ = env.reset(seed=3, options={"start_day": 190})
        out = [obs]
        for _ in range(12):
            obs, *_ = env.step(ctl.act(obs))
            out.append(obs)
    finally:
        env.close()
    return np.array(out)


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.parametrize("algo", ALGORITHMS)
def test_algorithm_trains_saves_loads_and_acts_identically(tmp_path, algo, real_observations):
    cfg = TrainConfig(algo=algo, timesteps=96, seed=0, episode_days=2, n_envs=1, eval_every=0,
                      checkpoint_every=0)
    out = train(cfg, tmp_path / algo, quiet=True)
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "complete" and info["num_timesteps"] == 96
    hp = info["hyperparameters"]
    assert (hp["learning_rate"], hp["clip_range"], hp["gamma"], hp["n_epochs"], hp["dropout"]) == \
        (5e-5, 0.3, 0.8, 40, 0.1)
    # The original code's network and RLlib loss are the defaults.
    assert hp["n_steps"] == 48 and hp["activation"] == "tanh" and hp["shared_trunk"] is True
    assert (hp["batch_size"], hp["gae_lambda"], hp["vf_coef"], hp["vf_loss_clip"], hp["kl_coef"],
            hp["kl_target"], hp["update"], hp["max_grad_norm"]) == (48, 1.0, 1.0, 10.0, 0.2, 0.01, "rllib", None)
    assert len(info["weather"]["sha256"]) == 64 and info["packages"]["torch"]
    # The policy at its home, in run.json and in the zip (old zips name training.policy).
    assert hp["policy_class"] == "training.learning.policy.MCDropoutPolicy"
    raw = json.loads(zipfile.ZipFile(out / "model.zip").read("data"))
    pickled = base64.b64decode(raw["policy_class"][":serialized:"])
    assert b"training.learning.policy" in pickled and b"training.policy" not in pickled
    rows = read_csv(out / "levels.csv")
    # DR's extreme levels can kill EnergyPlus: such rounds are logged and redone
    assert all(r["status"] == "ok" or (algo in ("dr", "rplr") and r["status"] == "failed") for r in rows)
    rows = [r for r in rows if r["status"] == "ok"]
    assert len(rows) == 2 and {r["source"] for r in rows} <= SOURCES[algo]
    for r in rows:
        phi = np.array([float(r[k]) for k in r if k.startswith("phi_")])
        assert phi.shape == (5,) and phi.min() >= 0 and phi.max() <= 1
        assert np.isfinite(float(r["score"])) and int(r["episode_length"]) == 48
    if algo == "vanilla":
        assert all(float(r[k]) == 0.0 for r in rows for k in r if k.startswith("mu_"))
    assert len(read_csv(out / "progress.csv")) == info["rounds"]

    agent = load_agent(out)
    model = CurriculumPPO.load(out / "model.zip", device="cpu")  # our own file, just written
    for obs in real_observations:
        expected, _ = model.predict(agent.normalizer.normalize(obs), deterministic=True)
        np.testing.assert_array_equal(agent.act(obs), expected)
        np.testing.assert_array_equal(agent.act(obs), agent.act(obs))
    # the zip holds the trained weights, not the initial ones
    fresh = CurriculumPPO.load(out / "model.zip", device="cpu").policy.state_dict()
    assert all(torch.equal(fresh[k], agent.policy.state_dict()[k]) for k in fresh)


def test_curve_and_bit_for_bit_resume_on_energyplus(tmp_path):
    kw = dict(algo="activeplr", timesteps=4 * 48, seed=1, episode_days=2, n_envs=1, eval_every=2,
              checkpoint_every=2)
    scen = [s for s in __import__("weatherfit.scenarios", fromlist=["x"]).load_scenarios(("phi0", "extreme"))
            if s.name in ("phi0", "cold_snap")]
    a = train(TrainConfig(**kw), tmp_path / "a", quiet=True, scenarios=scen)
    b = train(TrainConfig(**kw), tmp_path / "b", quiet=True, scenarios=scen, stop_after_episodes=2)
    train(TrainConfig(**kw), tmp_path / "b", quiet=True, scenarios=scen, resume=True)
    assert (a / "levels.csv").read_bytes() == (b / "levels.csv").read_bytes()
    assert (a / "eval_curve.csv").read_bytes() == (b / "eval_curve.csv").read_bytes()
    curve = read_csv(a / "eval_curve.csv")
    assert [(r["episode"], r["scenario"]) for r in curve] == [
        (e, s) for e in ("0", "2", "4") for s in ("phi0", "cold_snap")]
    assert all(np.isfinite(float(r["reward_mean"])) and float(r["reward_mean"]) <= 0 for r in curve)
    for name in ("policy.pt", "optimizer.pt"):
        assert (a / "checkpoints/latest" / name).read_bytes() == \
            (b / "checkpoints/latest" / name).read_bytes(), name


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_two_environments_in_subprocesses(tmp_path):
    cfg = TrainConfig(algo="activeplr", timesteps=2 * 2 * 48, seed=0, episode_days=2, n_envs=2,
                      eval_every=0, checkpoint_every=0)
    out = train(cfg, tmp_path / "k2", quiet=True)
    rows = [r for r in read_csv(out / "levels.csv") if r["status"] == "ok"]
    assert len(rows) == 4 and {r["env_index"] for r in rows} == {"0", "1"}
    assert len({r["seed"] for r in rows}) == 4
    load_agent(out).act(np.zeros(20, np.float32))


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_full_year_episode_the_paper_default(tmp_path):
    cfg = TrainConfig(algo="vanilla", timesteps=8760, seed=0, n_envs=1, eval_every=0, checkpoint_every=0)
    out = train(cfg, tmp_path / "year", quiet=True)
    rows = [r for r in read_csv(out / "levels.csv") if r["status"] == "ok"]
    assert len(rows) == 1 and int(rows[0]["episode_length"]) == 8760 and rows[0]["start_day"] == "1"
    assert json.loads((out / "run.json").read_text())["hyperparameters"]["n_steps"] == 8760
