"""Your own agent in the harness: SB3 zips of any algorithm (with VecNormalize), `module:factory`
policies, names, one-line refusals, the manifest's change detection, and the end-to-end path a
new user takes (train a stock PPO on gymnasium.make, evaluate it with a function policy beside
the RBC from the command line and from a plain script without a __main__ guard)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest

from _evaluation_fakes import fake_episode
from evaluation.agents import build_policy, resolve_agent, resolve_agents
from evaluation.executors import LocalExecutor
from evaluation.manifest import ManifestMismatch
from evaluation.policies import Policy, SB3Policy
from evaluation.runner import run_evaluation
from weatherfit.scenarios import load_scenarios

REPO = Path(__file__).resolve().parents[1]


def _spaces(normalized: bool = False):
    from training.env.building_env import OBSERVATION_HIGH, OBSERVATION_LOW

    obs = (gym.spaces.Box(0.0, 1.0, (20,), np.float32) if normalized
           else gym.spaces.Box(OBSERVATION_LOW, OBSERVATION_HIGH, dtype=np.float32))
    return obs, gym.spaces.Box(-1.0, 1.0, (2,), np.float32)


class SpacesEnv(gym.Env):
    """Just the spaces: SB3 builds and saves a model without stepping it."""

    def __init__(self, obs_space, act_space):
        self.observation_space, self.action_space = obs_space, act_space

    def reset(self, *, seed=None, options=None):
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, False, False, {}


def _save(algo, path: Path, normalized=False, seed=5, **kw) -> Path:
    model = algo("MlpPolicy", SpacesEnv(*_spaces(normalized)), seed=seed, device="cpu", **kw)
    model.save(path)
    return path


def _raw_obs(seed=0):
    obs_space, _ = _spaces()
    rng = np.random.default_rng(seed)
    return (obs_space.low + rng.random(20) * (obs_space.high - obs_space.low)).astype(np.float32)


@pytest.mark.parametrize("algo_name", ["PPO", "A2C", "SAC", "TD3"])
def test_any_sb3_algorithm_acts_as_its_own_loader_predicts(tmp_path, algo_name):
    import stable_baselines3 as sb3

    algo = getattr(sb3, algo_name)
    kw = {"policy_kwargs": {"net_arch": [16, 16]}}
    if algo_name in ("SAC", "TD3"):
        kw["buffer_size"] = 10
    zip_path = _save(algo, tmp_path / "m.zip", **kw)
    mine = SB3Policy(zip_path)
    theirs = algo.load(zip_path, device="cpu")
    assert isinstance(mine, Policy) and mine.observation_kind == "raw" and mine.seed == 5
    for k in range(5):
        obs = _raw_obs(k)
        np.testing.assert_allclose(mine.act(obs), theirs.predict(obs, deterministic=True)[0], rtol=0, atol=1e-6)


def test_a_model_trained_on_normalized_observations_with_vecnormalize_sees_what_it_saw(tmp_path):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from training.env.building_env import BuildingEnv
    from training.env.normalization import NormalizeObservation

    venv = VecNormalize(DummyVecEnv([lambda: SpacesEnv(*_spaces(normalized=True))]))
    venv.obs_rms.mean = np.linspace(0.2, 0.8, 20)
    venv.obs_rms.var = np.linspace(0.01, 0.2, 20)
    model = PPO("MlpPolicy", venv, seed=1, device="cpu", policy_kwargs={"net_arch": [8]})
    model.save(tmp_path / "norm.zip")
    venv.save(tmp_path / "norm_vecnormalize.pkl")
    spec = resolve_agent(str(tmp_path / "norm.zip"))
    assert spec.kind == "sb3" and spec.vecnormalize == str(tmp_path / "norm_vecnormalize.pkl")
    assert spec.name == spec.algo == "norm" and spec.train_seed == 1 and "+" in spec.source_sha256
    env = BuildingEnv()
    policy = build_policy(spec, 0)
    policy.bind_env(env)
    normalizer = NormalizeObservation(env).normalizer
    stats = VecNormalize.load(str(tmp_path / "norm_vecnormalize.pkl"), DummyVecEnv([lambda: SpacesEnv(
        *_spaces(normalized=True))]))
    stats.training = False
    for k in range(3):
        obs = _raw_obs(k)
        seen = stats.normalize_obs(normalizer.normalize(obs))
        np.testing.assert_allclose(policy.act(obs), model.predict(seen, deterministic=True)[0], atol=1e-6)
    # Sampled actions: the Gaussian's mean is the deterministic action (before clipping).
    mean, std = policy.action_distribution(_raw_obs(0))
    assert mean.shape == std.shape == (2,) and np.all(std > 0)
    sampled = build_policy(spec, 0, actions="stochastic", scenario="phi0")
    sampled.bind_env(env)
    sampled.reset()
    a = sampled.act(_raw_obs(0))
    sampled.reset()
    np.testing.assert_array_equal(a, sampled.act(_raw_obs(0)))  # reproducible per episode


def test_a_zip_of_another_env_is_refused_in_one_line(tmp_path):
    from stable_baselines3 import PPO

    PPO("MlpPolicy", SpacesEnv(gym.spaces.Box(-1, 1, (5,), np.float32), _spaces()[1]), device="cpu").save(
        tmp_path / "other.zip")
    with pytest.raises(ValueError, match="other.zip: the model's observation space") as info:
        resolve_agent(str(tmp_path / "other.zip"))
    assert "\n" not in str(info.value)
    (tmp_path / "junk.zip").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="junk.zip: not a stable-baselines3 model zip"):
        resolve_agent(str(tmp_path / "junk.zip"))
    with pytest.raises(ValueError, match="no such model zip"):
        resolve_agent(str(tmp_path / "missing.zip"))


@pytest.fixture
def policy_module(tmp_path, monkeypatch):
    (tmp_path / "userpolicies.py").write_text(textwrap.dedent("""
        import numpy as np

        def hold(seed=None):
            return lambda obs: np.array([0.0, 0.0], np.float32)

        class Counting:
            def __init__(self):
                self.resets = 0
            def reset(self):
                self.resets += 1
            def act(self, obs):
                return np.array([0.5, -0.5], np.float32)

        def seeded(seed):
            rng = np.random.default_rng(seed)
            return lambda obs: rng.uniform(-1, 1, 2).astype(np.float32)

        def broken():
            return 42

        not_callable = 3
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    for name in [m for m in sys.modules if m == "userpolicies"]:
        del sys.modules[name]


