"""Training plumbing on a test double of the environment: level and score hand-over,
robust PLR, bit-for-bit resume, loading. (The real-EnergyPlus runs are in
test_agent_smoke.py.)"""
import csv
import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch

import fake_building_env as fake
from training.runs.trained_agent import load_agent
from training.learning.curricula import CurriculumConfig
from training.runs.train_run import TrainConfig, train

DAYS = 1  # 24-step episodes


@dataclass
class FakeScenario:
    name: str
    config: np.ndarray
    weather: str = "unused.epw"


def scenarios():
    base = fake.FakeBuildingEnv().base
    hot = base.copy()
    hot[0, 1] = 20.0
    return [FakeScenario("phi0", base), FakeScenario("hot", hot)]


def run(tmp, algo, episodes, *, n_envs=1, seed=0, name="run", eval_every=0, **kw):
    cfg_kw = {k: kw.pop(k) for k in list(kw) if k in ("curriculum", "checkpoint_every")}
    cfg = TrainConfig(
        algo=algo, timesteps=24 * DAYS * episodes, seed=seed, episode_days=DAYS, n_envs=n_envs,
        eval_every=eval_every, **cfg_kw)
    cfg.ppo.n_epochs = 2  # plumbing tests: keep the updates cheap
    return train(cfg, tmp / name, env_factory=fake.FakeBuildingEnv, vec_env="dummy", quiet=True,
                 scenarios=scenarios(), base_level_fn=lambda day: np.full(5, 0.3), **kw)


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def phi_of(row):
    return np.array([float(row[k]) for k in row if k.startswith("phi_")])


def played(log):
    """The training episodes' real resets (not the base episode, not evaluation)."""
    return [e for e in log if "level" in e["options"] or
            ("config" in e["options"] and "weather_path" not in e["options"])]


def test_each_episode_plays_the_chosen_level_and_gets_its_own_return(tmp_path):
    fake.LOG.clear()
    out = run(tmp_path, "dr", 6, n_envs=2)
    rows = read_csv(out / "levels.csv")
    assert [int(r["episode"]) for r in rows] == list(range(6))
    assert [int(r["env_index"]) for r in rows] == [0, 1] * 3
    resets = played(fake.LOG)
    assert len(resets) == 6  # the VecEnv's automatic resets started nothing
    by_seed = {e["seed"]: e for e in resets}
    assert len(by_seed) == 6  # every episode its own noise seed
    for r in rows:
        e = by_seed[int(r["seed"])]
        np.testing.assert_allclose(phi_of(r), e["level"], atol=1e-12)
        assert float(r["episode_return"]) == pytest.approx(e["return"], abs=1e-5)
        assert int(r["start_day"]) == e["start_day"]
    # DR: six different levels, not one repeated
    assert len({tuple(np.round(phi_of(r), 6)) for r in rows}) == 6


def test_plr_scores_go_to_the_level_that_earned_them(tmp_path):
    out = run(tmp_path, "rplr", 8, seed=1, curriculum=CurriculumConfig(n_plr=3, plr_rescore=True),
              checkpoint_every=1)
    rows = read_csv(out / "levels.csv")
    state = json.loads((out / "checkpoints/latest/state.json").read_text())["curriculum"]["buffer"]
    assert len(state["levels"]) == 3
    assert any(r["replayed"] == "True" for r in rows)
    for i, level in enumerate(state["levels"]):
        mine = [r for r in rows if r["buffer_index"] == str(i)]
        np.testing.assert_allclose(phi_of(mine[0]), level)  # the new level entered as played
        for r in mine:
            np.testing.assert_allclose(phi_of(r), level)  # replays play the buffer's level
        assert state["scores"][i] == pytest.approx(float(mine[-1]["score"]), rel=1e-12)
        assert state["last_played"][i] == int(mine[-1]["episode"])


