"""The reproduction's settings per run: building by model hash, normalisation, clipping; old runs keep theirs."""
import json
from pathlib import Path

import numpy as np
import pytest

from training.env.building import SINERGYM_213_MODEL, SINERGYM_351_BUILDING, SINERGYM_MODEL_SHA256
from training.env.building_env import OBSERVATION_NAMES
from training.env.normalization import (SINERGYM_213_RANGES, ObservationNormalizer, build_normalizer)
from training.runs.train_run import TrainConfig

REPO = Path(__file__).resolve().parents[1]
ZOO_RUN = REPO / "runs" / "zoo" / "vanilla-s0"


def test_new_runs_record_the_2_1_3_model_its_normalisation_and_clipping():
    cfg = TrainConfig(algo="vanilla", timesteps=10)
    d = cfg.to_dict()
    assert (d["building"], d["model_sha256"]) == ("5zone", SINERGYM_213_MODEL.sha256)
    assert (d["normalization"], d["weather_clipping"]) == ("sinergym-2.1.3", "epw-ranges")
    assert TrainConfig.from_dict(d).to_dict() == d
    with pytest.raises(ValueError, match="model sha256"):
        TrainConfig(algo="vanilla", timesteps=10, model_sha256="0" * 64)
    with pytest.raises(ValueError, match="--normalization"):
        TrainConfig(algo="vanilla", timesteps=10, normalization="zscore")


def test_a_committed_run_without_a_model_hash_stays_on_the_3_5_1_building():
    config = json.loads((ZOO_RUN / "run.json").read_text())["config"]
    assert config["building"] == "5zone" and "model_sha256" not in config
    cfg = TrainConfig.from_dict(config)
    assert (cfg.building, cfg.model_sha256) == (SINERGYM_351_BUILDING, SINERGYM_MODEL_SHA256)
    assert (cfg.normalization, cfg.weather_clipping) == ("weatherfit", "bounds-table")
    # the normaliser it recorded is the one today's "weatherfit" normalisation builds
    recorded = ObservationNormalizer.from_dict(json.loads((ZOO_RUN / "run.json").read_text())["normalizer"])
    today = build_normalizer(OBSERVATION_NAMES, ranges={"occupants": (0.0, 11.0)}, normalization="weatherfit")
    assert np.array_equal(recorded.low, today.low) and np.array_equal(recorded.high, today.high)
    assert recorded.fixed is None and "fixed" not in recorded.to_dict()


def test_sinergym_213_normalisation_fixes_the_year_in_place_of_the_day_of_week():
    n = build_normalizer(OBSERVATION_NAMES, normalization="sinergym-2.1.3")
    i = OBSERVATION_NAMES.index("day_of_week")
    raw = np.zeros(20)
    for dow in (1, 4, 7):
        raw[i] = dow
        assert n.normalize(raw)[i] == pytest.approx(1990 / 2021)  # year 1991 on [1, 2022]
        assert n.normalize_entry(i, dow) == pytest.approx(1990 / 2021)
    for name, (lo, hi) in SINERGYM_213_RANGES.items():
        k = OBSERVATION_NAMES.index(name)
        assert (n.low[k], n.high[k]) == (lo, hi)
    assert n.high[OBSERVATION_NAMES.index("hvac_power")] == pytest.approx(32595.57259261767)
    back = ObservationNormalizer.from_dict(json.loads(json.dumps(n.to_dict())))
    raw = np.linspace(0, 1000, 20)
    assert np.array_equal(back.normalize(raw), n.normalize(raw))
    # the weather entries stay the bounds table (phi = 0 and 1 are the level bounds)
    assert n.low[n.weather_index[0]] == -31.05 and n.high[n.weather_index[0]] == 60.7


