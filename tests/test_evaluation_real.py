"""Real evaluations: EnergyPlus episodes through the CLI, the local pool and Ray.

Short (1-2 day) episodes keep this file around a minute on two loaded cores.
"""
from __future__ import annotations

import dataclasses
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from evaluation.agents import resolve_agents
from evaluation.analysis import load_results, relative_improvement, sim2real_drop
from evaluation.executors import LocalExecutor, RayExecutor
from evaluation.episode import EpisodeSettings
from evaluation.runner import run_evaluation
from prerequisites import require
from process_watch import DescendantWatch
from weatherfit.epw import read_epw, write_epw
from weatherfit.scenarios import load_scenarios

pytestmark = pytest.mark.energyplus

REPO = Path(__file__).resolve().parents[1]
METRICS = ["steps", "reward_mean", "reward_sum", "energy_kwh", "mean_power_w", "power_penalty_mean",
           "comfort_penalty_mean", "comfort_violation_pct", "comfort_violation_days", "ppd_mean_occupied",
           "first_month", "first_day", "status"]


def cli(*args: str, **kw) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-m", "evaluation", *args], env=env, capture_output=True, text=True,
                          cwd=REPO, **kw)


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    """2 agents x 2 scenarios x 2 fidelities, 2-day episodes, through the CLI on 2 local workers.

    Days 10-11 of the base weather's calendar are a Tuesday and Wednesday: the office is occupied.
    """
    out = tmp_path_factory.mktemp("real") / "local"
    res = cli("run", "--agents", "rbc", "random", "--scenarios", "phi0", "cold_snap", "--fidelity", "1h", "15min",
              "--seeds", "3", "--episode-days", "2", "--start-day", "10", "--workers", "2", "--traces",
              "--out", str(out), timeout=600)
    assert res.returncode == 0, res.stderr
    return out, res


def test_real_local_evaluation(local_run):
    out, res = local_run
    df = load_results(out)
    assert len(df) == 8 and (df["status"] == "ok").all() and df["key"].is_unique
    assert set(df["fidelity"]) == {"1h", "15min"} and set(df["scenario"]) == {"phi0", "cold_snap"}
    assert (df["steps"] == 48).all() and df["episode_days"].eq(2).all() and df["start_day"].eq(10).all()
    assert (df["algo"] == df["agent"]).all() and df["train_seed"].isna().all()
    assert (df["first_month"] == 1).all() and (df["first_day"] == 10).all()
    # Internal consistency of the metrics.
    np.testing.assert_allclose(df["reward_mean"], df["power_penalty_mean"] + df["comfort_penalty_mean"], rtol=1e-9)
    np.testing.assert_allclose(df["energy_kwh"], df["mean_power_w"] * 48 / 1000, rtol=1e-9)
    assert df["reward_mean"].lt(0).all() and df["energy_kwh"].gt(0).all()
    assert df["comfort_violation_pct"].between(0, 100).all() and df["comfort_violation_days"].between(0, 3).all()
    # cold_snap (mu drybulb -20 degC) must cost more HVAC energy than phi0 for the same agent and fidelity
    e = df.pivot_table(index=["agent", "fidelity"], columns="scenario", values="energy_kwh")
    assert (e["cold_snap"] > e["phi0"]).all(), e
    # Traces match their rows.
    traces = sorted((out / "traces").glob("*.parquet"))
    assert len(traces) == 8
    t = pd.concat([pd.read_parquet(p) for p in traces])
    per_key = t.groupby("key")["reward"].mean()
    np.testing.assert_allclose(per_key.loc[df["key"]].to_numpy(), df["reward_mean"].to_numpy(), rtol=1e-9)
    # Common random numbers: both agents saw exactly the same outdoor weather in each episode pair,
    # and the two scenarios' weather differs.
    wide = t.pivot_table(index=["scenario", "fidelity", "step"], columns="agent", values="outdoor_temp")
    np.testing.assert_array_equal(wide["rbc"].to_numpy(), wide["random"].to_numpy())
    by_scen = wide["rbc"].unstack("scenario")
    # (the OU noise starts at 0 and reverts to mu = -20 degC with tau ~ 22 h)
    assert (by_scen["cold_snap"] - by_scen["phi0"]).mean() < -5
    # Summary table and manifest.
    assert "reward_mean" in res.stdout and "8 episodes planned" in res.stdout
    m = json.loads((out / "manifest.json").read_text())
    assert m["settings"]["fidelities"] == ["1h", "15min"] and m["invocations"][0]["executor"] == "local"
    # The analysis API works on real results.
    assert len(relative_improvement(df, "random", "rbc")) == 4
    assert set(sim2real_drop(df)["agent"]) == {"rbc", "random"}


