"""The owners of the artifacts on disk: a run folder (``RunFolder``, its record ``RunRecord``)
and a results folder (``ResultsFolder``, its typed ``Manifest``). Committed runs and
results written by older code load through them unchanged; new manifests record run
folders relative to the repository."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from evaluation.manifest import Manifest, agent_record, repo_relative, write_manifest
from evaluation.results_folder import ManifestError, ResultsFolder
from evaluation.store import ResultStore
from tests.synthetic_results import make_synthetic_results
from training.runs.run_folder import (EVAL_CURVE_REQUIRED, INITIAL_SUFFIX, MODEL_ZIP, RunFileError, RunFolder,
                                      RunRecord, read_run, write_run)

REPO = Path(__file__).resolve().parents[1]
#: Every committed run folder with a record, their untrained policies (``initial/``) included.
COMMITTED_RUNS = sorted(p.parent for p in REPO.glob("runs/*/*/run.json")) + sorted(
    p.parent for p in REPO.glob("runs/*/*/initial/run.json"))
ZOO = REPO / "results" / "zoo"


def test_the_owners_import_neither_torch_nor_sb3():
    code = ("import sys, training.runs.run_folder, evaluation.results_folder, evaluation.manifest; "
            "print(sorted(m for m in ('torch', 'stable_baselines3') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=True)
    assert out.stdout.strip() == "[]"


def test_committed_runs_are_there():
    # The loops below would pass vacuously on an empty glob.
    assert len([r for r in COMMITTED_RUNS if r.name != "initial"]) >= 18
    assert len([r for r in COMMITTED_RUNS if r.name == "initial"]) >= 18


@pytest.mark.parametrize("run", COMMITTED_RUNS, ids=lambda p: str(p.relative_to(REPO)))
def test_a_committed_run_folder_loads_and_its_record_writes_back_byte_for_byte(run, tmp_path):
    folder = RunFolder(run)
    rec = folder.record()
    assert rec.name and rec.algo and isinstance(rec.seed, int)
    # A long sweep lands mid-way (runs/zoo-v3): a run stopped between two processes still
    # says "running" with 0 steps (its record is written at a process's start and end); its
    # latest checkpoint carries it on.
    complete = rec.status == "complete"
    assert complete or folder.resumable(rec)
    assert rec.hyperparameters["gamma"] == 0.8 and rec.packages["torch"] and rec.model_file == MODEL_ZIP
    if run.name == "initial":
        assert rec.name.endswith(INITIAL_SUFFIX) and rec.initial_of == run.parent.name
        assert rec.num_timesteps == 0 and folder.eval_curve() is None
    else:
        assert rec.name == run.name and (not complete or rec.num_timesteps >= rec.timesteps > 0)
        curve = folder.eval_curve()
        assert set(EVAL_CURVE_REQUIRED) <= set(curve.columns) and len(curve)
        assert curve["reward_mean"].dtype == float and (curve["reward_mean"] < 0).all()
        assert folder.progress() is not None and len(folder.progress())
        levels = folder.levels()
        assert levels is None or "timesteps" in levels.columns
    # The frozen record is the file: written back, the same bytes (so the same sha256).
    write_run(tmp_path, rec)
    assert (tmp_path / "run.json").read_bytes() == run.joinpath("run.json").read_bytes()
    assert read_run(tmp_path).sha256 == rec.sha256


def _new_record(**over) -> RunRecord:
    fields = dict(name="vanilla-s0", algo="vanilla", seed=0, timesteps=8760, config={"building": "5zone"},
                  hyperparameters={"gamma": 0.8}, policy_kwargs={"hidden_sizes": [256, 256]},
                  observation_space={"low": 0.0, "high": 1.0, "shape": [3]},
                  action_space={"low": [15.0, 22.5], "high": [22.5, 30.0]}, normalizer={"names": ["a"]},
                  base_observation=[0.5, 0.5, 0.5], base_config=[[0.0] * 3] * 5, base_level=[[0.5] * 3] * 5,
                  anchor={"mode": "base", "base_reset_seed": 0, "phi0": [[0.5] * 3] * 5},
                  weather={"path": "/x.epw", "sha256": None}, scenarios=["phi0"],
                  packages={"torch": "2.13.0"}, git_commit="0" * 40, started="2026-01-01T00:00:00+00:00")
    return RunRecord.new(**{**fields, **over})


def test_a_new_record_has_the_keys_of_the_committed_runs_in_their_order():
    recent = [r for r in COMMITTED_RUNS if r.name != "initial" and "anchor" in read_run(r).data]
    assert recent
    committed = list(read_run(recent[0]).data)
    new = list(_new_record().data)
    assert committed[:len(new)] == new
    ended = _new_record().replace(status="complete", episodes=3, num_timesteps=8760, rounds=1,
                                  updated="t", kl_coef_final=0.2, wall_time_s=1.0)
    assert list(ended.data) == committed  # the end of training adds its counters after them


def test_the_record_round_trips_and_is_frozen(tmp_path):
    import numpy as np

    rec = _new_record(seed=np.int64(4), base_observation=np.array([0.25, 0.5, 1.0]))
    with pytest.raises(TypeError):
        rec.data["status"] = "complete"  # type: ignore[index]
    with pytest.raises(AttributeError):
        rec.path = tmp_path  # type: ignore[misc]
    RunFolder(tmp_path).write_record(rec)
    back = RunFolder(tmp_path).record()
    assert back.to_dict() == json.loads(json.dumps(rec.to_dict(), default=lambda o: o.tolist()
                                                   if hasattr(o, "tolist") else int(o)))
    assert back.seed == 4 and back.base_observation == [0.25, 0.5, 1.0] and back.status == "running"
    assert back.path == tmp_path / "run.json" and len(back.sha256) == 64
    # replace: a new record, known keys keep their place, new ones last; the old one is unchanged
    failed = back.replace(status="failed", error="boom")
    assert back.status == "running" and failed.status == "failed" and list(failed.data)[-1] == "error"
    assert list(failed.data)[:5] == ["name", "algo", "seed", "timesteps", "status"]
    initial = back.initial()
    assert (initial.name, initial.algo, initial.initial_of) == ("vanilla-s0-initial", "vanilla-initial",
                                                                "vanilla-s0")
    assert (initial.status, initial.num_timesteps, initial.episodes) == ("complete", 0, 0)
    # the initial record is the run's own otherwise, as training always wrote it
    old_style = {**back.to_dict(), "name": "vanilla-s0-initial", "algo": "vanilla-initial",
                 "status": "complete", "num_timesteps": 0, "episodes": 0, "initial_of": "vanilla-s0",
                 "model_file": MODEL_ZIP}
    assert initial.to_dict() == old_style and list(initial.data) == list(old_style)


def test_an_old_run_folder_without_the_newer_keys_loads(tmp_path):
    """A run written before ``anchor``, ``model_sha256`` and ``building``: the recorded defaults."""
    old = {"name": "vanilla-s0", "algo": "vanilla", "seed": 0, "timesteps": 20160, "status": "stopped",
           "config": {"algo": "vanilla"}, "hyperparameters": {"gamma": 0.8}, "episodes": 2}
    (tmp_path / "run.json").write_text(json.dumps(old, indent=2) + "\n")
    (tmp_path / "eval_curve.csv").write_text("timesteps,episode,scenario,reward_mean\n0,0,phi0,-0.5\n"
                                             "20160,2,phi0,-0.4\n")
    run = RunFolder(tmp_path)
    rec = run.record()
    assert (rec.building, rec.model_sha256, rec.num_timesteps, rec.wall_time_s, rec.label) == (
        "small_office", None, None, 0.0, "")
    assert rec.to_dict() == old
    curve = run.eval_curve()
    assert curve["timesteps"].tolist() == [0, 20160] and curve["reward_mean"].tolist() == [-0.5, -0.4]
    assert run.levels() is None and run.progress() is None  # absent logs: None, not an error
    (tmp_path / "eval_curve.csv").write_text("timesteps,reward\n0,1\n")
    with pytest.raises(RunFileError, match=r"eval_curve.csv: unreadable \(needs columns"):
        run.eval_curve()
    (tmp_path / "levels.csv").write_text("episode\n0\n")
    with pytest.raises(RunFileError, match="levels.csv: unreadable .needs a timesteps column"):
        run.levels()


@pytest.mark.skipif(not (ZOO / "manifest.json").is_file(), reason="the committed results/zoo is not here")
def test_the_committed_zoo_results_load_through_the_results_folder():
    folder = ResultsFolder(ZOO)
    manifest = folder.manifest()
    trained = {n: a for n, a in manifest.agents.items() if a.path}
    assert len(trained) >= 15 and {"rbc", "random"} <= set(manifest.agents)
    assert all(not a.is_relative for a in trained.values())  # an old manifest: absolute paths
    for name, agent in trained.items():
        run = folder.run_folder(agent)
        assert run is not None, name
        parts = Path(agent.path).parts  # /work/wt-zoo/runs/zoo/x[/initial]: this checkout's runs/zoo/x
        assert run.path == REPO.joinpath(*parts[parts.index("runs"):]).resolve()
        assert run.record().sha256 == agent.run_json_sha256
    assert manifest.settings["fidelities"] and isinstance(manifest.invocations, list)
    episodes = folder.episodes()
    assert set(trained) <= set(episodes["agent"])


def test_an_old_format_results_folder_from_another_machine_loads(tmp_path, monkeypatch):
    """Absolute paths of a checkout that is not this one: found by their trailing parts."""
    res = make_synthetic_results(tmp_path / "there", n_stations=2, n_failed=0,
                                 algos=("vanilla", "rbc"), fidelities=("1h",))
    shutil.move(tmp_path / "there", tmp_path / "here")  # the checkout moved: its recorded paths are gone
    res = tmp_path / "here" / res.relative_to(tmp_path / "there")
    monkeypatch.chdir(tmp_path / "here")
    folder = ResultsFolder(res, repo=tmp_path / "elsewhere")
    manifest = folder.manifest()
    agent = manifest.agents["vanilla_s0"]
    assert agent.path.startswith(str(tmp_path / "there")) and not agent.is_relative
    run = folder.run_folder(agent)
    assert run is not None and run.path == (tmp_path / "here" / "runs" / "vanilla_s0").resolve()
    assert run.record().sha256 == agent.run_json_sha256 and run.eval_curve() is not None
    assert folder.run_folder(manifest.agents["rbc"]) is None  # a baseline has no run folder
    (res / "manifest.json").write_text("[1, 2]")
    with pytest.raises(ManifestError, match="manifest.json: not valid JSON"):
        folder.manifest()
    (res / "manifest.json").unlink()
    assert folder.manifest() is None


def test_a_new_manifest_records_run_folders_relative_to_the_repository(tmp_path, monkeypatch):
    from evaluation.agents import resolve_agent
    from weatherfit.plumbing.provenance import sha256_file

    source = REPO / "runs" / "zoo" / "vanilla-s0"
    if not (source / MODEL_ZIP).is_file():
        pytest.skip("the committed zoo run is not here")
    repo = tmp_path / "repo"
    run = repo / "runs" / "zoo" / "vanilla-s0"
    run.mkdir(parents=True)
    for name in ("run.json", MODEL_ZIP, "eval_curve.csv"):
        shutil.copy(source / name, run / name)
    agent = resolve_agent(str(run))
    assert agent.model_sha256 == sha256_file(run / MODEL_ZIP)
    record = agent_record(agent, repo=repo)
    assert record["path"] == "runs/zoo/vanilla-s0" and record["model_sha256"] == agent.model_sha256
    assert repo_relative(tmp_path / "outside", repo) == str((tmp_path / "outside").resolve())

    store = ResultStore(repo / "results" / "new")
    written = write_manifest(store, None, [agent], [], {"fidelities": ["1h"]},
                             {"id": "a", "start_time": "t0", "end_time": "t1", "wall_time_s": 1.0}, repo=repo)
    assert written["agents"]["vanilla-s0"]["path"] == "runs/zoo/vanilla-s0"
    on_disk = json.loads(store.manifest_path.read_text())
    assert on_disk["agents"]["vanilla-s0"]["path"] == "runs/zoo/vanilla-s0"
    # Read from anywhere (another working directory), the run is the repository's.
    monkeypatch.chdir(tmp_path)
    folder = ResultsFolder(store.root, repo=repo)
    entry = folder.manifest().agents["vanilla-s0"]
    assert entry.is_relative and entry.model_sha256 == agent.model_sha256
    found = folder.run_folder(entry)
    assert found is not None and found.path == run.resolve()
    assert found.record().sha256 == entry.run_json_sha256


def test_manifest_agents_in_the_older_list_forms_are_typed():
    m = Manifest.from_dict({"agents": ["/a/runs/x", {"name": "y", "run_dir": "runs/y", "algo": "dr"},
                                       {"run_dir": "/b/z"}]})
    assert list(m.agents) == ["x", "y", "z"]
    assert (m.agents["y"].path, m.agents["y"].algo, m.agents["y"].is_relative) == ("runs/y", "dr", True)
    assert m.agents["x"].path == "/a/runs/x" and not m.agents["x"].is_relative
    empty = Manifest.from_dict({})
    assert dict(empty.agents) == {} and empty.settings is None