def test_evaluation_and_status_read_an_old_run_as_the_3_5_1_building(tmp_path):
    from evaluation.agents import resolve_agent
    from evaluation.cli import default_building
    from evaluation.manifest import manifest_building
    from training.runs.sweep import sweep_status

    agent = resolve_agent(str(ZOO_RUN))
    assert agent.building == SINERGYM_351_BUILDING
    assert default_building([agent], tmp_path / "new") == SINERGYM_351_BUILDING
    rbc = resolve_agent("rbc")
    assert rbc.building is None and default_building([rbc], tmp_path / "new") == "5zone"
    zoo_manifest = json.loads((REPO / "results" / "zoo" / "manifest.json").read_text())
    assert manifest_building(zoo_manifest) == SINERGYM_351_BUILDING
    assert default_building([rbc], REPO / "results" / "zoo") == SINERGYM_351_BUILDING
    assert manifest_building({"settings": {"building": "5zone", "model_sha256": SINERGYM_213_MODEL.sha256}}) == "5zone"
    status = sweep_status(REPO / "runs" / "zoo")
    assert set(status["building"]) == {SINERGYM_351_BUILDING}
    with pytest.raises(ValueError, match="different buildings"):
        from dataclasses import replace

        default_building([agent, replace(agent, name="x", building="5zone")], tmp_path)


#: The original code's own offline evaluation, phi0 mean reward per hour (issue 28: the mean of
#: the 15 phi0 rows of each baseline in its checkpoints/comparisons/extreme_1_117_results.pkl).
ORIGINAL_OFFLINE = {"rbc": -0.4987, "random": -0.5324}


def _year(controller: str, building: str = "5zone") -> float:
    from training.cli import run_episode
    from training.env.building_env import BuildingEnv
    from training.env.controllers import make_controller
    from weatherfit.scenarios import get_scenario

    phi0 = get_scenario("phi0")
    env = BuildingEnv(weather_path=phi0.weather, config=phi0.config, episode_days=365, start_day=1,
                      building=building)
    try:
        steps = run_episode(env, make_controller(controller, seed=0), 0, quiet=True)
    finally:
        env.close()
    return float(steps["reward"].mean())


@pytest.mark.slow
@pytest.mark.energyplus
@pytest.mark.timeout(1200)
def test_full_year_phi0_baselines_are_within_3_percent_of_the_originals_offline_values():
    for controller, original in ORIGINAL_OFFLINE.items():
        ours = _year(controller)
        assert abs(ours / original - 1) < 0.03, (controller, ours, original)
    # the 3.5.1 building is unchanged (docs/environment.md, results/zoo's rbc and random rows)
    assert _year("rbc", SINERGYM_351_BUILDING) == pytest.approx(-0.337642, abs=5e-6)
    assert _year("random", SINERGYM_351_BUILDING) == pytest.approx(-0.241582, abs=5e-6)


@pytest.mark.slow
@pytest.mark.energyplus
@pytest.mark.timeout(1200)
def test_a_committed_zoo_episode_reruns_through_the_evaluation_cli(tmp_path):
    """results/zoo's vanilla-s0 phi0 1 h seed-0 episode, rerun from its run folder alone."""
    import subprocess
    import sys

    import pandas as pd
    from process_helpers import repo_env

    committed = pd.read_parquet(REPO / "results" / "zoo" / "episodes.parquet")
    row = committed[(committed.agent == "vanilla-s0") & (committed.scenario == "phi0") & (committed.fidelity == "1h")
                    & (committed.eval_seed == 0) & (committed.actions == "deterministic")].iloc[0]
    out = tmp_path / "rerun"
    subprocess.run([sys.executable, "-m", "evaluation", "run", "--agents", str(ZOO_RUN), "--scenarios", "phi0",
                    "--fidelity", "1h", "--seeds", "0", "--out", str(out), "--quiet"],
                   check=True, env=repo_env(), timeout=1100)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["settings"]["building"] == SINERGYM_351_BUILDING  # chosen by the run's run.json
    assert manifest["settings"]["model_sha256"] == SINERGYM_MODEL_SHA256
    (episode,) = list((out / "episodes").glob("*.parquet"))
    again = pd.read_parquet(episode).iloc[0]
    assert again["status"] == "ok" and again["key"] == row["key"]
    # Today's code (main's too, measured) gives a sum 1.1e-3 off the committed -1128.7598
    # (1e-6 relative); the building and weather are the same: the cause was not traced.
    assert again["reward_sum"] == pytest.approx(row["reward_sum"], rel=1e-5)
    assert again["energy_kwh"] == pytest.approx(row["energy_kwh"], rel=1e-5)
