"""A user's own building: an epJSON plus a JSON config, on the env, Gymnasium and the CLI (1-day runs)."""
import json

import gymnasium as gym
import numpy as np
import pytest

import training  # noqa: F401 - registers the ids
from training.cli import main
from training.env.building import Building, building_of_record, get_building, load_model, write_model
from training.env.building_config import BuildingConfigError
from training.env.building_env import BuildingEnv, action_to_setpoints
from training.env.simulation import EnergyPlusNameError
from training.runs.train_run import TrainConfig
from weatherfit.plumbing.provenance import sha256_file

FIVE_ZONES = ["SPACE1-1", "SPACE2-1", "SPACE3-1", "SPACE4-1", "SPACE5-1"]
SCHEDULES = {"heating": [["Schedule:Compact", "Schedule Value", "Htg-SetP-Sch"]],
             "cooling": [["Schedule:Compact", "Schedule Value", "Clg-SetP-Sch"]]}


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    """The 5Zone base model (Sinergym 2.1.3's, in EnergyPlus 25.2's epJSON) written out as a user's file."""
    path = tmp_path_factory.mktemp("own") / "5zone.epJSON"
    write_model(load_model("5zone"), path)
    return path


def write_config(folder, name="config.json", **fields):
    config = {"model": "5zone.epJSON", "name": "five-zone", "zones": FIVE_ZONES, "observed_zone": "SPACE1-1"}
    config.update(fields)
    path = folder / name
    path.write_text(json.dumps(config))
    return path


def play(env, actions, seed=3):
    obs, _ = env.reset(seed=seed)
    out, rewards = [obs], []
    for a in actions:
        obs, r, _, truncated, _ = env.step(a)
        out.append(obs)
        rewards.append(r)
    assert truncated
    return np.array(out), np.array(rewards)


def test_an_own_copy_of_the_5zone_runs_exactly_as_the_builtin(model_file):
    # Same model, same calendar (1991) and clipping: the own building must be the 5zone, number for number.
    path = write_config(model_file.parent, calendar_year=1991)
    b = Building.from_config(path)
    assert (b.key, b.source, b.zones, b.observed_zones) == (str(path), "epjson", tuple(FIVE_ZONES), ("SPACE1-1",))
    assert b.model_sha256() == sha256_file(model_file)
    actions = [np.array([np.sin(k), np.cos(k)], dtype=np.float32) for k in range(24)]
    kw = dict(episode_days=1, start_day=10, weather_clipping="epw-ranges")
    own, builtin = BuildingEnv(building=b, **kw), BuildingEnv(building="5zone", **kw)
    try:
        obs_own, r_own = play(own, actions)
        obs_builtin, r_builtin = play(builtin, actions)
    finally:
        own.close()
        builtin.close()
    assert np.array_equal(obs_own, obs_builtin) and np.array_equal(r_own, r_builtin)
    assert obs_own[1:, 16].max() > 0  # occupied hours with a PPD: the comparison is not of zeros


def test_schedule_actuators_and_a_named_power_variable_through_gym_make(model_file):
    path = write_config(model_file.parent, "sched.json", actuators=SCHEDULES,
                        power={"variable": "Facility Total HVAC Electricity Demand Rate", "key": "Whole Building"})
    env = gym.make("weatherfit/Building-v0", building=str(path), episode_days=1, start_day=200)
    try:
        env.reset(seed=0)
        action = np.array([0.2, -0.4], dtype=np.float32)
        for _ in range(24):
            obs, _, _, truncated, info = env.step(action)
        heating, cooling = action_to_setpoints(action)
        # The schedules the thermostats follow carry the action: the zone's setpoints read it back.
        assert obs[10] == pytest.approx(heating, abs=1e-4) and obs[11] == pytest.approx(cooling, abs=1e-4)
        assert truncated and info["power_w"] > 0
    finally:
        env.close()


