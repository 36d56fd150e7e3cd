"""Every episode has a wall-clock limit: a task that never advances is recorded as failed
with reason ``timeout`` and its worker process is killed and replaced (local pool and
Ray); the other episodes still run."""
from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path

import pytest

from process_helpers import alive as _alive

from _evaluation_fakes import fake_episode
from evaluation.agents import AgentSpec
from evaluation.executors import LocalExecutor
from evaluation.episode import EpisodeSettings
from evaluation.runner import run_evaluation
from weatherfit.scenarios import load_scenarios

TESTS = Path(__file__).resolve().parent
RBC, RANDOM = AgentSpec("rbc", "rbc", None), AgentSpec("random", "random", None)


@pytest.fixture(scope="module")
def scen():
    s = {x.name: x for x in load_scenarios(("phi0",))}
    s["hang"] = dataclasses.replace(s["phi0"], name="hang")
    s["stuck"] = dataclasses.replace(s["phi0"], name="stuck")
    return s


def test_a_hung_episode_times_out_and_its_worker_is_replaced(tmp_path, scen, monkeypatch):
    pids = tmp_path / "pids"
    pids.mkdir()
    monkeypatch.setenv("EVAL_FAKE_PIDS", str(pids))  # spawned workers inherit it
    t0 = time.monotonic()
    s = run_evaluation(tmp_path / "res", [RBC, RANDOM], [scen["hang"], scen["phi0"]], ["1h"], [0, 1],
                       settings=EpisodeSettings(episode_days=1), executor=LocalExecutor(workers=2), quiet=True,
                       episode_fn=fake_episode, episode_timeout=2.0)
    wall = time.monotonic() - t0
    df = s.results.set_index("scenario")
    hung = df.loc["hang"]
    assert len(hung) == 4 and (hung["status"] == "failed").all()
    assert hung["error"].str.startswith("timeout: the episode ran").all()
    assert hung["error"].str.contains("limit of 2 s").all()
    assert (df.loc["phi0", "status"] == "ok").all() and len(df.loc["phi0"]) == 4
    hung_pids = [int(p.name.split("-")[1]) for p in pids.glob("hang-*")]
    # Each hung episode ran in a fresh worker after the one before was killed (more than four
    # when a hung episode beside an expiring one was killed early and started again).
    assert len(hung_pids) >= 4 and len(set(hung_pids)) == len(hung_pids)
    assert not any(_alive(p) for p in hung_pids), "a hung worker outlived its time limit"
    assert wall < 120, f"the limit did not bound the run ({wall:.0f} s)"


def test_a_worker_whose_engine_would_not_stop_is_replaced(tmp_path, scen, monkeypatch):
    pids = tmp_path / "pids"
    pids.mkdir()
    monkeypatch.setenv("EVAL_FAKE_PIDS", str(pids))
    s = run_evaluation(tmp_path / "res", [RBC], [scen["stuck"], scen["phi0"]], ["1h"], [0, 1, 2],
                       settings=EpisodeSettings(episode_days=1), executor=LocalExecutor(workers=1), quiet=True,
                       episode_fn=fake_episode)
    df = s.results.set_index("scenario")
    assert (df.loc["stuck", "status"] == "failed").all()
    ok = df.loc["phi0"]
    assert len(ok) == 3 and (ok["status"] == "ok").all(), ok["error"].tolist()
    stuck = {int(p.name.split("-")[1]) for p in pids.glob("stuck-*")}
    ran = {int(p.name) for p in pids.iterdir() if p.name.isdigit()}
    # Each stuck worker ran nothing after its stuck episode: the later ones ran elsewhere.
    assert len(stuck) == 3 and len(ran) >= 4


def test_default_limit_is_generous_and_scales_with_the_episode():
    from evaluation.episode import EpisodeTask, default_timeout

    sc = load_scenarios(("phi0",))[0]
    year_1h = default_timeout(EpisodeTask(agent=RBC, scenario=sc, fidelity="1h", eval_seed=0))
    year_15 = default_timeout(EpisodeTask(agent=RBC, scenario=sc, fidelity="15min", eval_seed=0))
    week = default_timeout(EpisodeTask(agent=RBC, scenario=sc, fidelity="1h", eval_seed=0, episode_days=7))
    # The zoo measured at most 0.43 s per simulated day; the limit allows far more.
    assert year_1h > 10 * 365 * 0.05 and year_15 > year_1h > week > 10 * 7 * 0.43