def test_robust_plr_new_level_rounds_leave_params_and_optimizer_untouched(tmp_path):
    snaps = []

    def hook(model, rec):
        snaps.append((rec.updated,
                      {k: v.clone() for k, v in model.policy.state_dict().items()},
                      repr(model.policy.optimizer.state_dict())))

    run(tmp_path, "rplr", 10, seed=4, curriculum=CurriculumConfig(n_plr=6), round_hook=hook)
    kinds = [u for u, _, _ in snaps]
    assert kinds[0] is False and True in kinds
    pairs = list(zip(snaps, snaps[1:], strict=False))
    # at least one new-level round *after* an update, when Adam has state to disturb
    assert any(prev[0] and not cur[0] for prev, cur in pairs)
    for prev, cur in pairs:
        same_params = all(torch.equal(prev[1][k], cur[1][k]) for k in prev[1])
        if cur[0]:
            assert not same_params
        else:
            assert same_params and prev[2] == cur[2]
    assert "'state': {}" in snaps[0][2]  # the first (new-level) round: no Adam step at all


def test_resume_is_bit_for_bit(tmp_path):
    kw = dict(curriculum=CurriculumConfig(n_plr=3, ascent_steps=5), checkpoint_every=2, eval_every=2)
    a = run(tmp_path, "activeplr", 6, seed=2, name="a", **kw)
    b = run(tmp_path, "activeplr", 6, seed=2, name="b", stop_after_episodes=3, **kw)
    assert json.loads((b / "run.json").read_text())["status"] == "stopped"
    assert len(read_csv(b / "levels.csv")) == 3
    # a crash after the checkpoint leaves rows the resumed run must drop
    with open(b / "levels.csv", "a") as fh:
        fh.write("garbage row\n")
    cfg = TrainConfig.from_dict(json.loads((b / "run.json").read_text())["config"])
    train(cfg, b, resume=True, env_factory=fake.FakeBuildingEnv, vec_env="dummy", quiet=True,
          scenarios=scenarios(), base_level_fn=lambda day: np.full(5, 0.3))
    assert json.loads((b / "run.json").read_text())["status"] == "complete"
    assert (a / "levels.csv").read_text() == (b / "levels.csv").read_text()
    assert (a / "eval_curve.csv").read_text() == (b / "eval_curve.csv").read_text()
    pa = torch.load(a / "checkpoints/latest/policy.pt", weights_only=True)
    pb = torch.load(b / "checkpoints/latest/policy.pt", weights_only=True)
    assert all(torch.equal(pa[k], pb[k]) for k in pa)
    oa = torch.load(a / "checkpoints/latest/optimizer.pt", weights_only=True)
    ob = torch.load(b / "checkpoints/latest/optimizer.pt", weights_only=True)
    assert repr(oa) == repr(ob)
    assert len(read_csv(b / "progress.csv")) == len(read_csv(a / "progress.csv"))


def test_resume_refuses_a_different_configuration(tmp_path):
    out = run(tmp_path, "dr", 1, name="c")
    cfg = TrainConfig(algo="dr", timesteps=48, seed=5, episode_days=DAYS, eval_every=0)
    with pytest.raises(ValueError, match="different configuration"):
        train(cfg, out, resume=True, env_factory=fake.FakeBuildingEnv, vec_env="dummy", quiet=True)
    with pytest.raises(FileExistsError, match="--resume"):
        train(cfg, out, env_factory=fake.FakeBuildingEnv, vec_env="dummy", quiet=True)