def test_simulate_cli_runs_a_day_on_a_config(model_file, capsys):
    path = write_config(model_file.parent)
    assert main(["simulate", "--building", str(path), "--days", "1", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert f"building: five-zone ({path}; own epJSON 5zone.epJSON" in out and "rbc on phi0: 24 h" in out


@pytest.mark.parametrize(("fields", "expected"), [
    ({"zones": ["SPACE1-1", "SPACE9-1"]}, "'zones' names ['SPACE9-1'], not Zone objects of the model"),
    ({"zones": ["SPACE1-1", "PLENUM-1"]}, "zones ['PLENUM-1'] have no ZoneControl:Thermostat"),
    ({"observed_zone": "SPACE2-1", "zones": ["SPACE1-1"]}, "observed zones ['SPACE2-1'] are not in 'zones'"),
    ({"actuators": {"heating": [["Schedule:Compact", "Schedule Value", "NOPE"]], "cooling": SCHEDULES["cooling"]}},
     "the model has no Schedule:Compact object named 'NOPE'"),
    ({"actuators": {"heating": [["Zone Temperature Control", "Setpoint", "SPACE1-1"]],
                    "cooling": SCHEDULES["cooling"]}}, "control type must be one of"),
    ({"power": "gas"}, "'power' must be"),
    ({"model": "missing.epJSON"}, "'model' 'missing.epJSON'"),
    ({"zone": ["SPACE1-1"]}, "unknown field(s) ['zone']"),
    ({"fanger_schedules": ["WorkEffSch", "ClothingSch", "NoSuchSch"]}, "'fanger_schedules' names ['NoSuchSch']"),
])
def test_a_bad_config_is_one_line_exit_2(model_file, capsys, fields, expected):
    path = write_config(model_file.parent, "bad.json", **fields)
    with pytest.raises(BuildingConfigError, match="^" + str(path).replace(".", r"\.")):
        Building.from_config(path)
    with pytest.raises(SystemExit) as exc:
        main(["simulate", "--building", str(path), "--days", "1", "--quiet"])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and expected in err and len(err.strip().splitlines()) == 1


def test_missing_and_broken_files_are_one_line(model_file, tmp_path, capsys):
    for path, expected in ((tmp_path / "none.json", f"{tmp_path / 'none.json'}: building config not found"),
                           (tmp_path / "broken.json", f"building config {tmp_path / 'broken.json'}: not valid JSON")):
        if path.name == "broken.json":
            path.write_text('{"model": ')
        with pytest.raises(SystemExit) as exc:
            main(["simulate", "--building", str(path), "--days", "1", "--quiet"])
        err = capsys.readouterr().err
        assert exc.value.code == 2 and expected in err and len(err.strip().splitlines()) == 1
    (tmp_path / "old.epJSON").write_text(json.dumps({"Version": {"Version 1": {"version_identifier": "9.5"}},
                                                     "Zone": {"Z": {}}, "Building": {"B": {}}}))
    with pytest.raises(BuildingConfigError, match="for EnergyPlus 9.5, the engine runs 25.2"):
        Building.from_config({"model": "old.epJSON", "zones": ["Z"], "observed_zone": "Z"}, base_dir=tmp_path)


def test_a_name_only_energyplus_knows_ends_in_one_line(model_file, capsys, tmp_path, monkeypatch):
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # the failed runs' kept folders go there
    path = write_config(model_file.parent, "badvar.json",
                        power={"variable": "Facility Total HVAC Electricity Demand Rat", "key": "Whole Building"})
    with pytest.raises(EnergyPlusNameError, match="no variable 'Facility Total HVAC Electricity Demand Rat'"):
        env = BuildingEnv(building=str(path), episode_days=1, start_day=1)
        try:
            env.reset(seed=0)
        finally:
            env.close()
    assert main(["simulate", "--building", str(path), "--days", "1", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"--building {path}: EnergyPlus has no variable" in err and len(err.strip().splitlines()) == 1
    out = model_file.parent / "train-badvar"
    assert main(["train", "--algo", "vanilla", "--timesteps", "24", "--episode-days", "1", "--n-envs", "1",
                 "--eval-every", "0", "--checkpoint-every", "0", "--building", str(path), "--out", str(out),
                 "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"--building {path}: EnergyPlus has no variable" in err and len(err.strip().splitlines()) == 1


def test_runs_record_the_config_and_the_model_hash(model_file):
    path = write_config(model_file.parent, "record.json")
    cfg = TrainConfig(algo="vanilla", timesteps=10, building=str(path))
    d = cfg.to_dict()
    assert d["building"] == str(path) and d["model_sha256"] == sha256_file(model_file)
    assert d["building_config"] == json.loads(path.read_text())
    assert TrainConfig.from_dict(d).to_dict() == d  # a resumed run reads back the same config
    from evaluation.runner import _building_record

    assert _building_record(str(path)) == {"building": str(path), "model_sha256": sha256_file(model_file),
                                           "building_config": d["building_config"]}
    assert "building_config" not in _building_record("5zone")  # built-in manifests are unchanged
    with pytest.raises(ValueError, match="restore the model file the run was made with"):
        building_of_record(str(path), "0" * 64)
    changed = dict(d, building_config={**d["building_config"], "zones": ["SPACE1-1"]})
    with pytest.raises(ValueError, match="the config file changed since the run was made"):
        TrainConfig.from_dict(changed)
    with pytest.raises(ValueError, match="made from a dict"):
        TrainConfig(algo="vanilla", timesteps=10,
                    building=get_building(Building.from_config(json.loads(path.read_text()),
                                                               base_dir=model_file.parent)))


def test_the_how_tos_worked_example_runs(tmp_path, monkeypatch, capsys):
    import re
    import shlex
    from pathlib import Path

    page = (Path(__file__).resolve().parents[1] / "docs" / "howto-building.md").read_text()
    section = page[page.index("## A building of your own"):]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    commands = [line for block in re.findall(r"```console\n(.*?)```", section, flags=re.S)
                for line in block.splitlines() if line.strip()]
    assert len(blocks) == 2 and commands == ["python -m training simulate --building my-building/config.json --days 1"]
    monkeypatch.chdir(tmp_path)
    exec(blocks[0], {})  # noqa: S102 - the page's own example: writes my-building/
    for line in commands:
        assert main([*shlex.split(line)[3:], "--quiet"]) == 0
    assert "building: my-5zone (" in capsys.readouterr().out
    namespace: dict = {}
    exec(blocks[1], namespace)  # noqa: S102
    assert namespace["info"]["building"] == str(tmp_path / "my-building" / "config.json")
