"""Long runs of BuildingEnv on EnergyPlus: full years, extreme levels, memory per episode (slow)."""
import resource
import time

import pytest

from training.env.controllers import make_controller
from training.env.building_env import BuildingEnv

# A full year at 15 min takes a few minutes on two loaded cores.
pytestmark = [pytest.mark.slow, pytest.mark.energyplus, pytest.mark.timeout(1800)]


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


#: Full-year HVAC electricity of the RBC on the base weather, kWh, per building key, from
#: measured runs with a +-25 % band: the Small Office (511 m2 in Tucson: 15,377 kWh at 1 h and
#: 15,945 kWh at 15 min), the 2.1.3 5Zone (463.6 m2: 48,742 kWh at 1 h, 49,799 kWh at 15 min) and
#: the 3.5.1 5Zone (its outdoor air cut: ~14,600 kWh at 1 h). A new building needs its own entry.
RBC_YEAR_KWH = {"small_office": (11_500, 19_500), "5zone": (36_550, 60_950),
                "5zone-sinergym3.5.1": (10_950, 18_250)}


@pytest.fixture(scope="module")
def rbc_years(tmp_path_factory):
    out = {}
    for tph in (1, 4):
        root = tmp_path_factory.mktemp(f"year{tph}")
        env = BuildingEnv(timesteps_per_hour=tph, run_root=root)
        steps, kwh, violations, wall = run_year(env, make_controller("rbc"), seed=0)
        env.close()
        print(f"\nfull year at {tph} step(s)/h: {wall:.1f} s, {kwh:.0f} kWh HVAC, {violations} violation hours")
        out[tph] = (steps, kwh, violations, root)
    return out


@pytest.mark.parametrize("tph", [1, 4])
def test_full_year_with_the_rbc(rbc_years, tph):
    from training.env.building import DEFAULT_BUILDING

    steps, kwh, violations, root = rbc_years[tph]
    assert steps == 8760
    assert DEFAULT_BUILDING in RBC_YEAR_KWH, f"no measured full-year energy for {DEFAULT_BUILDING} yet"
    low, high = RBC_YEAR_KWH[DEFAULT_BUILDING]
    assert low < kwh < high
    assert 0 < violations < 8760
    assert not any(root.iterdir())


#: Largest relative change of the RBC's violation hours between 1 h and 15 min, per building:
#: measured 2.6 % on the small office, 11.6 % on the 2.1.3 5Zone (1,012 h at 1 h, 1,129 h at 15
#: min) and 19.4 % on the 3.5.1 5Zone (1,147 h, 1,370 h: SPACE1-1 sits near the PPD threshold all
#: summer under the RBC's 26/29 degC band).
FIDELITY_VIOLATION_TOLERANCE = {"small_office": 0.15, "5zone": 0.30, "5zone-sinergym3.5.1": 0.30}


def test_the_two_fidelities_agree_on_a_year(rbc_years):
    """Same building, weather and controller: sub-hourly simulation changes energy by a few per
    cent (3.7 % on the small office, 4.7 % on the 5Zone) and comfort by tens of per cent at
    most, not by a factor."""
    from training.env.building import DEFAULT_BUILDING

    (_, kwh1, viol1, _), (_, kwh4, viol4, _) = rbc_years[1], rbc_years[4]
    assert abs(kwh4 - kwh1) / kwh1 < 0.10
    assert abs(viol4 - viol1) / viol1 < FIDELITY_VIOLATION_TOLERANCE[DEFAULT_BUILDING]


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