def test_factories_give_policies_named_after_them_or_as_told(policy_module):
    hold, counting, mine = resolve_agents(["userpolicies:hold", "userpolicies:Counting", "mine=userpolicies:seeded"])
    assert (hold.name, hold.kind, hold.source, hold.train_seed) == ("hold", "factory", "userpolicies:hold", None)
    assert counting.name == "Counting" and mine.name == mine.algo == "mine"
    assert hold.source_sha256 and not hold.is_baseline
    np.testing.assert_array_equal(build_policy(hold, 0).act(_raw_obs()), [0.0, 0.0])
    p = build_policy(counting, 0)
    assert isinstance(p, Policy) and p.resets == 0
    # seed= is the eval seed: the same seed, the same actions; another seed, others.
    a0, a0b, a1 = (build_policy(mine, s).act(_raw_obs()) for s in (0, 0, 1))
    np.testing.assert_array_equal(a0, a0b)
    assert not np.array_equal(a0, a1)


@pytest.mark.parametrize("spec, message", [
    ("nosuchmodule_xyz:make", "cannot import module 'nosuchmodule_xyz'"),
    ("userpolicies:missing", "has no attribute 'missing'"),
    ("userpolicies:not_callable", "is not callable"),
    ("userpolicies:broken", "returned int, which has no act"),
    ("__main__:make", "move the factory into a module"),
    ("rbc=userpolicies:hold", "is a baseline's name"),
    ("nothing-here", "neither a baseline"),
])
def test_bad_factories_are_refused_in_one_line(policy_module, spec, message):
    with pytest.raises(ValueError, match=message) as info:
        resolve_agent(spec)
    assert "\n" not in str(info.value)


def test_the_cli_refuses_a_bad_agent_with_exit_2_and_writes_nothing(policy_module, tmp_path):
    env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{policy_module}"}
    out = tmp_path / "res"
    proc = subprocess.run([sys.executable, "-m", "evaluation", "run", "--agents", "userpolicies:broken", "rbc",
                           "--scenarios", "phi0", "--fidelity", "1h", "--episode-days", "1", "--out", str(out)],
                          capture_output=True, text=True, env=env, cwd=REPO, timeout=120)
    assert proc.returncode == 2
    assert "userpolicies:broken" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_a_changed_zip_or_factory_module_is_not_mixed_into_old_results(policy_module, tmp_path):
    from stable_baselines3 import PPO

    scen = [s for s in load_scenarios(("phi0",))]
    zip_path = _save(PPO, tmp_path / "agent.zip", policy_kwargs={"net_arch": [8]})
    agents = resolve_agents([str(zip_path), "userpolicies:hold", "rbc"])
    out = tmp_path / "res"
    summary = run_evaluation(out, agents, scen, ["1h"], [0], episode_fn=fake_episode,
                             executor=LocalExecutor(workers=1), quiet=True)
    assert sorted(summary.results["agent"]) == ["agent", "hold", "rbc"]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["agents"]["agent"]["kind"] == "sb3" and manifest["agents"]["hold"]["kind"] == "factory"
    assert "kind" not in manifest["agents"]["rbc"]  # the project's own kinds keep their record
    _save(PPO, zip_path, seed=9, policy_kwargs={"net_arch": [8]})  # retrained under the same name
    with pytest.raises(ManifestMismatch, match="agent 'agent' changed"):
        run_evaluation(out, resolve_agents([str(zip_path)]), scen, ["1h"], [0], episode_fn=fake_episode,
                       executor=LocalExecutor(workers=1), quiet=True)


