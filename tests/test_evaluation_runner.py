"""Runner, store, executors and CLI with a fake episode function injected at the edge.

The real-EnergyPlus counterparts are in test_evaluation_real.py; these pin down the
bookkeeping (resume, failures, retries, crashes, manifest, traces, kill-and-resume)
quickly and deterministically.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from _evaluation_fakes import fake_episode, worker_cpus
from evaluation.agents import AgentSpec, resolve_agent, resolve_agents
from evaluation.analysis import load_results
from evaluation.executors import LocalExecutor
from evaluation.manifest import ManifestMismatch
from evaluation.episode import EpisodeSettings
from evaluation.runner import plan_tasks, run_evaluation
from training.env.building import SINERGYM_213_MODEL
from weatherfit.plumbing.locks import FolderBusy
from weatherfit.scenarios import load_scenarios

REPO = Path(__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent
#: One-day episodes (the fake episode's 24 hourly steps), with and without traces.
DAY = EpisodeSettings(episode_days=1)
DAY_TRACES = EpisodeSettings(episode_days=1, traces=True)
RBC, RANDOM = AgentSpec("rbc", "rbc", None), AgentSpec("random", "random", None)


@pytest.fixture(scope="module")
def scen():
    s = {x.name: x for x in load_scenarios(("phi0", "extreme"))}
    s["broken"] = dataclasses.replace(s["phi0"], name="broken")
    s["crash"] = dataclasses.replace(s["phi0"], name="crash")
    return s


@pytest.fixture(scope="module")
def pool():
    return LocalExecutor(workers=2)


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs two usable CPUs")
def test_local_workers_each_get_a_cpu_of_their_own_and_replacements_take_over_the_free_one():
    cpus = sorted(os.sched_getaffinity(0))[:2]
    outcomes = list(LocalExecutor(workers=2, tasks_per_worker=2).map_unordered(worker_cpus, list(range(8))))
    assert all(o.exception is None for o in outcomes)
    by_pid: dict[int, set[int]] = {}
    for o in outcomes:
        pid, on = o.result
        assert len(on) == 1  # pinned to one CPU
        by_pid.setdefault(pid, set()).update(on)
    assert len(by_pid) >= 4  # workers were replaced after 2 tasks each...
    assert all(len(c) == 1 for c in by_pid.values())
    assert {c for cs in by_pid.values() for c in cs} == set(cpus)  # ...and both CPUs stayed in use
    unpinned = list(LocalExecutor(workers=2, pin_workers=False).map_unordered(worker_cpus, [0, 1]))
    assert all(len(o.result[1]) == len(os.sched_getaffinity(0)) for o in unpinned)


def test_plan_order_and_keys(scen):
    tasks = plan_tasks([RBC, RANDOM], [scen["phi0"], scen["drought"]], ["1h", "15min"], [0, 1],
                       EpisodeSettings(episode_days=2))
    assert len(tasks) == 16 and len({t.key for t in tasks}) == 16
    assert [t.fidelity for t in tasks[:8]] == ["15min"] * 8  # slow ones first
    assert [t.agent.name for t in tasks[:2]] == ["rbc", "random"]  # paired episodes adjacent
    with pytest.raises(ValueError, match="unknown fidelity"):
        plan_tasks([RBC], [scen["phi0"]], ["30min"], [0])
    with pytest.raises(ValueError, match="unique"):
        plan_tasks([RBC], [scen["phi0"], scen["phi0"]], ["1h"], [0])
    with pytest.raises(ValueError, match="episode_days"):
        plan_tasks([RBC], [scen["phi0"]], ["1h"], [0], EpisodeSettings(episode_days=400))


def test_run_resume_failures_retry_and_manifest(tmp_path, scen, pool):
    out = tmp_path / "res"
    args = dict(agents=[RBC, RANDOM], scenarios=[scen["phi0"], scen["broken"], scen["drought"]],
                fidelities=["1h", "15min"], seeds=[0, 1], settings=DAY, executor=pool, quiet=True,
                episode_fn=fake_episode)
    s1 = run_evaluation(out, **args)
    assert (s1.planned, s1.skipped, s1.ran, s1.failed) == (24, 0, 24, 8)
    assert s1.any_failed
    df = s1.results
    failed = df[df.status == "failed"]
    assert set(failed.scenario) == {"broken"} and len(df[df.status == "ok"]) == 16
    assert failed["error"].str.contains("FakeEnergyPlusError: EnergyPlus failed").all()
    assert failed["err_excerpt"].str.contains("Severe").all()
    errs = list((out / "errors").glob("*.txt"))
    assert len(errs) == 8 and "Severe" in errs[0].read_text() and "Traceback" in errs[0].read_text()
    ok = df[df.status == "ok"]
    assert (ok.steps == 24).all() and ok.reward_mean.notna().all()
    # reward = energy term + comfort term, per episode
    np.testing.assert_allclose(ok.reward_mean, ok.power_penalty_mean + ok.comfort_penalty_mean)

    # Rerun: everything recorded is skipped (failures too, unless asked).
    s2 = run_evaluation(out, **args)
    assert (s2.skipped, s2.ran) == (24, 0) and s2.any_failed
    # --retry-failed reruns exactly the failed ones.
    s3 = run_evaluation(out, **args, retry_failed=True)
    assert (s3.skipped, s3.ran, s3.failed) == (16, 8, 8)
    # ... and once they pass, the failure records are replaced.
    fixed = dict(args, scenarios=[scen["phi0"], dataclasses.replace(scen["drought"], name="broken"), scen["drought"]])
    with pytest.raises(ManifestMismatch, match="scenario 'broken' changed"):
        run_evaluation(out, **fixed, retry_failed=True)

    files = list((out / "episodes").glob("*.parquet"))
    assert len(files) == 24
    m = json.loads((out / "manifest.json").read_text())
    assert set(m["agents"]) == {"rbc", "random"} and m["agents"]["rbc"]["run_json_sha256"] is None
    assert set(m["scenarios"]) == {"phi0", "broken", "drought"}
    assert len(m["scenarios"]["phi0"]["weather_sha256"]) == 64
    assert "data/scenarios/extreme.json" in m["scenario_files"]
    assert len(m["code_version"]["commit"] or "") == 40
    assert len(m["invocations"]) == 3 and m["invocations"][2]["ran"] == 8
    assert all(i["code_version"] == m["code_version"] for i in m["invocations"])
    assert m["settings"]["episode_days"] == 1 and m["settings"]["retry_failed"] is True
    assert m["end_time"] >= m["start_time"] and m["wall_time_s"] > 0
    # Compacted file is current and complete.
    assert len(load_results(out)) == 24


def test_retry_succeeds_and_replaces_failure(tmp_path, scen, pool, monkeypatch):
    out, marker = tmp_path / "res", tmp_path / "still-broken"
    marker.touch()
    monkeypatch.setenv("EVAL_FAKE_FLAKY", str(marker))
    kw = dict(fidelities=["1h"], seeds=[0], settings=DAY, executor=pool, quiet=True, episode_fn=fake_episode)
    flaky = dataclasses.replace(scen["phi0"], name="flaky")
    s1 = run_evaluation(out, [RBC], [flaky, scen["phi0"]], **kw)
    assert (s1.ok, s1.failed) == (1, 1) and len(list((out / "errors").glob("*.txt"))) == 1
    marker.unlink()  # the cause is fixed
    s2 = run_evaluation(out, [RBC], [flaky, scen["phi0"]], **kw, retry_failed=True)
    assert (s2.ran, s2.ok) == (1, 1) and not s2.any_failed
    assert not list((out / "errors").glob("*")) and not list((out / "episodes").glob("*.failed.parquet"))
    assert (load_results(out)["status"] == "ok").sum() == 2


def test_concurrent_runs_into_one_folder_are_refused(tmp_path, scen, pool):
    import fcntl

    out = tmp_path / "res"
    out.mkdir()
    with open(out / ".lock", "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)  # as a running evaluation would
        with pytest.raises(FolderBusy, match=r"^another evaluation is writing to .*res \(it holds \.lock\); "
                                             "wait for it or use another --out$"):
            run_evaluation(out, [RBC], [scen["phi0"]], ["1h"], [0], settings=DAY, executor=pool, quiet=True,
                           episode_fn=fake_episode)
    assert not (out / "episodes").exists()


def test_common_random_numbers_and_determinism(tmp_path, scen, pool):
    kw = dict(fidelities=["1h"], seeds=[0, 1], settings=DAY, executor=pool, quiet=True, episode_fn=fake_episode)
    a = run_evaluation(tmp_path / "a", [RBC, RANDOM], [scen["phi0"], scen["cold_snap"]], **kw).results
    b = run_evaluation(tmp_path / "b", [RBC, RANDOM], [scen["phi0"], scen["cold_snap"]],
                       **{**kw, "executor": LocalExecutor(workers=1)}).results
    cols = ["key", "reward_mean", "energy_kwh", "comfort_violation_pct", "comfort_violation_days"]
    pd.testing.assert_frame_equal(a.sort_values("key")[cols].reset_index(drop=True),
                                  b.sort_values("key")[cols].reset_index(drop=True))
    # same (scenario, seed) -> same weather noise -> same power for both agents in the fake
    e = a.pivot_table(index=["scenario", "eval_seed"], columns="agent", values="energy_kwh")
    np.testing.assert_allclose(e["rbc"], e["random"])


def test_worker_crash_is_isolated(tmp_path, scen, pool):
    s = run_evaluation(tmp_path / "res", [RBC, RANDOM], [scen["crash"], scen["phi0"]], ["1h"], [0, 1],
                       settings=DAY, executor=pool, quiet=True, episode_fn=fake_episode)
    df = s.results.set_index(["scenario"])
    assert (df.loc["crash", "status"] == "failed").all()
    assert df.loc["crash", "error"].str.contains("WorkerDied").all()
    assert (df.loc["phi0", "status"] == "ok").all() and len(df.loc["phi0"]) == 4


def test_traces_written_and_requested_later(tmp_path, scen, pool):
    out = tmp_path / "res"
    kw = dict(fidelities=["1h"], seeds=[0], settings=DAY, executor=pool, quiet=True, episode_fn=fake_episode)
    run_evaluation(out, [RBC], [scen["phi0"]], **kw)
    assert not (out / "traces").exists()
    s = run_evaluation(out, [RBC], [scen["phi0"]], **dict(kw, settings=DAY_TRACES))
    assert s.ran == 1  # rerun to get the traces asked for this time
    (trace,) = (out / "traces").glob("*.parquet")
    t = pd.read_parquet(trace)
    assert len(t) == 24 and t["reward"].mean() == pytest.approx(s.results["reward_mean"].item())
    assert run_evaluation(out, [RBC], [scen["phi0"]], **dict(kw, settings=DAY_TRACES)).ran == 0


def test_agent_specs(tmp_path):
    assert resolve_agent("rbc") == RBC
    run = tmp_path / "ppo_s3"
    run.mkdir()
    with pytest.raises(ValueError, match="no run.json"):
        resolve_agent(str(run))
    (run / "run.json").write_text(json.dumps({"algo": "ppo", "seed": 3, "timesteps": 10}))
    a = resolve_agent(str(run))
    assert (a.name, a.algo, a.train_seed, len(a.run_json_sha256)) == ("ppo_s3", "ppo", 3, 64)
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "ppo_s3").mkdir()
    (tmp_path / "x" / "ppo_s3" / "run.json").write_text(json.dumps({"algo": "ppo", "seed": 4}))
    with pytest.raises(ValueError, match="both be called 'ppo_s3'"):
        resolve_agents([str(run), str(tmp_path / "x" / "ppo_s3")])
    (run / "run.json").write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        resolve_agent(str(run))
    with pytest.raises(ValueError, match="neither a baseline"):
        resolve_agent("ppo")


def test_changed_agent_is_refused(tmp_path, scen, pool):
    run = tmp_path / "runs" / "ppo_s0"
    run.mkdir(parents=True)
    config = {"building": "5zone", "model_sha256": SINERGYM_213_MODEL.sha256}  # a run on the 2.1.3 model
    (run / "run.json").write_text(json.dumps({"algo": "ppo", "seed": 0, "config": config}))
    kw = dict(fidelities=["1h"], seeds=[0], settings=DAY, executor=pool, quiet=True, episode_fn=fake_episode)
    run_evaluation(tmp_path / "res", [resolve_agent(str(run))], [scen["phi0"]], **kw)
    settings = json.loads((tmp_path / "res" / "manifest.json").read_text())["settings"]
    assert (settings["building"], settings["model_sha256"]) == ("5zone", SINERGYM_213_MODEL.sha256)
    (run / "run.json").write_text(json.dumps({"algo": "ppo", "seed": 0, "retrained": True, "config": config}))
    with pytest.raises(ManifestMismatch, match="agent 'ppo_s0' changed"):
        run_evaluation(tmp_path / "res", [resolve_agent(str(run))], [scen["phi0"]], **kw)


def test_an_agent_whose_model_changed_under_the_same_run_json_is_refused(tmp_path, scen, pool):
    # A staged zoo's milestone folder must hold one policy per agent: the model file is
    # hashed, not only run.json (a model copied in, or saved without its record).
    run = tmp_path / "runs" / "ppo_s0"
    run.mkdir(parents=True)
    config = {"building": "5zone", "model_sha256": SINERGYM_213_MODEL.sha256}
    (run / "run.json").write_text(json.dumps({"algo": "ppo", "seed": 0, "config": config}))
    (run / "model.zip").write_bytes(b"the 1 M policy")
    kw = dict(fidelities=["1h"], seeds=[0], settings=DAY, executor=pool, quiet=True, episode_fn=fake_episode)
    run_evaluation(tmp_path / "res", [resolve_agent(str(run))], [scen["phi0"]], **kw)
    recorded = json.loads((tmp_path / "res" / "manifest.json").read_text())["agents"]["ppo_s0"]["model_sha256"]
    assert recorded == hashlib.sha256(b"the 1 M policy").hexdigest()
    run_evaluation(tmp_path / "res", [resolve_agent(str(run))], [scen["drought"]], **kw)  # same policy: extends
    (run / "model.zip").write_bytes(b"the 2 M policy")
    with pytest.raises(ManifestMismatch, match=r"agent 'ppo_s0' changed .* sha256 of its model"):
        run_evaluation(tmp_path / "res", [resolve_agent(str(run))], [scen["phi0"]], **kw)
    assert len(load_results(tmp_path / "res")) == 2  # nothing of the new policy was added


def test_one_building_per_results_folder_and_agents_keep_theirs(tmp_path, scen, pool):
    kw = dict(fidelities=["1h"], seeds=[0], settings=DAY, executor=pool, quiet=True, episode_fn=fake_episode)
    run_evaluation(tmp_path / "res", [RBC], [scen["phi0"]],
                   **dict(kw, settings=EpisodeSettings(episode_days=1, building="small_office")))
    with pytest.raises(ManifestMismatch, match="ran on the small_office building, not 5zone"):
        run_evaluation(tmp_path / "res", [RBC], [scen["phi0"]], **kw)
    old = tmp_path / "runs" / "old_s0"  # a run from before the option: the small office
    old.mkdir(parents=True)
    (old / "run.json").write_text(json.dumps({"algo": "ppo", "seed": 0, "config": {}}))
    assert resolve_agent(str(old)).building == "small_office"
    with pytest.raises(ValueError, match="trained on the small_office building; evaluate it with --building"):
        plan_tasks([resolve_agent(str(old))], [scen["phi0"]], ["1h"], [0])
    assert plan_tasks([resolve_agent(str(old))], [scen["phi0"]], ["1h"], [0], EpisodeSettings(building="small_office"))


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except FileNotFoundError:
        return False
    return state not in ("Z", "X")


@pytest.mark.slow  # the real-EnergyPlus kill-and-resume test covers this in the default run
def test_kill_and_resume_subprocess(tmp_path):
    """SIGKILL the driver part way; its workers exit; a rerun ends with every episode once."""
    out, pids = tmp_path / "res", tmp_path / "pids"
    pids.mkdir()
    script = tmp_path / "run.py"
    script.write_text(textwrap.dedent(f"""
        import dataclasses
        from _evaluation_fakes import fake_episode
        from evaluation.agents import AgentSpec
        from evaluation.executors import LocalExecutor
        from evaluation.episode import EpisodeSettings
        from evaluation.runner import run_evaluation
        from weatherfit.scenarios import load_scenarios
        if __name__ == "__main__":
            sc = load_scenarios(("phi0", "extreme"))
            agents = [AgentSpec("rbc", "rbc", None), AgentSpec("random", "random", None)]
            s = run_evaluation({str(out)!r}, agents, sc, ["1h"], [0], settings=EpisodeSettings(episode_days=1),
                               executor=LocalExecutor(workers=2), quiet=True, episode_fn=fake_episode)
            print("RAN", s.ran, "SKIPPED", s.skipped)
    """))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), str(TESTS)]), "EVAL_FAKE_SLEEP": "0.3",
           "EVAL_FAKE_PIDS": str(pids)}
    proc = subprocess.Popen([sys.executable, str(script)], env=env, stdout=subprocess.PIPE, text=True)
    episodes = out / "episodes"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if episodes.is_dir() and len(list(episodes.glob("*.parquet"))) >= 3:
            break
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)  # the driver only: its workers must notice and exit
    proc.wait(timeout=30)
    done_before = len(list(episodes.glob("*.parquet")))
    assert 3 <= done_before < 12, "the run was not killed part way"
    workers = [int(p.name) for p in pids.iterdir()]
    assert workers
    deadline = time.monotonic() + 15
    while any(_alive(p) for p in workers) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(_alive(p) for p in workers), "orphaned workers outlived the killed driver"

    res = subprocess.run([sys.executable, str(script)], env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert f"RAN {12 - done_before} SKIPPED {done_before}" in res.stdout
    files = list(episodes.glob("*.parquet"))
    assert len(files) == 12 and not list(out.rglob("*.part"))
    df = load_results(out)
    assert len(df) == 12 and df["key"].is_unique and (df["status"] == "ok").all()
    assert len(json.loads((out / "manifest.json").read_text())["invocations"]) == 2


def test_a_station_under_ou_and_real_weather_shares_one_results_folder(tmp_path, pool):
    """The manifest names a real-weather station apart from its OU scenario; a changed one is
    still refused."""
    ou = load_scenarios(("us120",), weather="ou")[:2]
    real = load_scenarios(("us120",), weather="real")[:2]
    kw = dict(fidelities=["1h"], seeds=[0], settings=DAY, executor=pool, quiet=True, episode_fn=fake_episode)
    out = tmp_path / "r"
    run_evaluation(out, [RBC], ou, **kw)
    s = run_evaluation(out, [RBC], real, **dict(kw, settings=EpisodeSettings(episode_days=1, weather="real")))
    assert s.ran == 2 and len(load_results(out)) == 4
    m = json.loads((out / "manifest.json").read_text())
    assert {f"{x.name} [real]" for x in real} <= set(m["scenarios"]) and {x.name for x in ou} <= set(m["scenarios"])
    moved = dataclasses.replace(real[0], weather=ou[0].weather)
    with pytest.raises(ManifestMismatch, match=r"\[real\]' changed"):
        run_evaluation(out, [RBC], [moved], **dict(kw, settings=EpisodeSettings(episode_days=1, weather="real")))


def test_actions_mode_is_a_key_and_recorded(tmp_path, scen, pool):
    kw = dict(fidelities=["1h"], seeds=[0], settings=DAY, executor=pool, quiet=True, episode_fn=fake_episode)
    out = tmp_path / "r"
    run_evaluation(out, [RBC], [scen["phi0"]], **kw)
    s = run_evaluation(out, [RBC], [scen["phi0"]],
                       **dict(kw, settings=EpisodeSettings(episode_days=1, actions="stochastic")))
    assert s.ran == 1  # another episode, not the deterministic one again
    df = load_results(out)
    assert sorted(df["actions"]) == ["deterministic", "stochastic"]
    m = json.loads((out / "manifest.json").read_text())
    assert [i["settings"]["actions"] for i in m["invocations"]] == ["deterministic", "stochastic"]
    with pytest.raises(ValueError, match="actions must be one of"):
        plan_tasks([RBC], [scen["phi0"]], ["1h"], [0], EpisodeSettings(actions="greedy"))


def test_a_landed_evaluation_resumes_in_a_fresh_clone(tmp_path, scen, pool):
    # Only episodes.parquet and manifest.json are committed (the repository's .gitignore
    # keeps results/*/episodes/ out): a clone must skip the landed episodes and keep them.
    repo = tmp_path / "repo"
    (repo / "results").mkdir(parents=True)
    (repo / ".gitignore").write_text((REPO / ".gitignore").read_text())
    kw = dict(agents=[RBC, RANDOM], scenarios=[scen["phi0"], scen["drought"]], fidelities=["1h"],
              settings=DAY, executor=pool, quiet=True, episode_fn=fake_episode)
    first = run_evaluation(repo / "results" / "res", seeds=[0], **kw)
    assert first.ran == 4
    git = ["git", "-c", "user.name=t", "-c", "user.email=t@example.org"]
    subprocess.run(["git", "init", "-q", str(repo)], check=True)
    subprocess.run([*git, "-C", str(repo), "add", "-A"], check=True)
    subprocess.run([*git, "-C", str(repo), "commit", "-q", "-m", "landing"], check=True)
    subprocess.run(["git", "clone", "-q", str(repo), str(tmp_path / "clone")], check=True)
    res = tmp_path / "clone" / "results" / "res"
    assert sorted(p.name for p in res.iterdir()) == ["episodes.parquet", "manifest.json"]

    second = run_evaluation(res, seeds=[0, 1], **kw)
    assert (second.planned, second.skipped, second.ran) == (8, 4, 4)
    df = load_results(res)
    assert len(df) == 8 and (df.status == "ok").all()
    landed = first.results.set_index("key").sort_index()
    again = df.set_index("key").loc[landed.index]
    pd.testing.assert_frame_equal(again[landed.columns], landed)
    assert len(json.loads((res / "manifest.json").read_text())["invocations"]) == 2
