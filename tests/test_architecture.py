"""The seams the architecture promises: the old import path of committed zips, the one
run.json reader, the results-table checks, the round callbacks and the Gymnasium ids."""
from __future__ import annotations

import base64
import importlib
import json
import os
import pickletools
import random
import subprocess
import sys
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

REPO = Path(__file__).resolve().parents[1]
#: Committed runs with a final model, and the zoo runs' resumable checkpoints.
MODEL_RUNS = sorted(p.parent for p in REPO.glob("runs/*/*/model.zip"))
CHECKPOINT_RUNS = sorted(p.parent.parent for p in REPO.glob("runs/zoo/*/checkpoints/latest"))


def _pickled_class_path(zip_path: Path) -> str:
    """``module.Class`` that an SB3 zip's pickled ``policy_class`` names (read, never unpickled)."""
    raw = json.loads(zipfile.ZipFile(zip_path).read("data"))
    serialized = base64.b64decode(raw["policy_class"][":serialized:"])
    strings = [arg for op, arg, _ in pickletools.genops(serialized) if isinstance(arg, str)]
    # A class pickled by reference: its module and name, pushed before STACK_GLOBAL.
    ops = [op.name for op, _, _ in pickletools.genops(serialized)]
    assert "STACK_GLOBAL" in ops, ops
    return ".".join(strings[-2:])


def _zip_policy_module(run: Path) -> str:
    """The module path a run's model.zip names for its policy class (pickled by SB3)."""
    path = _pickled_class_path(run / "model.zip")
    assert path.endswith(".MCDropoutPolicy"), path
    return path.rpartition(".")[0]


#: Zips saved before the policy moved to training.learning name its former path (the
#: learning proof's runs/learning), the zoo's, saved after, name its home. Both must keep loading.
_ZIP_MODULES = {r: _zip_policy_module(r) for r in MODEL_RUNS}  # each zip read once, at collection
OLD_PATH_RUNS = [r for r, m in _ZIP_MODULES.items() if m == "training.policy"]
HOME_PATH_RUNS = [r for r, m in _ZIP_MODULES.items() if m == "training.learning.policy"]


def _manifest_runs(results: str) -> list[tuple[Path, str]]:
    """(committed run folder, run.json sha256 the manifest recorded) of a results folder.

    The folder is the manifest path's part from ``runs/`` on, or, for runs evaluated
    before their folder was renamed (``runs/zoo-v2/x``, committed as ``runs/zoo/x``), the
    run of that name in the runs folder named like the results folder.
    """
    manifest = json.loads((REPO / results / "manifest.json").read_text())
    out = []
    for agent in manifest["agents"].values():
        if agent.get("path"):
            parts = Path(agent["path"]).parts
            folder = REPO.joinpath(*parts[parts.index("runs"):])
            if not folder.is_dir():
                folder = REPO / "runs" / Path(results).name / parts[-1]
            out.append((folder, agent["run_json_sha256"]))
    return out


def test_committed_runs_are_there():
    # The checks below loop over these: an empty glob would make them pass vacuously.
    assert len(OLD_PATH_RUNS) >= 3 and len(HOME_PATH_RUNS) >= 18 and len(CHECKPOINT_RUNS) >= 18
    assert len(OLD_PATH_RUNS) + len(HOME_PATH_RUNS) == len(MODEL_RUNS)  # no third module path


@pytest.mark.parametrize("run", OLD_PATH_RUNS[:3] + HOME_PATH_RUNS[:1] + HOME_PATH_RUNS[-1:],
                         ids=lambda p: f"{p.parent.name}/{p.name}")
def test_a_committed_model_zip_unpickles_through_the_path_it_names(run):
    from stable_baselines3 import PPO

    from training.learning.curriculum_ppo import CurriculumPPO
    from training.learning.policy import MCDropoutPolicy

    # An old zip names the module's former path (an alias of its home), a new one its home.
    assert _zip_policy_module(run) in ("training.policy", "training.learning.policy")
    model = CurriculumPPO.load(run / "model.zip", device="cpu")
    assert type(model.policy) is MCDropoutPolicy
    assert type(PPO.load(run / "model.zip", device="cpu").policy) is MCDropoutPolicy
    # run.json records the class by module path; that path still names the class.
    recorded = json.loads((run / "run.json").read_text())["hyperparameters"]["policy_class"]
    module, _, name = recorded.rpartition(".")
    assert getattr(importlib.import_module(module), name) is MCDropoutPolicy
    # The evaluation's loader (weights only, no unpickling) and SB3's agree on the action.
    from training.runs.trained_agent import load_agent

    agent = load_agent(run)
    obs = np.random.default_rng(0).uniform(0, 1, model.observation_space.shape).astype(np.float32)
    expected = model.predict(obs, deterministic=True)[0]
    assert np.abs(expected).max() > 0  # a real action, not an untrained zero
    np.testing.assert_array_equal(agent.policy.predict(obs, deterministic=True)[0], expected)


