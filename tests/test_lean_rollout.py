"""The lean rollout loop gives SB3's collect_rollouts' transitions bit for bit (fake env)."""
from __future__ import annotations

import csv

import numpy as np
import torch

import fake_building_env as fake
from training.learning import lean_rollout
from training.learning.policy import MCDropoutPolicy
from training.runs.train_run import PPOConfig, TrainConfig, train

BUFFER_FIELDS = ("observations", "actions", "rewards", "episode_starts", "values", "log_probs", "returns",
                 "advantages")


def _run(tmp, name, *, lean_loop: bool, monkeypatch, env=fake.FakeBuildingEnv, episodes=4, n_envs=2,
         algo="vanilla", vec_env="dummy"):
    seen = []

    def hook(model, rec):
        buf = model.rollout_buffer
        seen.append(({k: getattr(buf, k).copy() for k in BUFFER_FIELDS},
                     [dict(e, t=0) for e in model.ep_info_buffer], int(model.num_timesteps)))

    with monkeypatch.context() as m:
        if not lean_loop:
            m.setattr(lean_rollout, "supported", lambda *a: False)
        calls = []
        original = lean_rollout.collect_rollout
        m.setattr(lean_rollout, "collect_rollout", lambda *a, **k: calls.append(1) or original(*a, **k))
        cfg = TrainConfig(algo=algo, timesteps=24 * episodes, seed=5, episode_days=1, n_envs=n_envs,
                          eval_every=0, checkpoint_every=1, ppo=PPOConfig(n_epochs=2, batch_size=16))
        out = train(cfg, tmp / name, env_factory=env, vec_env=vec_env, quiet=True,
                    base_level_fn=lambda day: np.full(5, 0.3), round_hook=hook)
    assert bool(calls) == lean_loop
    return out, seen


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_the_lean_loop_gives_sb3s_transitions_bit_for_bit(tmp_path, monkeypatch):
    a, seen_a = _run(tmp_path, "sb3-loop", lean_loop=False, monkeypatch=monkeypatch)
    b, seen_b = _run(tmp_path, "lean-loop", lean_loop=True, monkeypatch=monkeypatch)
    assert len(seen_a) == len(seen_b) == 2
    for (buf_a, ep_a, n_a), (buf_b, ep_b, n_b) in zip(seen_a, seen_b, strict=True):
        for k in BUFFER_FIELDS:
            assert buf_a[k].dtype == buf_b[k].dtype and np.array_equal(buf_a[k], buf_b[k]), k
        assert ep_a == ep_b and n_a == n_b
    # a year's end (here a day's) is bootstrapped with the critic in both: the last reward differs
    # from the env's own
    assert (seen_a[0][0]["episode_starts"][0] == 1).all()
    for name in ("levels.csv", "checkpoints/latest/policy.pt", "checkpoints/latest/optimizer.pt",
                 "checkpoints/latest/torch_rng.pt"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    keep = [k for k in _rows(a / "progress.csv")[0] if k.startswith(("train/", "rollout/ep_"))]
    assert [{k: r[k] for k in keep} for r in _rows(a / "progress.csv")] == \
        [{k: r[k] for k in keep} for r in _rows(b / "progress.csv")]


def test_a_failed_episode_is_handled_as_sb3s_loop_does(tmp_path, monkeypatch):
    """An EnergyPlus failure mid-round: inert transitions, the round discarded, the same in both loops."""
    kw = dict(monkeypatch=monkeypatch, env=fake.CrashingBuildingEnv, algo="dr", episodes=8)
    a, _ = _run(tmp_path, "sb3-loop", lean_loop=False, **kw)
    b, _ = _run(tmp_path, "lean-loop", lean_loop=True, **kw)
    ra, rb = _rows(a / "levels.csv"), _rows(b / "levels.csv")
    assert ra == rb and {r["status"] for r in ra} >= {"failed"}


def test_the_lean_loop_through_subprocess_envs_gives_the_same_run(tmp_path, monkeypatch):
    """Any VecEnv goes through its own ``step``: SubprocVecEnv gives the in-process run's files."""
    a, _ = _run(tmp_path, "dummy", lean_loop=True, monkeypatch=monkeypatch)
    b, _ = _run(tmp_path, "subproc", lean_loop=True, monkeypatch=monkeypatch, vec_env="subproc")
    for name in ("levels.csv", "checkpoints/latest/policy.pt", "checkpoints/latest/optimizer.pt"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_act_batch_is_forward_bit_for_bit():
    import gymnasium as gym

    pol = MCDropoutPolicy(gym.spaces.Box(0.0, 1.0, (20,), np.float32), gym.spaces.Box(-1.0, 1.0, (2,), np.float32),
                          lambda _: 5e-5)
    pol.set_training_mode(False)
    obs = np.random.default_rng(0).random((3, 20), dtype=np.float32)
    torch.manual_seed(1)
    with torch.no_grad():
        ref = [t.numpy() for t in pol(torch.as_tensor(obs))]
    ref_state = torch.get_rng_state()
    torch.manual_seed(1)
    with torch.no_grad():
        got = pol.act_batch(obs)
    for x, y in zip(ref, got, strict=True):
        assert x.dtype == y.dtype and np.array_equal(x, y)
    assert torch.equal(torch.get_rng_state(), ref_state)  # the same draws from torch's generator
