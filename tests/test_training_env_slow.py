"""Long runs of BuildingEnv on EnergyPlus: full years, extreme levels, memory per episode (slow)."""
import resource
import time

import numpy as np
import pytest

from training.controllers import make_controller
from training.env import BuildingEnv

pytestmark = [pytest.mark.slow, pytest.mark.energyplus]


def run_year(env, controller, **reset):
    obs, info = env.reset(**reset)
    controller.reset()
    t0, steps, power, violations = time.perf_counter(), 0, 0.0, 0
    while True:
        obs, reward, terminated, truncated, step_info = env.step(controller.act(obs))
        steps += 1
        power += step_info["power_w"]
        violations += step_info["comfort_violation"]
        if terminated or truncated:
            return steps, power / 1000.0, violations, time.perf_counter() - t0


@pytest.mark.parametrize("tph", [1, 4])
def test_full_year_with_the_rbc(tmp_path, tph):
    env = BuildingEnv(timesteps_per_hour=tph, run_root=tmp_path)
    steps, kwh, violations, wall = run_year(env, make_controller("rbc"), seed=0)
    env.close()
    print(f"\nfull year at {tph} step(s)/h: {wall:.1f} s, {kwh:.0f} kWh HVAC, {violations} violation hours")
    assert steps == 8760
    assert 5_000 < kwh < 60_000  # a 464 m2 office in Tucson (the 5Zone: ~14,600 kWh)
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("tph", [1, 4])
@pytest.mark.parametrize("level", [[1.0, 0.0, 0.5, 1.0, 0.0], [0.0, 1.0, 0.5, 0.0, 1.0],
                                   [0.8, 0.1, 0.5, 1.0, 0.0], [0.6, 1.0, 0.5, 1.0, 1.0]])
def test_extreme_levels_run_a_full_year_under_random_setpoints(tmp_path, tph, level):
    env = BuildingEnv(timesteps_per_hour=tph, run_root=tmp_path)
    steps, *_ = run_year(env, make_controller("random", seed=1), seed=0, options={"level": level})
    env.close()
    assert steps == 8760


def test_memory_per_episode_stays_small(tmp_path):
    env = BuildingEnv(episode_days=1, start_day=100, run_root=tmp_path)
    controller = make_controller("random", seed=0)

    def rss_mb():
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

    for _ in range(5):  # warm up allocators and caches
        run_year(env, controller, seed=0)
    before = rss_mb()
    n = 30
    for k in range(n):
        run_year(env, controller, seed=k)
    env.close()
    growth = (rss_mb() - before) / n
    print(f"\npeak RSS growth per episode: {growth:.2f} MB")
    assert growth < 3.0
