"""Baseline controllers, the simulate CLI and SubprocVecEnv compatibility."""
import numpy as np
import pytest

from training.cli import daily_summary, main
from training.env.controllers import RandomController, RuleBasedController, make_controller
from training.env.building_env import OBSERVATION_NAMES, Setpoints, action_to_setpoints, setpoints_to_action

M, D, OCC = (OBSERVATION_NAMES.index(n) for n in ("month", "day", "occupants"))


def obs(month, day, occupants):
    o = np.zeros(20, dtype=np.float32)
    o[M], o[D], o[OCC] = month, day, occupants
    return o


def test_rbc_rules():
    rbc = make_controller("rbc")
    assert rbc.name == "rbc" and isinstance(rbc, RuleBasedController)
    assert rbc.act(obs(7, 15, 10)) == Setpoints(26.0, 29.0)
    assert rbc.act(obs(6, 1, 10)) == (26.0, 29.0) and rbc.act(obs(9, 30, 3)) == (26.0, 29.0)
    assert rbc.act(obs(5, 31, 10)) == (20.0, 23.5) and rbc.act(obs(10, 1, 10)) == (20.0, 23.5)
    assert rbc.act(obs(7, 15, 0)) == (0.0, 50.0) and rbc.act(obs(1, 15, 0)) == (0.0, 50.0)  # empty: HVAC off
    # raw setpoints, not squeezed into the agent's ranges (heating 26 > the agent's 22.5)
    assert isinstance(rbc.act(obs(7, 15, 10)), Setpoints)
    assert action_to_setpoints(setpoints_to_action(26.0, 29.0)) != (26.0, 29.0)


def test_random_controller_ranges_and_seed():
    a = make_controller("random", seed=3)
    b = RandomController(seed=3)
    acts = np.array([a.act(obs(1, 1, 0)) for _ in range(500)])
    assert np.array_equal(acts, np.array([b.act(obs(1, 1, 0)) for _ in range(500)]))
    assert acts.min() >= -1 and acts.max() <= 1 and acts.std(axis=0).min() > 0.4
    sp = np.array([action_to_setpoints(x) for x in acts])
    assert sp[:, 0].min() >= 15 and sp[:, 0].max() <= 22.5 and sp[:, 1].min() >= 22.5 and sp[:, 1].max() <= 30
    with pytest.raises(ValueError, match="unknown controller"):
        make_controller("pid")


@pytest.mark.energyplus
def test_simulate_cli_prints_a_daily_summary(capsys):
    assert main(["simulate", "--controller", "rbc", "--scenario", "phi0", "--days", "2",
                 "--start-day", "2", "--quiet"]) == 0
    out = capsys.readouterr().out
    lines = out.strip().splitlines()
    assert lines[0].startswith("building: 5ZoneAutoDXVAV (5zone;")
    assert lines[1].split()[:5] == ["month", "day", "energy_kwh", "violation_hours", "ppd_mean_occupied"]
    assert lines[2].split()[:2] == ["1", "2"] and lines[3].split()[:2] == ["1", "3"]
    assert "rbc on phi0: 48 h" in out and "comfort violation time" in out
    assert main(["simulate", "--controller", "random", "--days", "1", "--building", "small_office",
                 "--quiet"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("building: ASHRAE901_OfficeSmall_STD2019_Denver (small_office;")
    assert "random on phi0: 24 h" in out
    with pytest.raises(SystemExit) as exit_:
        main(["simulate", "--scenario", "no_such_scenario", "--days", "1", "--quiet"])
    assert exit_.value.code == 2 and "no scenario" in capsys.readouterr().err  # one line, exit 2


def test_daily_summary_sums_energy_per_day():
    import pandas as pd

    steps = pd.DataFrame({"month": [1] * 3 + [1] * 2, "day": [1, 1, 1, 2, 2], "power_w": [1000.0, 2000, 0, 500, 500],
                          "comfort_violation": [True, False, False, True, True], "ppd": [30, 10, 50, 25, 25],
                          "occupants": [5, 5, 0, 1, 1], "outdoor_temp": [1, 2, 3, 4, 5],
                          "reward": [-1, -1, -1, -2, -2]})
    table = daily_summary(steps)
    assert table["energy_kwh"].tolist() == [3.0, 1.0]
    assert table["violation_hours"].tolist() == [1, 2]
    assert table["ppd_mean_occupied"].tolist() == [20.0, 25.0]


def _make_env(seed):
    def factory():
        from training.env.building_env import BuildingEnv

        return BuildingEnv(episode_days=1, start_day=30 + seed)
    return factory


@pytest.mark.energyplus
def test_subproc_vec_env_runs_episodes_in_parallel_processes():
    from stable_baselines3.common.vec_env import SubprocVecEnv

    venv = SubprocVecEnv([_make_env(0), _make_env(1)])
    try:
        venv.seed(7)
        first = venv.reset()
        assert first.shape == (2, 20)
        done_at = []
        for k in range(26):  # one 24-step episode each, then SB3's auto-reset into the next
            obs, rewards, dones, infos = venv.step(np.zeros((2, 2), dtype=np.float32))
            assert np.isfinite(rewards).all() and all("power_w" in i for i in infos)
            for i in np.flatnonzero(dones):
                done_at.append(k)
                assert infos[i]["TimeLimit.truncated"] and infos[i]["terminal_observation"].shape == (20,)
                assert obs[i][2] == 23  # the auto-reset observation: 23:00 the day before
        assert done_at == [23, 23]
        assert obs.shape == (2, 20) and (obs[:, 2] == 1).all()  # well into the second episodes
    finally:
        venv.close()


def test_the_originals_rbc_goes_through_sinergym_213s_action_transform():
    from training.env.controllers import sinergym_213_setpoints

    rbc = make_controller("rbc-sinergym2.1.3")
    assert rbc.name == "rbc-sinergym2.1.3" and rbc.unoccupied == "sinergym-2.1.3"
    # at night the (0, 50) band: 0 lies in [-1, 1] and is read as a normalised action
    assert rbc.act(obs(1, 15, 0)) == Setpoints(18.75, 50.0)
    assert rbc.act(obs(7, 15, 0)) == (18.75, 50.0)
    # occupied setpoints lie outside [-1, 1]: sent as they are, as by the default RBC
    assert rbc.act(obs(7, 15, 10)) == (26.0, 29.0) and rbc.act(obs(1, 15, 10)) == (20.0, 23.5)
    assert sinergym_213_setpoints(-1.0, 1.0) == (15.0, 30.0)
    assert sinergym_213_setpoints(0.5, -0.5) == (20.625, 24.375)
    assert sinergym_213_setpoints(1.01, -1.01) == (1.01, -1.01)
    with pytest.raises(ValueError, match="unoccupied"):
        RuleBasedController(unoccupied="on")