def test_evaluate_refuses_a_function_of_the_script_itself():
    from evaluation.api import _agent_spec

    def local(seed=None):
        return None

    with pytest.raises(ValueError, match="move it into a module"):
        _agent_spec(local)
    assert _agent_spec(np.zeros) == "numpy:zeros"


TRAIN = """
import gymnasium as gym
import weatherfit  # registers the ids
from stable_baselines3 import PPO

env = gym.make("weatherfit/Building-v0", episode_days=1, run_root={run_root!r})
model = PPO("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=2, seed=7, device="cpu")
model.learn(total_timesteps=256)
model.save({zip!r})
print("steps", model.num_timesteps)
"""

SCRIPT = """
import os
import evaluation
import userpolicies

with open({mark!r}, "a") as fh:  # once per process that runs this file
    fh.write(str(os.getpid()) + "\\n")
df = evaluation.evaluate([{zip!r}, userpolicies.hold, "rbc"], out={out!r}, scenarios=["phi0"], seeds=[0],
                         episode_days=1, workers=2)
df[["agent", "status", "reward_mean", "steps"]].to_csv({csv!r}, index=False)
"""


@pytest.mark.energyplus
@pytest.mark.timeout(900)
def test_a_stock_ppo_and_a_function_policy_beside_the_rbc_from_the_cli_and_a_plain_script(policy_module, tmp_path):
    env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{policy_module}"}
    zip_path = tmp_path / "my_ppo.zip"
    train = subprocess.run([sys.executable, "-c", TRAIN.format(run_root=str(tmp_path / "eplus"), zip=str(zip_path))],
                           capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600)
    assert train.returncode == 0, train.stderr[-3000:]
    assert "steps 256" in train.stdout and zip_path.is_file()

    out = tmp_path / "cli"
    run = subprocess.run([sys.executable, "-m", "evaluation", "run", "--agents", str(zip_path), "userpolicies:hold",
                          "rbc", "--scenarios", "phi0", "--fidelity", "1h", "--seeds", "0", "--episode-days", "1",
                          "--start-day", "10", "--workers", "2", "--out", str(out), "--quiet"],
                         capture_output=True, text=True, env=env, cwd=REPO, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    rows = pd.read_parquet(out / "episodes.parquet")
    assert sorted(rows["agent"]) == ["hold", "my_ppo", "rbc"]
    assert (rows["status"] == "ok").all() and (rows["steps"] == 24).all()
    assert rows["reward_mean"].notna().all() and (rows["reward_mean"] < 0).all()
    assert rows.set_index("agent").loc["my_ppo", "train_seed"] == 7
    # Three different controllers: three different outcomes on the same weather.
    assert rows["reward_mean"].nunique() == 3
    # The report's leaderboard, its first section, lists all three on the same episode.
    report = subprocess.run([sys.executable, "-m", "reports", "build", str(out), "--out", str(tmp_path / "report"),
                             "--quiet"], capture_output=True, text=True, env=env, cwd=REPO, timeout=600)
    assert report.returncode == 0, report.stderr[-3000:]
    board = pd.read_csv(tmp_path / "report" / "tables" / "leaderboard.csv")
    assert sorted(board["algo"]) == ["hold", "my_ppo", "rbc"] and (board["common_episodes"] == 1).all()
    best = rows.sort_values("reward_mean", ascending=False)["algo"].tolist()
    assert board.sort_values("rank")["algo"].tolist() == best
    md = (tmp_path / "report" / "report.md").read_text()
    assert md.index("## Leaderboard") < md.index("## Headline")
    assert "Not shown: none of the paper's algorithms" in md  # its claims are all about them

    # The same from a plain script, no __main__ guard: the workers must not run it again.
    script = tmp_path / "evaluate_mine.py"
    mark, csv = tmp_path / "ran.txt", tmp_path / "rows.csv"
    script.write_text(SCRIPT.format(mark=str(mark), zip=str(zip_path), out=str(tmp_path / "api"), csv=str(csv)))
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env, cwd=tmp_path,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert len(mark.read_text().split()) == 1, "a worker process ran the script again"
    api = pd.read_csv(csv)
    assert sorted(api["agent"]) == ["hold", "my_ppo", "rbc"] and (api["status"] == "ok").all()
    assert not (tmp_path / "api" / "errors").exists() or not any((tmp_path / "api" / "errors").iterdir())


def test_the_docs_policy_example_is_a_working_factory(tmp_path, monkeypatch):
    text = (REPO / "docs/own-agent.md").read_text()
    section = text[text.index("## The Policy protocol"):]
    code = section[section.index("```python") + len("```python"):section.index("```", section.index("```python") + 9)]
    (tmp_path / "docs_policy_example.py").write_text(code)
    monkeypatch.syspath_prepend(str(tmp_path))
    from training.env import setpoints_to_action

    spec = resolve_agent("docs_policy_example:make_policy")
    policy = build_policy(spec, 0)
    assert isinstance(policy, Policy)
    np.testing.assert_allclose(policy.act(_raw_obs()), setpoints_to_action(20.0, 24.0))