def test_ray_cancels_a_hung_episode(tmp_path, scen, monkeypatch):
    ray = pytest.importorskip("ray")
    from evaluation.executors import RayExecutor

    pids = tmp_path / "pids"
    pids.mkdir()
    monkeypatch.setenv("EVAL_FAKE_PIDS", str(pids))
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": {"EVAL_FAKE_PIDS": str(pids),
                                       "PYTHONPATH": os.pathsep.join([str(TESTS.parent), str(TESTS)])}})
    try:
        s = run_evaluation(tmp_path / "res", [RBC], [scen["hang"], scen["phi0"]], ["1h"], [0],
                           settings=EpisodeSettings(episode_days=1), executor=RayExecutor(startup_grace_s=15.0),
                           quiet=True, episode_fn=fake_episode, episode_timeout=3.0)
    finally:
        ray.shutdown()
    df = s.results.set_index("scenario")
    assert df.loc["hang", "status"] == "failed" and df.loc["hang", "error"].startswith("timeout: ")
    assert df.loc["phi0", "status"] == "ok"
    hung = [int(p.name.split("-")[1]) for p in pids.glob("hang-*")]
    assert len(hung) == 1
    deadline = time.monotonic() + 30
    while _alive(hung[0]) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not _alive(hung[0]), "ray.cancel(force=True) did not kill the hung worker"


_STUCK_ENGINE = r"""
import os, sys, threading, time
import training.env.simulation as sim_mod
from training.env.building_env import BuildingEnv

sim_mod.HANDOFF_TIMEOUT_S = 3.0
sim_mod.CLOSE_TIMEOUT_S = 2.0
never = threading.Event()
read = sim_mod.Simulation._read

def stuck_read(self, state, k, **kwargs):
    if self.steps_done >= 3:
        never.wait()  # the EnergyPlus callback never advances
    return read(self, state, k, **kwargs)

sim_mod.Simulation._read = stuck_read
env = BuildingEnv(episode_days=2, start_day=10)
env.reset(seed=0)
t0 = time.monotonic()
try:
    for _ in range(10):
        env.step(env.action_space.sample())
except sim_mod.EnergyPlusError as exc:
    # The hand-off wait gives up (3 s) and the failed episode is closed (2 s more at most).
    print("STEP %.1f %s" % (time.monotonic() - t0, str(exc).splitlines()[0]), flush=True)
try:
    env.close()
    print("CLOSED", flush=True)
except sim_mod.EnergyPlusError as exc:
    print("CLOSE", str(exc).splitlines()[0], flush=True)
try:
    BuildingEnv(episode_days=1).reset(seed=1)
    print("SECOND STARTED", flush=True)
except RuntimeError as exc:
    print("SECOND REFUSED", str(exc)[:60], flush=True)
os._exit(0)  # the stuck engine thread would keep a normal exit waiting
"""


@pytest.mark.energyplus
def test_simulation_close_does_not_wait_forever_for_a_stuck_engine(tmp_path):
    import subprocess
    import sys

    env = {**os.environ, "PYTHONPATH": str(TESTS.parent)}
    res = subprocess.run([sys.executable, "-c", _STUCK_ENGINE], capture_output=True, text=True, timeout=300,
                         env=env, cwd=tmp_path)
    out = res.stdout
    step = [line for line in out.splitlines() if line.startswith("STEP ")]
    assert step and "EnergyPlus did not stop within 2 s of being asked to" in step[0], res.stderr[-2000:]
    assert float(step[0].split()[1]) < 30  # 3 s hand-off limit + 2 s close limit, not forever
    assert "CLOSED" in out  # closing again after the failure returns at once
    # The process knows its engine is still busy: it refuses a second simulation.
    assert "SECOND REFUSED an earlier EnergyPlus run in this process did not stop" in out, out
