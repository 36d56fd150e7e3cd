"""``--vec-env episodes``: each env's whole episode in a worker process (fake env).

Given the in-turn modes' action noise, the worker-played rounds give the lean loop's
buffer (bit for bit with one env, to float32 rounding with two); within the mode a run is
reproducible and resumes bit for bit after SIGKILL, its workers dying with it; run.json
records the mode and a run.json without it resumes as the dummy mode; errors in a worker
come back as the same errors.
"""
from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import torch

import fake_building_env as fake
from process_helpers import REPO, alive
from training.learning import episode_rollout
from training.runs.checkpoint import latest_checkpoint
from training.runs.run_files import read_json
from training.runs.train_run import PPOConfig, TrainConfig, train

pytestmark = pytest.mark.timeout(600)

BUFFER_FIELDS = ("observations", "actions", "rewards", "episode_starts", "values", "log_probs", "returns",
                 "advantages")
#: Transitions that do not depend on the network's rounding (the fake env's observations
#: depend on the level and the hour only; the starts on the episode boundaries).
EXACT_FIELDS = ("observations", "episode_starts")
FILES = ("levels.csv", "checkpoints/latest/policy.pt", "checkpoints/latest/optimizer.pt",
         "checkpoints/latest/torch_rng.pt")


def in_turn_noise(model, n_steps):
    """The in-turn loop's noise: per step one (n_envs, action_dim) draw from torch's generator."""
    dim = int(np.prod(model.action_space.shape))
    draws = torch.stack([torch.empty((model.n_envs, dim)).normal_() for _ in range(n_steps)])
    return [draws[:, j].contiguous() for j in range(model.n_envs)]


def _cfg(episodes, n_envs, algo="vanilla", **kw):
    return TrainConfig(algo=algo, timesteps=24 * episodes, seed=5, episode_days=1, n_envs=n_envs, eval_every=0,
                       checkpoint_every=n_envs, ppo=PPOConfig(n_epochs=2, batch_size=16), **kw)


def _run(tmp, name, vec_env, *, episodes=4, n_envs=2, env=fake.FakeBuildingEnv, algo="vanilla",
         monkeypatch=None, noise=None):
    seen = []

    def hook(model, rec):
        buf = model.rollout_buffer
        seen.append(({k: getattr(buf, k).copy() for k in BUFFER_FIELDS},
                     [dict(e, t=0) for e in model.ep_info_buffer], int(model.num_timesteps)))

    calls = []
    original = episode_rollout.collect_rollout
    with monkeypatch.context() as m:
        m.setattr(episode_rollout, "collect_rollout", lambda *a, **k: calls.append(1) or original(*a, **k))
        if noise is not None:
            m.setattr(episode_rollout, "episode_noise", noise)
        out = train(_cfg(episodes, n_envs, algo), tmp / name, env_factory=env, vec_env=vec_env, quiet=True,
                    base_level_fn=lambda day: np.full(5, 0.3), round_hook=hook)
    assert bool(calls) == (vec_env == "episodes")
    return out, seen


def _rows(path):
    if not Path(path).is_file():
        return []
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_one_env_given_the_in_turn_noise_is_the_dummy_run_bit_for_bit(tmp_path, monkeypatch):
    a, seen_a = _run(tmp_path, "dummy", "dummy", episodes=3, n_envs=1, monkeypatch=monkeypatch)
    b, seen_b = _run(tmp_path, "episodes", "episodes", episodes=3, n_envs=1, monkeypatch=monkeypatch,
                     noise=in_turn_noise)
    assert len(seen_a) == len(seen_b) == 3
    for (buf_a, ep_a, n_a), (buf_b, ep_b, n_b) in zip(seen_a, seen_b, strict=True):
        for k in BUFFER_FIELDS:
            assert buf_a[k].dtype == buf_b[k].dtype and np.array_equal(buf_a[k], buf_b[k]), k
        assert ep_a == ep_b and n_a == n_b
    for name in FILES:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_two_envs_given_the_in_turn_noise_give_the_lean_loops_buffer(tmp_path, monkeypatch):
    """The same transitions; only the rounding of a batch of 1 against a batch of 2 differs."""
    _, seen_a = _run(tmp_path, "dummy", "dummy", monkeypatch=monkeypatch)
    _, seen_b = _run(tmp_path, "episodes", "episodes", monkeypatch=monkeypatch, noise=in_turn_noise)
    assert len(seen_a) == len(seen_b) == 2
    for (buf_a, ep_a, n_a), (buf_b, ep_b, n_b) in zip(seen_a, seen_b, strict=True):
        for k in BUFFER_FIELDS:
            assert buf_a[k].dtype == buf_b[k].dtype, k
            if k in EXACT_FIELDS:
                assert np.array_equal(buf_a[k], buf_b[k]), k
            else:
                np.testing.assert_allclose(buf_b[k], buf_a[k], rtol=1e-4, atol=1e-5, err_msg=k)
        # the year's (here the day's) end bootstrapped in both: the last reward is not the env's
        assert (buf_b["episode_starts"][0] == 1).all() and not buf_b["episode_starts"][1:].any()
        assert [{k: e[k] for k in ("l",)} for e in ep_a] == [{k: e[k] for k in ("l",)} for e in ep_b]
        np.testing.assert_allclose([e["r"] for e in ep_b], [e["r"] for e in ep_a], rtol=1e-4)
        assert n_a == n_b


