"""The Gymnasium ids: registered by `import weatherfit` (either import order) or `import training`,
made by one factory whose variants combine with make's keywords, and listed in the docs."""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


def _fresh(code: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120,
                          cwd=REPO)


@pytest.mark.parametrize("imports", ["import weatherfit, gymnasium as gym", "import gymnasium as gym, weatherfit",
                                     "import gymnasium as gym, training"])
def test_a_fresh_interpreter_makes_the_env_after_one_import(imports):
    code = (f"{imports}\n"
            "e = gym.make('weatherfit/Building-v0', episode_days=2)\n"
            "u = e.unwrapped\n"
            "print(type(u).__module__, type(u).__name__, u.episode_days, e.spec.id)\n")
    proc = _fresh(code)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["training.env.building_env", "BuildingEnv", "2", "weatherfit/Building-v0"]


def test_gymnasiums_module_form_needs_no_import_and_weatherfit_stays_cheap():
    proc = _fresh("import sys, gymnasium as gym\n"
                  "e = gym.make('weatherfit:weatherfit/Building-15min-v0')\n"
                  "print(e.unwrapped.timesteps_per_hour)\n")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["4"]
    # Importing weatherfit alone imports neither Gymnasium nor training.
    proc = _fresh("import sys, weatherfit; print('gymnasium' in sys.modules, 'training' in sys.modules)")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["False", "False"]


def test_without_any_import_gymnasium_names_the_missing_namespace():
    # Gymnasium >= 1.0 reads no entry points: this is why the docs say `import weatherfit`.
    proc = _fresh("import gymnasium as gym; gym.make('weatherfit/Building-v0')")
    assert proc.returncode != 0 and "NamespaceNotFound" in proc.stderr


def test_every_variant_makes_the_env_its_table_describes():
    import training  # noqa: F401 - registers
    from training.env.building_env import BuildingEnv
    from training.env.normalization import NormalizeObservation
    from training.env.registration import VARIANTS

    expected = {
        "weatherfit/Building-v0": {},
        "weatherfit/Building-15min-v0": {"timesteps_per_hour": 4},
        "weatherfit/Building-week-v0": {"episode_days": 7},
        "weatherfit/Building-normalized-v0": {"normalize": True},
        "weatherfit/Building-5zone-v0": {"building": "5zone"},
        "weatherfit/Building-small_office-v0": {"building": "small_office"},
    }
    ids = [v.id for v in VARIANTS]
    assert len(ids) == len(set(ids))
    for v in VARIANTS:
        assert gym.registry[v.id].kwargs == v.kwargs
        if v.id in expected:
            assert v.kwargs == expected[v.id]
        env = gym.make(v.id)
        try:
            u = env.unwrapped
            assert isinstance(u, BuildingEnv)
            assert u.timesteps_per_hour == v.kwargs.get("timesteps_per_hour", 1)
            assert u.episode_days == v.kwargs.get("episode_days")
            wrapped = any(isinstance(w, NormalizeObservation) for w in _chain(env))
            assert wrapped == v.kwargs.get("normalize", False)
            if wrapped:
                assert env.observation_space == gym.spaces.Box(0.0, 1.0, (20,), np.float32)
        finally:
            env.close()


def _chain(env):
    while True:
        yield env
        if not hasattr(env, "env"):
            return
        env = env.env


def test_scenario_ids_cover_the_extremes_and_set_their_configuration():
    from training.env.registration import REGISTERED_SCENARIOS
    from weatherfit.scenarios import get_scenario

    names = [s["name"] for s in json.loads((REPO / "data/scenarios/extreme.json").read_text())["scenarios"]]
    assert sorted(REGISTERED_SCENARIOS) == sorted(names)
    import training  # noqa: F401

    for name in names:
        env = gym.make(f"weatherfit/Building-{name}-v0")
        np.testing.assert_array_equal(env.unwrapped.config, get_scenario(name).config)
        env.close()
    # make's keywords combine with the variant's; any scenario (a us120 station) by keyword.
    env = gym.make("weatherfit/Building-drought-v0", episode_days=3, normalize=True)
    assert env.unwrapped.episode_days == 3 and env.observation_space.high.max() == 1.0
    env.close()
    stem = json.loads((REPO / "data/us_tmy3_ou/configurations.json").read_text())["stations"][0]
    env = gym.make("weatherfit/Building-v0", scenario=stem)
    np.testing.assert_array_equal(env.unwrapped.config, get_scenario(stem).config)
    env.close()


def test_an_unknown_scenario_is_one_line_naming_it():
    import training  # noqa: F401

    with pytest.raises(ValueError, match="no scenario 'nowhere'") as info:
        gym.make("weatherfit/Building-v0", scenario="nowhere")
    assert "\n" not in str(info.value)


def test_the_docs_list_every_registered_id():
    from training.env.registration import VARIANTS

    text = (REPO / "docs/own-agent.md").read_text()
    listed = set(re.findall(r"`(weatherfit/Building-[\w.-]+)`", text))
    assert listed >= {v.id for v in VARIANTS}, sorted({v.id for v in VARIANTS} - listed)
