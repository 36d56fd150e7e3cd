"""Short versions, in the default run, of what the slow tests cover in full: an extreme level at
the 15-minute fidelity, a training round on two environments in subprocesses, and real results
turned into a report. (The full-year, all-extremes and 2-day versions stay ``slow``.)"""
from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytestmark = [pytest.mark.energyplus, pytest.mark.timeout(300)]

REPO = Path(__file__).resolve().parents[1]
#: The hot-drought corner of the level box (drybulb and solar at their upper bounds, humidity
#: and wind at their lower ones), the hardest level the slow full-year test runs.
HOT_DRY = [1.0, 0.0, 0.5, 1.0, 0.0]


def test_an_extreme_level_at_15_minutes_under_random_setpoints(tmp_path):
    from training.env.controllers import make_controller
    from training.env.building_env import BuildingEnv

    env = BuildingEnv(timesteps_per_hour=4, episode_days=1, start_day=190, run_root=tmp_path)
    ctl = make_controller("random", seed=1)
    try:
        obs, info = env.reset(seed=0, options={"level": HOT_DRY})
        assert info["start_day"] == 190 and np.allclose(info["level"], HOT_DRY)
        ctl.reset()
        rewards, steps, substeps = [], 0, 0
        while True:
            obs, reward, terminated, truncated, step_info = env.step(ctl.act(obs))
            steps += 1
            substeps += len(env.substeps["reward"])
            rewards.append(reward)
            assert np.isfinite(obs).all() and np.isfinite(env.substeps["reward"]).all()
            if terminated or truncated:
                break
    finally:
        env.close()
    assert steps == 24 and substeps == 96  # hourly actions, four simulated steps an hour
    assert np.isfinite(rewards).all() and max(rewards) <= 0
    assert not any(tmp_path.iterdir())  # the finished run's folder is cleaned up


def test_one_training_round_on_two_environments(tmp_path):
    from training.runs.trained_agent import load_agent
    from training.runs.train_run import TrainConfig, train

    cfg = TrainConfig(algo="activeplr", timesteps=2 * 24, seed=0, episode_days=1, n_envs=2,
                      eval_every=0, checkpoint_every=0)
    out = train(cfg, tmp_path / "k2", quiet=True)
    with open(out / "levels.csv", newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["status"] == "ok"]
    assert len(rows) == 2 and {r["env_index"] for r in rows} == {"0", "1"}
    assert {r["round"] for r in rows} == {"0"} and len({r["seed"] for r in rows}) == 2
    assert all(int(r["episode_length"]) == 24 for r in rows)
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "complete" and info["num_timesteps"] == 48
    agent = load_agent(out)
    assert np.isfinite(agent.act(np.asarray(agent.normalizer.low, np.float32))).all()


def test_real_results_to_report(tmp_path):
    from reports import claims
    from reports.build import build_report

    results = tmp_path / "results" / "tiny"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    run = subprocess.run(
        [sys.executable, "-m", "evaluation", "run", "--agents", "rbc", "random", "--scenarios",
         "phi0", "cold_snap", "--fidelity", "1h", "15min", "--seeds", "0", "--episode-days", "1",
         "--start-day", "10", "--workers", "2", "--quiet", "--out", str(results)],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=240)
    assert run.returncode == 0, run.stderr[-3000:]
    rep = build_report(results, tmp_path / "report", quiet=True)
    episodes = pd.read_parquet(results / "episodes.parquet")
    assert len(episodes) == 8 and (episodes["status"] == "ok").all()
    out = rep.out_dir
    assert (out / "index.html").is_file() and (out / "report.md").is_file()
    for fig in ("per_scenario_rewards", "sim2real_drop", "energy_comfort", "violation_days"):
        assert (out / "figures" / f"{fig}.png").is_file(), fig
    # the report's numbers are the episodes' numbers
    per = pd.read_csv(out / "tables" / "per_scenario_rewards.csv")
    for (algo, scenario, fidelity), g in episodes.groupby(["algo", "scenario", "fidelity"]):
        row = per[(per["algo"] == algo) & (per["scenario"] == scenario) & (per["fidelity"] == fidelity)]
        assert len(row) == 1 and row["mean"].iloc[0] == pytest.approx(g["reward_mean"].mean())
    t = rep.claims.set_index("key")
    assert t.loc["plr_vs_rbc_phi0", "verdict"] == claims.NOT_MEASURABLE  # no ActivePLR ran
    assert "No episodes of ActivePLR" in t.loc["plr_vs_rbc_phi0", "explanation"]