def test_the_mode_is_reproducible_and_its_noise_is_per_episode(tmp_path, monkeypatch):
    a, seen_a = _run(tmp_path, "a", "episodes", monkeypatch=monkeypatch)
    b, seen_b = _run(tmp_path, "b", "episodes", monkeypatch=monkeypatch)
    for name in FILES:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    d, seen_d = _run(tmp_path, "dummy", "dummy", monkeypatch=monkeypatch)
    # equivalent, not bit-identical to the in-turn modes: other noise, so other actions
    assert not np.array_equal(seen_a[0][0]["actions"], seen_d[0][0]["actions"])
    np.testing.assert_array_equal(seen_a[0][0]["observations"], seen_d[0][0]["observations"])
    # each env's noise: a generator of (run seed, episode), whatever the other envs
    assert episode_rollout.noise_seed(5, 0) != episode_rollout.noise_seed(5, 1) != episode_rollout.noise_seed(6, 1)
    info = read_json(a / "run.json")
    assert info["config"]["vec_env"] == info["hyperparameters"]["vec_env"] == "episodes"
    assert read_json(d / "run.json")["config"]["vec_env"] == "dummy"


def test_a_failed_episode_is_handled_as_in_the_dummy_mode(tmp_path, monkeypatch):
    """EnergyPlus errors in a worker's warm-up or step: the round discarded and redrawn, as in-process."""
    kw = dict(monkeypatch=monkeypatch, env=fake.CrashingBuildingEnv, algo="dr", episodes=8)
    a, _ = _run(tmp_path, "dummy", "dummy", **kw)
    b, _ = _run(tmp_path, "episodes", "episodes", noise=in_turn_noise, **kw)
    ra, rb = _rows(a / "levels.csv"), _rows(b / "levels.csv")
    keep = ["episode", "round", "env_index", "source", "status", "seed", *(k for k in ra[0] if k.startswith("phi_"))]
    assert [{k: r[k] for k in keep} for r in ra] == [{k: r[k] for k in keep} for r in rb]
    assert {r["status"] for r in rb} >= {"failed", "ok"}
    errors = [r["error"] for r in rb if r["status"] == "failed"]
    assert errors and errors == [r["error"] for r in ra if r["status"] == "failed"]


