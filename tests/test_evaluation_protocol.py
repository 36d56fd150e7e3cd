"""The paper's evaluation protocol in the harness: stochastic actions, stopped runs evaluated
from their latest checkpoint, both 15 min conventions — with real EnergyPlus on 1-day episodes
and a committed run of runs/zoo (read only; the stopped run is a copy without its model)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from evaluation.agents import SampledActions, noise_seed, resolve_agent

REPO = Path(__file__).resolve().parents[1]
RUN = REPO / "runs" / "zoo" / "vanilla-s0"


def cli(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-m", "evaluation", *args], env=env, capture_output=True,
                          text=True, cwd=REPO, timeout=900)


def _need_run() -> None:
    if not (RUN / "checkpoints" / "latest" / "policy.pt").is_file():
        pytest.fail(f"{RUN} has no committed checkpoint; the protocol tests use it")


@pytest.fixture
def stopped_run(tmp_path: Path) -> Path:
    """A copy of the committed run as a run that stopped before its step budget: its
    checkpoint, no ``model.zip``, ``run.json`` status "stopped" (the state of every zoo
    run between two stretches)."""
    _need_run()
    import shutil

    dst = tmp_path / "runs" / RUN.name
    shutil.copytree(RUN, dst, ignore=shutil.ignore_patterns("model.zip", "previous", "tmp", ".weatherfit.lock"))
    meta = json.loads((dst / "run.json").read_text())
    meta["status"] = "stopped"
    (dst / "run.json").write_text(json.dumps(meta, indent=2))
    return dst


class _Gaussian:
    """A stand-in trained agent with a fixed Gaussian (the edge of a unit test)."""

    name = "fake"

    def __init__(self, mean, std):
        self.mean, self.std = np.asarray(mean, float), np.asarray(std, float)
        self.resets = 0

    def action_distribution(self, obs):
        return self.mean, self.std

    def reset(self):
        self.resets += 1


def test_sampled_actions_are_seeded_clipped_and_common_to_agents():
    a = SampledActions(_Gaussian([0.2, -0.5], [0.3, 0.1]), noise_seed(1, "phi0"))
    draws = np.array([a.act(None) for _ in range(4000)])
    assert draws.dtype == np.float32 and draws.shape == (4000, 2)
    np.testing.assert_allclose(draws.mean(axis=0), [0.2, -0.5], atol=0.02)
    np.testing.assert_allclose(draws.std(axis=0), [0.3, 0.1], atol=0.02)
    a.reset()
    again = np.array([a.act(None) for _ in range(10)])
    np.testing.assert_array_equal(again, draws[:10])  # an episode is reproducible on its own
    # another agent on the same episode sees the same standard-normal stream
    b = SampledActions(_Gaussian([0.0, 0.0], [1.0, 1.0]), noise_seed(1, "phi0"))
    z = (draws[:10] - [0.2, -0.5]) / [0.3, 0.1]
    np.testing.assert_allclose(np.array([b.act(None) for _ in range(10)]), np.clip(z, -1, 1),
                               atol=1e-5)
    # other eval seed or scenario: another stream
    assert noise_seed(1, "phi0") != noise_seed(2, "phi0") != noise_seed(1, "drought")
    wide = SampledActions(_Gaussian([0.9, -0.9], [5.0, 5.0]), [0, 0])
    w = np.array([wide.act(None) for _ in range(500)])
    assert w.min() == -1.0 and w.max() == 1.0  # clipped to the action box


def test_a_stopped_run_is_loaded_from_its_latest_checkpoint(stopped_run):
    from training.runs.trained_agent import load_agent, model_source

    run = stopped_run
    steps = json.loads((run / "checkpoints" / "latest" / "state.json").read_text())["num_timesteps"]
    assert model_source(run) == f"checkpoint checkpoints/latest at {steps} timesteps"
    agent = load_agent(run)
    assert agent.source == model_source(run)
    n = agent.normalizer
    for frac in (0.25, 0.5, 0.75):  # raw observations across the normaliser's ranges
        raw = n.low + frac * (n.high - n.low)
        mean, std = agent.action_distribution(raw)
        np.testing.assert_allclose(agent.act(raw), np.clip(mean, -1, 1), atol=1e-6)
        assert mean.shape == std.shape == (2,) and np.all(std > 0)
    with pytest.warns(UserWarning, match="training status is 'stopped', not 'complete'; evaluating checkpoint"):
        spec = resolve_agent(str(run))  # the evaluation says it is not a final model
    assert spec.model_source == model_source(run)


def test_a_complete_run_is_loaded_from_its_model_with_its_last_checkpoints_weights():
    import torch

    from training.runs.trained_agent import _read_policy_weights, load_agent, model_source

    run = REPO / "runs" / "zoo" / "vanilla-s1"
    meta = json.loads((run / "run.json").read_text())
    assert meta["status"] == "complete" and meta["num_timesteps"] >= 1_000_000, meta["status"]
    assert model_source(run) == "model.zip" and load_agent(run).source == "model.zip"
    final = _read_policy_weights(run / "model.zip")
    last = torch.load(run / "checkpoints" / "latest" / "policy.pt", weights_only=True)
    assert sorted(final) == sorted(last)
    for name, tensor in final.items():
        assert torch.equal(tensor, last[name]), name


@pytest.mark.energyplus
@pytest.mark.slow  # 4 CLI invocations: about 2.5 min on two loaded cores
def test_stochastic_and_deterministic_actions_on_real_episodes(tmp_path, stopped_run):
    """1-day episodes (a Wednesday: occupied) of a stopped run's checkpoint and the RBC under
    both action modes and both 15 min conventions."""
    common = ["--agents", str(stopped_run), "rbc", "--scenarios", "phi0", "--fidelity", "1h", "15min",
              "--seeds", "0", "--episode-days", "1", "--start-day", "10", "--workers", "2", "--quiet"]
    out, twin = tmp_path / "r", tmp_path / "twin"
    for extra in (["--actions", "deterministic"], ["--actions", "stochastic"],
                  ["--actions", "stochastic", "--reward-aggregation", "last"]):
        res = cli("run", *common, *extra, "--out", str(out))
        assert res.returncode == 0, res.stderr
    res = cli("run", "--agents", str(stopped_run), "--scenarios", "phi0", "--fidelity", "15min", "--seeds", "0",
              "--episode-days", "1", "--start-day", "10", "--workers", "1", "--quiet",
              "--actions", "stochastic", "--out", str(twin))
    assert res.returncode == 0, res.stderr
    from evaluation.analysis import load_results

    df = load_results(out).set_index(["agent", "fidelity", "actions", "reward_aggregation"])
    assert len(df) == 12 and (df["status"] == "ok").all() and (df["steps"] == 24).all()
    v, r = df.loc["vanilla-s0"], df.loc["rbc"]
    # The RBC acts the same in both modes; the sampled policy does not act like its mean.
    assert r.loc[("1h", "stochastic", "mean"), "reward_mean"] == r.loc[("1h", "deterministic", "mean"),
                                                                         "reward_mean"]
    assert v.loc[("1h", "stochastic", "mean"), "reward_mean"] != v.loc[("1h", "deterministic", "mean"),
                                                                         "reward_mean"]
    # At 15 min the two conventions differ, at 1 h they are the same episode.
    assert v.loc[("15min", "stochastic", "last"), "reward_mean"] != v.loc[("15min", "stochastic", "mean"),
                                                                           "reward_mean"]
    assert v.loc[("1h", "stochastic", "last"), "reward_mean"] == v.loc[("1h", "stochastic", "mean"),
                                                                        "reward_mean"]
    # Seeded sampling: another folder reproduces the stochastic episodes exactly.
    t = load_results(twin).set_index(["agent", "fidelity", "actions", "reward_aggregation"])
    for key in t.index:
        assert t.loc[key, "reward_mean"] == df.loc[key, "reward_mean"], key
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["agents"]["vanilla-s0"]["model_source"].startswith("checkpoint checkpoints/latest at")
    assert [i["settings"]["actions"] for i in manifest["invocations"]] == [
        "deterministic", "stochastic", "stochastic"]


def test_bad_actions_value_is_one_line_exit_2(tmp_path):
    res = cli("run", "--agents", "rbc", "--actions", "greedy", "--out", str(tmp_path / "x"))
    assert res.returncode == 2
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "--actions" in lines[0] and "greedy" in lines[0]