def test_a_fresh_interpreter_unpickles_a_committed_zip_without_importing_training_first():
    # SB3's loader is the first to touch ``training``: pickle imports training.policy itself.
    code = ("import sys; from stable_baselines3 import PPO; "
            f"m = PPO.load({str(OLD_PATH_RUNS[0] / 'model.zip')!r}, device='cpu'); "
            "cls = type(m.policy); import training.learning.policy as home; "
            "assert cls is home.MCDropoutPolicy, cls; "
            "assert sys.modules['training.policy'] is home; print(cls.__module__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO,
                         env={**os.environ, "PYTHONPATH": str(REPO)}, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "training.learning.policy"


def test_the_one_former_path_is_the_policy_module_and_no_other_imports():
    import training
    import training.learning.policy as home

    # The one path committed zips pickle, and only it.
    assert training.MOVED_MODULES == {"training.policy": "training.learning.policy"}
    assert set(_ZIP_MODULES.values()) == {"training.policy", "training.learning.policy"}
    assert importlib.import_module("training.policy") is home is sys.modules["training.policy"]
    # The module keeps its own identity: name, spec and file are its home's.
    assert home.__name__ == home.__spec__.name == "training.learning.policy"
    assert Path(home.__file__).resolve() == REPO / "training" / "learning" / "policy.py"
    for gone in ("training.rounds", "training.agent", "training.train", "training.building"):
        with pytest.raises(ModuleNotFoundError):
            importlib.import_module(gone)


def test_a_newly_saved_model_pickles_the_policy_at_its_home(tmp_path):
    from stable_baselines3 import PPO

    from training.learning.curriculum_ppo import CurriculumPPO
    from training.learning.policy import MCDropoutPolicy

    import training.policy  # noqa: F401 - the alias imported first must not change what is written

    env = gym.make("Pendulum-v1")
    try:
        PPO(MCDropoutPolicy, env, n_steps=64, batch_size=64, device="cpu", seed=0).save(tmp_path / "model.zip")
    finally:
        env.close()
    assert _pickled_class_path(tmp_path / "model.zip") == "training.learning.policy.MCDropoutPolicy"
    assert type(CurriculumPPO.load(tmp_path / "model.zip", device="cpu").policy) is MCDropoutPolicy


def test_training_env_re_exports_the_environment_module():
    import training.env
    from training.env import building_env

    assert set(building_env.__all__) <= set(training.env.__all__)
    for name in training.env.__all__:
        assert getattr(training.env, name) is getattr(building_env, name), name
    assert training.BuildingEnv is building_env.BuildingEnv
    with pytest.raises(AttributeError, match="has no attribute 'nothing'"):
        training.env.nothing  # noqa: B018 - the attribute access is the test


@pytest.mark.parametrize("run", CHECKPOINT_RUNS[:2], ids=lambda p: p.name)
def test_a_committed_checkpoint_loads_into_the_model_of_its_run(run):
    from training.runs.checkpoint import latest_checkpoint, load_checkpoint
    from training.learning.curriculum_ppo import CurriculumPPO
    from training.runs.train_run import FRESH_RUN_STATE

    model = CurriculumPPO.load(run / "initial" / "model.zip", device="cpu")
    ckpt = latest_checkpoint(run)
    rng_before = torch.get_rng_state(), np.random.get_state(), random.getstate()
    try:
        state = load_checkpoint(ckpt, model)
        saved = torch.load(ckpt / "policy.pt", weights_only=True)
        for key, value in model.policy.state_dict().items():
            assert torch.equal(value, saved[key]), key
        assert model.num_timesteps == state["num_timesteps"] > 0
        # The run-state keys the callbacks read back on resume are all there.
        assert set(FRESH_RUN_STATE) <= set(state["run_state"])
        assert set(state["csv_rows"]) == {"levels.csv", "eval_curve.csv", "progress.csv"}
    finally:  # loading a checkpoint sets the global generators: give them back
        torch.set_rng_state(rng_before[0])
        np.random.set_state(rng_before[1])
        random.setstate(rng_before[2])


@pytest.mark.parametrize("results", ["results/zoo", "results/learning"])
def test_read_run_hashes_committed_run_json_as_the_manifest_recorded(results):
    from training.runs.run_folder import read_run

    runs = _manifest_runs(results)
    assert runs
    for folder, sha in runs:
        rec = read_run(folder)
        assert rec.sha256 == sha, folder
        # A run's untrained policy (RUN/initial) is named after the run.
        assert rec.name in (folder.name, f"{folder.parent.name}-initial") and rec.algo
        assert isinstance(rec.seed, int)
        assert rec.git_commit and rec.packages["torch"] and rec.hyperparameters["gamma"] == 0.8


def test_read_run_names_the_file_and_the_fault(tmp_path):
    from training.runs.run_folder import RunFileError, read_run, write_run

    with pytest.raises(FileNotFoundError, match="run.json is missing"):
        read_run(tmp_path)
    (tmp_path / "run.json").write_text("[1, 2]")
    with pytest.raises(RunFileError, match="top level is not an object"):
        read_run(tmp_path)
    write_run(tmp_path, {"name": "x", "seed": np.int64(3), "config": {"building": "5zone"}})
    rec = read_run(tmp_path / "run.json")
    assert (rec.seed, rec.building, rec.timesteps) == (3, "5zone", None)


def test_committed_results_pass_the_schema_checks_and_a_bad_value_is_named():
    from evaluation.analysis import load_results
    from evaluation.schema import SchemaError, validate_episodes

    df = load_results(REPO / "results" / "zoo")
    checked = validate_episodes(df, "zoo")
    assert len(checked) == len(df) and checked["eval_seed"].dtype == "Int64"
    bad = df.copy()
    bad.loc[bad.index[0], "fidelity"] = "5min"
    with pytest.raises(SchemaError, match=r"zoo: column 'fidelity' has value\(s\) \['5min'\]"):
        validate_episodes(bad, "zoo")


def test_the_vocabulary_has_one_home():
    import evaluation.cli
    import evaluation.episode
    import evaluation.schema
    import reports.inputs
    import weatherfit.scenarios
    import weatherfit.variables

    assert evaluation.cli.SCENARIO_SETS is weatherfit.scenarios.SCENARIO_SETS
    assert evaluation.episode.WEATHER_MODES is weatherfit.scenarios.WEATHER_MODES
    assert evaluation.episode.FIDELITIES is reports.inputs.FIDELITIES is evaluation.schema.FIDELITIES
    assert weatherfit.variables.HOURS_PER_YEAR == 8760


def test_round_callbacks_fire_in_order_and_any_can_stop():
    from stable_baselines3.common.callbacks import CallbackList

    from training.runs.callbacks import RoundCallback, fire_round_end, fire_update_end

    calls = []

    class Probe(RoundCallback):
        def __init__(self, name, go_on):
            super().__init__()
            self.name, self.go_on = name, go_on

        def _on_round_end(self, record):
            calls.append((self.name, "round", record))

        def _on_update_end(self):
            calls.append((self.name, "update"))
            return self.go_on

    tree = CallbackList([Probe("a", True), CallbackList([Probe("b", False)]), Probe("c", True)])
    fire_round_end(tree, "rec")
    assert fire_update_end(tree) is False  # b says stop; c still ran
    assert calls == [("a", "round", "rec"), ("b", "round", "rec"), ("c", "round", "rec"),
                     ("a", "update"), ("b", "update"), ("c", "update")]
    assert fire_update_end(None) is True


def test_rollout_plays_one_episode_and_keeps_what_was_asked():
    from training.runs.rollout import rollout

    env = gym.wrappers.TimeLimit(gym.make("Pendulum-v1").unwrapped, max_episode_steps=7)
    steps = []
    out = rollout(lambda obs: np.zeros(1, np.float32), env, seed=3, on_step=lambda: steps.append(1),
                  keep_actions=True)
    assert out.steps == 7 == len(steps) == len(out.actions) == len(out.infos)
    assert all(isinstance(r, float) for r in out.rewards)


def test_gymnasium_ids_cover_the_buildings():
    import training
    from training.env.building import BUILDINGS, DEFAULT_BUILDING
    from training.env.building_env import BuildingEnv

    assert sorted(training.REGISTERED_BUILDINGS) == sorted(BUILDINGS)
    for building in (None, *BUILDINGS):
        env = gym.make(training.env_id(building))
        try:
            assert isinstance(env.unwrapped, BuildingEnv)
            assert env.unwrapped.building.key == (building or DEFAULT_BUILDING)
        finally:
            env.close()


@pytest.mark.energyplus
def test_gymnasium_make_gives_an_environment_that_runs(tmp_path):
    import training  # noqa: F401 - registers the ids

    env = gym.make("weatherfit/Building-v0", episode_days=1, start_day=3, run_root=str(tmp_path))
    try:
        obs, info = env.reset(seed=0)
        assert obs.shape == env.observation_space.shape and info["start_day"] == 3
        assert info["building"] == "5zone"
        obs, reward, terminated, truncated, _ = env.step(np.zeros(2, np.float32))
        assert np.isfinite(reward) and reward <= 0 and not (terminated or truncated)
    finally:
        env.close()


def test_round_callback_list_steps_only_the_callbacks_that_want_steps():
    from stable_baselines3.common.callbacks import BaseCallback

    from training.runs.callbacks import RoundCallback, RoundCallbackList

    class Stepper(BaseCallback):
        def __init__(self):
            super().__init__()
            self.steps = 0

        def _on_step(self):
            self.steps += 1
            return self.steps < 3

    class Round(RoundCallback):
        def _on_step(self):
            raise AssertionError("a round callback got a step")

    class Model:
        num_timesteps, logger, env = 7, None, None

    stepper = Stepper()
    callbacks = RoundCallbackList([Round(), stepper, Round()])
    callbacks.init_callback(Model())
    assert callbacks.on_step() and callbacks.on_step() and not callbacks.on_step()
    assert stepper.steps == 3 and callbacks.num_timesteps == 7