def test_a_run_json_without_the_mode_resumes_as_the_dummy_mode(tmp_path, monkeypatch):
    cfg = _cfg(6, 2)
    kw = dict(env_factory=fake.FakeBuildingEnv, quiet=True, base_level_fn=lambda day: np.full(5, 0.3))
    whole = train(cfg, tmp_path / "whole", vec_env="dummy", **kw)
    old = train(cfg, tmp_path / "old", vec_env="dummy", stop_after_episodes=2, **kw)
    info = read_json(old / "run.json")
    del info["config"]["vec_env"], info["hyperparameters"]["vec_env"]  # as every run made before the mode
    (old / "run.json").write_text(json.dumps(info))
    assert TrainConfig.from_dict(info["config"]).vec_env == "dummy"
    calls = []
    original = episode_rollout.collect_rollout
    monkeypatch.setattr(episode_rollout, "collect_rollout", lambda *a, **k: calls.append(1) or original(*a, **k))
    train(TrainConfig.from_dict(info["config"]), old, resume=True, **kw)  # no vec_env: the recorded one
    assert not calls
    for name in FILES:
        assert (old / name).read_bytes() == (whole / name).read_bytes(), name
    # a run of one mode does not resume under the other's noise
    with pytest.raises(ValueError, match="vec_env"):
        train(TrainConfig.from_dict(info["config"]), old, resume=True, vec_env="episodes", **kw)
    res = subprocess.run([sys.executable, "-m", "training", "train", "--resume", "--out", str(old),
                          "--vec-env", "episodes"], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "PYTHONPATH": str(REPO)})
    assert res.returncode == 2 and "--vec-env dummy" in res.stderr, res.stderr[-2000:]


def test_the_mode_needs_the_lean_arithmetic():
    with pytest.raises(ValueError, match="--vec-env episodes"):
        TrainConfig(algo="vanilla", timesteps=24, episode_days=1, arithmetic="sb3", vec_env="episodes")
    with pytest.raises(ValueError, match="--vec-env"):
        TrainConfig(algo="vanilla", timesteps=24, episode_days=1, vec_env="threads")


# -- errors and process lifetime ------------------------------------------------------------

class ExplodingEnv(fake.FakeBuildingEnv):
    """Raises a plain error on its 3rd step, and an EnergyPlusError when asked to."""

    def step(self, action):
        if self._t == 2:
            raise ValueError("boom in step 3")
        return super().step(action)

    def fail_like_energyplus(self):
        from training.env.simulation import EnergyPlusError

        raise EnergyPlusError("EnergyPlus ended", run_dir="/tmp/eplus-run-x", err_excerpt="** Severe  ** x")


def _vec(n=2, env=ExplodingEnv):
    import functools

    from training.runs.episode_workers import EpisodeWorkerVecEnv
    from training.runs.train_run import _training_env

    return EpisodeWorkerVecEnv([functools.partial(_training_env, env, {"episode_days": 1}) for _ in range(n)])


def test_errors_in_a_worker_are_raised_as_the_same_errors(tmp_path, monkeypatch):
    from training.env.simulation import EnergyPlusError
    from training.runs.episode_workers import WorkerDied

    env = _vec()
    try:
        with pytest.raises(EnergyPlusError, match="EnergyPlus ended") as err:
            env.env_method("fail_like_energyplus")
        assert err.value.run_dir == Path("/tmp/eplus-run-x") and err.value.err_excerpt == "** Severe  ** x"
        assert "in the episode worker" in str(err.value.__cause__)
        assert env.get_attr("failure") == [None, None]  # the pipes stay in step after an error
        pid = env.pids[1]
        os.kill(pid, signal.SIGKILL)
        with pytest.raises(WorkerDied, match=f"pid {pid}.*signal 9"):
            env.get_attr("failure")
    finally:
        env.close()
    assert not any(alive(p) for p in env.pids)
    with pytest.raises(ValueError, match="boom in step 3"):
        train(_cfg(2, 2), tmp_path / "boom", env_factory=ExplodingEnv, vec_env="episodes", quiet=True,
              base_level_fn=lambda day: np.full(5, 0.3))
    assert read_json(tmp_path / "boom" / "run.json")["status"] == "failed"


SCRIPT = textwrap.dedent("""
    import sys, time
    import numpy as np
    import fake_building_env as fake
    from training.learning.curricula import CurriculumConfig
    from training.runs.train_run import PPOConfig, TrainConfig, train
    from training.runs.run_folder import read_run

    class SlowEnv(fake.FakeBuildingEnv):  # a few ms per hour: a kill lands between rounds
        def step(self, action):
            time.sleep(0.004)
            return super().step(action)

    def main():
        out, resume, pids = sys.argv[1], sys.argv[2] == "resume", sys.argv[3]

        def hook(model, rec):
            with open(pids, "w") as fh:
                fh.write(" ".join(map(str, model.env.pids)))

        if resume:  # as the CLI: the configuration, the mode included, from run.json
            cfg = TrainConfig.from_dict(read_run(out).config)
        else:
            cfg = TrainConfig(algo="activeplr", timesteps=24 * 12, seed=3, episode_days=1, n_envs=2, eval_every=0,
                              checkpoint_every=4, ppo=PPOConfig(n_epochs=2, batch_size=16),
                              curriculum=CurriculumConfig(n_plr=2), vec_env="episodes")
        train(cfg, out, resume=resume, env_factory=SlowEnv, quiet=True, round_hook=hook,
              base_level_fn=lambda day: np.full(5, 0.3))


    if __name__ == "__main__":  # the workers' forkserver imports this file as __mp_main__
        main()
""")