def test_loaded_agent_acts_like_the_trained_policy(tmp_path):
    out = run(tmp_path, "vanilla", 2, name="v")
    agent = load_agent(out)
    info = json.loads((out / "run.json").read_text())
    assert agent.algo == "vanilla" and agent.name == "v"
    from training.runs.checkpoint import latest_checkpoint
    from training.learning.policy import MCDropoutPolicy
    import gymnasium as gym

    pol = MCDropoutPolicy(gym.spaces.Box(0, 1, (20,), np.float32), gym.spaces.Box(-1, 1, (2,), np.float32),
                          lambda _: 0.0, hidden_sizes=(256, 256))
    pol.load_state_dict(torch.load(latest_checkpoint(out) / "policy.pt", weights_only=True))
    pol.set_training_mode(False)
    rng = np.random.default_rng(0)
    lo, hi = np.array(info["normalizer"]["low"]), np.array(info["normalizer"]["high"])
    for _ in range(5):
        raw = lo + rng.uniform(-0.1, 1.1, 20) * (hi - lo)
        a1, a2 = agent.act(raw), agent.act(raw)
        np.testing.assert_array_equal(a1, a2)
        expected, _ = pol.predict(agent.normalizer.normalize(raw), deterministic=True)
        np.testing.assert_array_equal(a1, expected)
        assert a1.shape == (2,) and np.all(np.abs(a1) <= 1)


def test_cli_routes_flags_to_train():
    res = subprocess.run([sys.executable, "-m", "training", "--algo", "vanilla", "--help"],
                         capture_output=True, text=True, timeout=120,
                         cwd=Path(__file__).resolve().parents[1])
    assert res.returncode == 0 and "--episode-days" in res.stdout and "--resume" in res.stdout


def test_a_round_energyplus_cannot_finish_is_discarded_and_training_goes_on(tmp_path):
    snaps = []
    out = train(TrainConfig(algo="dr", timesteps=24 * 8, seed=3, episode_days=1, n_envs=2, eval_every=0),
                tmp_path / "crash", env_factory=fake.CrashingBuildingEnv, vec_env="dummy", quiet=True,
                base_level_fn=lambda day: np.full(5, 0.3),
                round_hook=lambda m, rec: snaps.append((rec.failed, m.num_timesteps,
                                                        [p.clone() for p in m.policy.parameters()])))
    rows = read_csv(out / "levels.csv")
    failed = [r for r in rows if r["status"] == "failed"]
    assert any(float(r["phi_drybulb"]) > 0.8 for r in failed)  # died in a step
    assert any(float(r["phi_relhum"]) < 0.1 for r in failed)  # died in the warm-up
    assert all(float(r["phi_drybulb"]) > 0.8 or float(r["phi_relhum"]) < 0.1 for r in failed)
    assert all("Severe" in r["error"] for r in failed)
    for r in rows:
        partner = [q for q in rows if q["round"] == r["round"] and q is not r][0]
        if r["status"] == "failed":
            assert partner["status"] in ("failed", "discarded") and r["updated"] == "False"
        if r["status"] == "ok":
            assert partner["status"] == "ok"
    assert sum(r["status"] == "ok" for r in rows) == 8  # the budget counts completed episodes only
    info = json.loads((out / "run.json").read_text())
    assert info["num_timesteps"] == 24 * 8 and info["status"] == "complete"
    for prev, cur in zip(snaps, snaps[1:], strict=False):
        if cur[0]:  # a failed round changes nothing
            assert cur[1] == prev[1] and all(torch.equal(a, b) for a, b in zip(prev[2], cur[2], strict=False))


def test_levels_csv_records_the_ascent_diagnostics(tmp_path):
    out = run(tmp_path, "activeplr", 6, seed=3, curriculum=CurriculumConfig(n_plr=3, ascent_steps=8))
    rows = read_csv(out / "levels.csv")
    ascent = [r for r in rows if r["source"] == "ascent"]
    replays = [r for r in rows if r["source"] == "replay"]
    assert ascent and replays
    for r in ascent:
        d = {k: float(r[k]) for k in r if k.startswith("ascent_")}
        assert len(d) == 5 and all(np.isfinite(v) for v in d.values())
        assert d["ascent_uncertainty_phi0"] > 0 and d["ascent_grad_norm_phi0"] > 0
        # φ0 of these runs is 0.3 everywhere (base_level_fn); φ is what the env applied.
        dist = float(np.linalg.norm(phi_of(r) - 0.3))
        assert d["ascent_distance"] == pytest.approx(dist, rel=1e-4, abs=1e-6)
        assert d["ascent_regulariser"] == pytest.approx(0.5 * d["ascent_distance"], rel=1e-12)
    assert all(r[k] == "" for r in replays for k in r if k.startswith("ascent_"))