def test_real_ray_gives_the_same_metrics(local_run, tmp_path):
    try:
        import ray
    except ImportError:
        require("needs ray (the dev extra: pip install -e '.[dev]')")
    out, _ = local_run
    local = load_results(out)
    agents = resolve_agents(["rbc", "random"])
    sc = {s.name: s for s in load_scenarios(("phi0", "extreme"))}
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        s = run_evaluation(tmp_path / "ray", agents, [sc["phi0"], sc["cold_snap"]], ["1h", "15min"], [3],
                           settings=EpisodeSettings(episode_days=2, start_day=10), executor=RayExecutor(), quiet=True)
    finally:
        ray.shutdown()
    remote = s.results
    assert s.ran == 8 and not s.any_failed
    a = local.sort_values("key").set_index("key")[METRICS]
    b = remote.sort_values("key").set_index("key")[METRICS]
    pd.testing.assert_frame_equal(a, b, check_exact=True)


def test_failing_episode_is_recorded_and_others_go_on(tmp_path):
    phi0 = load_scenarios(("phi0",))[0]
    df, meta = read_epw(phi0.weather)
    df["atmospheric_pressure"] = 1000.0  # EnergyPlus rejects pressures below 31 kPa
    bad = write_epw(df, meta, tmp_path / "broken.epw")
    broken = dataclasses.replace(phi0, name="broken_weather", weather=bad)
    agents = resolve_agents(["rbc"])
    s = run_evaluation(tmp_path / "res", agents, [broken, phi0], ["1h"], [0],
                       settings=EpisodeSettings(episode_days=1, start_day=100), executor=LocalExecutor(workers=2),
                       quiet=True)
    r = s.results.set_index("scenario")
    assert s.any_failed and (s.ok, s.failed) == (1, 1)
    assert r.loc["phi0", "status"] == "ok" and r.loc["phi0", "steps"] == 24
    assert r.loc["broken_weather", "status"] == "failed"
    assert "EnergyPlusError" in r.loc["broken_weather", "error"]
    assert "Atmospheric Pressure" in r.loc["broken_weather", "err_excerpt"]
    (err,) = (tmp_path / "res" / "errors").glob("*.txt")
    text = err.read_text()
    assert "Traceback" in text and "Atmospheric Pressure" in text
    # The env keeps a failed run's folder for debugging; this test removes its own.
    for folder in re.findall(r"run folder: (\S+)", text):
        shutil.rmtree(folder, ignore_errors=True)