def test_sigkill_between_checkpoints_then_resume_is_bit_for_bit_and_the_workers_die(tmp_path):
    script = tmp_path / "run_fake.py"
    script.write_text(SCRIPT)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), str(REPO / "tests")])}

    def start(out, mode="new"):
        return subprocess.Popen([sys.executable, str(script), str(out), mode, str(out) + ".pids"], env=env,
                                cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    whole, killed = tmp_path / "whole", tmp_path / "killed"
    ref = start(whole)
    proc = start(killed)
    deadline = time.monotonic() + 400
    while proc.poll() is None and time.monotonic() < deadline:  # after round 5, before the checkpoint at 12
        if len(_rows(killed / "levels.csv")) >= 10:
            break
        time.sleep(0.005)
    pids = [int(p) for p in Path(str(killed) + ".pids").read_text().split()]
    assert pids and all(alive(p) for p in pids)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read()[-3000:]
    deadline = time.monotonic() + 30
    while any(alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(alive(p) for p in pids), "episode workers outlived the SIGKILLed run"

    state = read_json(latest_checkpoint(killed) / "state.json")
    assert state["episodes"] == 8, "not killed between the checkpoints at 8 and 12"
    assert len(_rows(killed / "levels.csv")) > state["csv_rows"]["levels.csv"]
    res = subprocess.run([sys.executable, str(script), str(killed), "resume", str(killed) + ".pids"], env=env,
                         cwd=tmp_path, capture_output=True, text=True, timeout=400)
    assert res.returncode == 0, res.stderr[-3000:]
    out, err = ref.communicate(timeout=400)
    assert ref.returncode == 0, err[-3000:]
    for name in FILES:  # what tests/test_training_kill.py compares
        assert (killed / name).read_bytes() == (whole / name).read_bytes(), name
    info = read_json(killed / "run.json")
    assert info["status"] == "complete" and info["config"]["vec_env"] == "episodes"
    assert "replay" in {r["source"] for r in _rows(whole / "levels.csv")[8:]}


@pytest.mark.energyplus
def test_real_energyplus_windows_in_episode_workers(tmp_path):
    """Two 1-day windows per round on the real engine, each in its worker; resumed in the recorded mode."""
    out = tmp_path / "dr"
    base = [sys.executable, "-m", "training", "train", "--out", str(out), "--quiet"]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    res = subprocess.run([*base, "--algo", "dr", "--timesteps", str(4 * 24), "--seed", "1", "--episode-days", "1",
                          "--n-envs", "2", "--eval-every", "0", "--checkpoint-every", "2", "--vec-env", "episodes"],
                         env=env, cwd=tmp_path, capture_output=True, text=True, timeout=500)
    assert res.returncode == 0, res.stderr[-3000:]
    res = subprocess.run([*base, "--resume", "--timesteps", str(6 * 24)], env=env, cwd=tmp_path,
                         capture_output=True, text=True, timeout=500)
    assert res.returncode == 0, res.stderr[-3000:]
    info = read_json(out / "run.json")
    assert info["status"] == "complete" and info["episodes"] == 6
    assert info["config"]["vec_env"] == info["hyperparameters"]["vec_env"] == "episodes"
    rows = _rows(out / "levels.csv")
    assert [int(r["episode"]) for r in rows] == list(range(6))
    ok = [r for r in rows if r["status"] == "ok"]
    assert ok and all(int(r["episode_length"]) == 24 and np.isfinite(float(r["episode_return"])) for r in ok)
    # the two envs of a round played different episodes (seeds, levels) in their own processes
    assert rows[0]["seed"] != rows[1]["seed"] and rows[0]["phi_drybulb"] != rows[1]["phi_drybulb"]