def test_a_run_from_before_the_diagnostics_resumes_with_its_own_header(tmp_path):
    from training.runs.train_run import LEGACY_LEVEL_COLUMNS

    kw = dict(curriculum=CurriculumConfig(n_plr=3, ascent_steps=3), checkpoint_every=1)
    b = run(tmp_path, "activeplr", 4, seed=2, name="old", stop_after_episodes=2, **kw)
    rows = read_csv(b / "levels.csv")
    with open(b / "levels.csv", "w", newline="") as fh:  # as an older version wrote it
        w = csv.DictWriter(fh, fieldnames=LEGACY_LEVEL_COLUMNS, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    cfg = TrainConfig.from_dict(json.loads((b / "run.json").read_text())["config"])
    train(cfg, b, resume=True, env_factory=fake.FakeBuildingEnv, vec_env="dummy", quiet=True,
          base_level_fn=lambda day: np.full(5, 0.3))
    after = read_csv(b / "levels.csv")
    assert len(after) == 4 and list(after[0]) == list(LEGACY_LEVEL_COLUMNS)


def test_the_initial_policy_is_kept_as_an_agent_folder(tmp_path):
    out = run(tmp_path, "vanilla", 2, name="v0")
    first = load_agent(out / "initial")
    final = load_agent(out)
    assert (first.name, first.algo) == ("v0-initial", "vanilla-initial")
    again = run(tmp_path, "vanilla", 1, name="v1")  # same seed: the same initial weights
    sa, sb = first.policy.state_dict(), load_agent(again / "initial").policy.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert not all(torch.equal(sa[k], final.policy.state_dict()[k]) for k in sa)  # trained since
    from evaluation.agents import resolve_agents

    specs = resolve_agents([str(out), str(out / "initial")])
    assert [s.name for s in specs] == ["v0", "v0-initial"]


def test_a_run_recorded_before_the_model_hash_resumes_on_its_building_and_normaliser(tmp_path, monkeypatch):
    from training.env.building import SINERGYM_351_BUILDING
    from training.env.building_env import OBSERVATION_NAMES
    from training.env.normalization import build_normalizer
    from training.runs import train_run

    out = run(tmp_path, "vanilla", 2, name="old", stop_after_episodes=1, checkpoint_every=1)
    info = json.loads((out / "run.json").read_text())
    assert info["config"]["normalization"] == "sinergym-2.1.3"  # a new run's default
    # make it a run of the zoo's time: "5zone" without a model hash, the project's ranges
    for key in ("model_sha256", "normalization", "weather_clipping"):
        info["config"].pop(key)
    info["config"]["building"] = "5zone"
    old = build_normalizer(OBSERVATION_NAMES, normalization="weatherfit")
    info["normalizer"] = old.to_dict()
    (out / "run.json").write_text(json.dumps(info))
    made, normalizers = [], []

    def factory(**kwargs):
        made.append(kwargs)
        return fake.FakeBuildingEnv(**kwargs)

    class Recording(train_run.NormalizeObservation):
        def __init__(self, env, normalizer=None, normalization=None):
            super().__init__(env, normalizer, normalization)
            normalizers.append(self.normalizer)

    monkeypatch.setattr(train_run, "NormalizeObservation", Recording)
    cfg = TrainConfig.from_dict(info["config"])
    train(cfg, out, resume=True, env_factory=factory, vec_env="dummy", quiet=True,
          scenarios=scenarios(), base_level_fn=lambda day: np.full(5, 0.3))
    assert {(k["building"], k["weather_clipping"]) for k in made} == {(SINERGYM_351_BUILDING, "bounds-table")}
    assert normalizers and all(n.to_dict() == old.to_dict() for n in normalizers)
    assert json.loads((out / "run.json").read_text())["config"]["building"] == "5zone"  # the record is left alone