def test_real_kill_and_resume(tmp_path):
    """SIGKILL the CLI part way; no worker outlives it; the rerun completes every episode exactly
    once (exit 0) with the same values as an uninterrupted run.

    A fixed January start: (as of the env branch's first version) EnergyPlus diverges in some
    July warm-ups of the hot scenarios, which is the env's business, not this test's.
    """
    out = tmp_path / "res"
    args = ["run", "--agents", "rbc", "random", "--scenarios", "phi0", "wet_windy", "--fidelity", "1h",
            "--seeds", "0", "1", "--episode-days", "1", "--start-day", "10", "--workers", "2", "--quiet", "--out"]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, "-m", "evaluation", *args, str(out)], env=env, cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    episodes = out / "episodes"
    # every worker (and anything they start) from the first moment on, also those started late
    with DescendantWatch(proc.pid) as watch:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and proc.poll() is None:
            if episodes.is_dir() and len(list(episodes.glob("*.parquet"))) >= 2:
                break
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    done_before = len(list(episodes.glob("*.parquet")))
    assert 2 <= done_before < 8, f"not killed part way ({done_before} of 8 done)"
    assert len(watch.seen) >= 2, "the workers were never seen"
    deadline = time.monotonic() + 20
    while watch.survivors() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not watch.survivors(), f"processes outlived the killed driver: {watch.survivors()}"
    # The episodes killed mid-run left their EnergyPlus run folders (named after the worker pid).
    for pid in watch.seen:
        for folder in (Path(tempfile.gettempdir()) / "weatherfit-runs").glob(f"episode-{pid}-*"):
            shutil.rmtree(folder, ignore_errors=True)

    res = subprocess.run([sys.executable, "-m", "evaluation", *args, str(out)], env=env, cwd=REPO,
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    df = load_results(out)
    assert len(df) == 8 and df["key"].is_unique and (df["status"] == "ok").all()
    assert len(list(episodes.glob("*.parquet"))) == 8 and not list(out.rglob("*.part"))
    inv = json.loads((out / "manifest.json").read_text())["invocations"]
    assert len(inv) == 2 and inv[1]["ran"] == 8 - done_before
    # the values, not only the count: episode for episode what an uninterrupted run gives
    ref = subprocess.run([sys.executable, "-m", "evaluation", *args, str(tmp_path / "whole")], env=env,
                         cwd=REPO, capture_output=True, text=True, timeout=600)
    assert ref.returncode == 0, ref.stderr
    whole = load_results(tmp_path / "whole")
    a = df.sort_values("key").set_index("key")[METRICS]
    b = whole.sort_values("key").set_index("key")[METRICS]
    pd.testing.assert_frame_equal(a, b, check_exact=True)


def test_trained_run_folder_is_evaluated(tmp_path):
    """A (tiny) trained run from `python -m training train` goes through load_agent."""
    run = tmp_path / "runs" / "vanilla-s0"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    res = subprocess.run([sys.executable, "-m", "training", "train", "--algo", "vanilla", "--timesteps", "24",
                          "--seed", "0", "--episode-days", "1", "--eval-every", "0", "--out", str(run), "--quiet"],
                         env=env, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    agents = resolve_agents([str(run), "rbc"])
    assert (agents[0].name, agents[0].algo, agents[0].train_seed) == ("vanilla-s0", "vanilla", 0)
    phi0 = load_scenarios(("phi0",))[0]
    kw = dict(settings=EpisodeSettings(episode_days=1, start_day=10), quiet=True)
    s = run_evaluation(tmp_path / "res", agents, [phi0], ["1h"], [0], executor=LocalExecutor(workers=1), **kw)
    assert not s.any_failed and s.ok == 2
    df = s.results
    trained = df[df.agent == "vanilla-s0"]
    assert (trained.algo == "vanilla").all() and (trained.train_seed == 0).all() and (trained.steps == 24).all()
    imp = relative_improvement(df, "vanilla", "rbc")
    assert len(imp) == 1 and imp["relative_improvement_pct"].notna().all()
    m = json.loads((tmp_path / "res" / "manifest.json").read_text())
    assert len(m["agents"]["vanilla-s0"]["run_json_sha256"]) == 64


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_full_year_episode(tmp_path):
    """The default episode: a full year, 8760 hourly steps from 1 January."""
    phi0 = load_scenarios(("phi0",))[0]
    s = run_evaluation(tmp_path / "res", resolve_agents(["rbc"]), [phi0], ["1h"], [0],
                       executor=LocalExecutor(workers=1), quiet=True)
    r = s.results.iloc[0]
    for folder in re.findall(r"run folder: (\S+)", str(r["error"])):  # the env keeps failed runs
        shutil.rmtree(folder, ignore_errors=True)
    assert r["status"] == "ok", r["error"]
    assert r["steps"] == 8760 and (r["first_month"], r["first_day"]) == (1, 1)
    assert pd.isna(r["episode_days"]) and pd.isna(r["start_day"])
    assert 0 <= r["comfort_violation_days"] <= 365 and r["energy_kwh"] > 0
