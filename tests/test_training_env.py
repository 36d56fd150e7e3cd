"""BuildingEnv on the real EnergyPlus engine (short windows)."""
import numpy as np
import pandas as pd
import pytest

from training.env import building_env as env_module
from training.env.controllers import RandomController, RuleBasedController
from training.env.building_env import (OBSERVATION_NAMES, OBSERVATION_UNITS, BuildingEnv, EnergyPlusError, Setpoints,
                                       action_to_setpoints, setpoints_to_action)
from training.env.simulation import Sensor, Simulation
from weatherfit.epw import read_epw

pytestmark = pytest.mark.energyplus


def make_env(tmp_path, **kw):
    kw.setdefault("episode_days", 1)
    kw.setdefault("start_day", 20)
    return BuildingEnv(run_root=tmp_path, **kw)


def run(env, action, seed=0, options=None):
    obs, info = env.reset(seed=seed, options=options)
    rows, observations = [], [obs]
    while True:
        obs, reward, terminated, truncated, step_info = env.step(action)
        observations.append(obs)
        rows.append({**step_info, "reward": reward, "terminated": terminated, "truncated": truncated})
        if terminated or truncated:
            return np.array(observations), pd.DataFrame(rows), info


def test_action_mapping():
    assert action_to_setpoints([-1, -1]) == (15.0, 22.5)
    assert action_to_setpoints([1, 1]) == (22.5, 30.0)
    np.testing.assert_allclose(action_to_setpoints(setpoints_to_action(21.0, 24.0)), (21.0, 24.0), atol=1e-5)
    assert action_to_setpoints([5, -5]) == (22.5, 22.5)  # clipped into the space, heating <= cooling


@pytest.mark.parametrize("building, peak_occupants", [("5zone", 11), ("small_office", 20)])
def test_observations_named_in_range_and_episode_truncates(tmp_path, building, peak_occupants):
    env = make_env(tmp_path, episode_days=2, building=building)
    assert len(env.observation_names) == len(env.observation_units) == 20 == env.observation_space.shape[0]
    assert env.observation_names == OBSERVATION_NAMES and env.observation_units == OBSERVATION_UNITS
    obs, steps, info = run(env, setpoints_to_action(21, 24))
    env.close()
    assert len(steps) == 48 == env.episode_steps
    assert steps["truncated"].iloc[-1] and not steps["truncated"].iloc[:-1].any()
    assert not steps["terminated"].any()
    assert all(env.observation_space.contains(o) for o in obs)
    named = pd.DataFrame(obs[1:], columns=OBSERVATION_NAMES)
    assert (named["month"] == 1).all() and set(named["day"]) == {20, 21}
    assert list(named["hour"][:24]) == list(range(24))
    assert (named["occupants"].max() >= peak_occupants) and (named["occupants"].min() == 0)
    assert named["ppd"].between(5, 100).all()  # Fanger PPD is at least 5 %
    assert named["clothing"].between(0.4, 1.1).all()
    assert (named["heating_setpoint"].round(3) == 21).all() and (named["cooling_setpoint"].round(3) == 24).all()
    assert named["zone_temp"].between(15, 30).all()
    assert (named["hvac_power"] > 0).any()
    np.testing.assert_allclose(steps["energy_term"] + steps["comfort_term"], steps["reward"])
    np.testing.assert_allclose(named["hvac_power"], steps["power_w"], rtol=1e-5)
    for key in ("power_w", "ppd", "occupants", "energy_term", "comfort_term", "comfort_violation", "month",
                "day", "hour", "heating_setpoint", "cooling_setpoint", "zone_temp", "outdoor_temp"):
        assert key in steps.columns
    viol = (steps["occupants"] > 0) & (steps["ppd"] > 20)
    assert (steps["comfort_violation"] == viol).all()
    assert set(info) >= {"level", "config", "seed", "start_day", "run_dir"} and info["building"] == building
    assert np.asarray(info["config"]).shape == (5, 3)
    # the reset observation is dated the hour before the episode
    assert tuple(obs[0][:3]) == (1, 19, 23)
    # successful run folders are removed
    assert not any(tmp_path.iterdir())


def test_heating_in_a_cold_week_costs_energy_and_buys_comfort(tmp_path):
    env = make_env(tmp_path, episode_days=7, start_day=1)
    cold = {"level": [0.25, 0.3, 0.5, 0.1, 0.2]}  # about -1.5 degC mean dry-bulb, down to -22
    warm_obs, warm, _ = run(env, setpoints_to_action(21, 24), seed=4, options=cold)
    off_obs, off, _ = run(env, setpoints_to_action(15, 30), seed=4, options=cold)
    env.close()
    assert warm["outdoor_temp"].mean() < 5
    assert warm["power_w"].sum() > 1.2 * off["power_w"].sum()
    occupied = warm["occupants"] > 0
    assert warm.loc[occupied, "ppd"].mean() < off.loc[occupied, "ppd"].mean()
    # the well-insulated office stays warm from internal gains; heating lifts its coldest hours
    assert warm.loc[occupied, "zone_temp"].quantile(0.05) > off.loc[occupied, "zone_temp"].quantile(0.05) + 0.5
    np.testing.assert_allclose(warm["outdoor_temp"], off["outdoor_temp"])  # same weather (same seed)


def test_ou_weather_reaches_energyplus(tmp_path):
    env = make_env(tmp_path, episode_days=2, start_day=100, keep_run_dir=True)
    obs, steps, info = run(env, setpoints_to_action(20, 25), seed=11)
    env.close()
    df, _ = read_epw(tmp_path / info["run_dir"].split("/")[-1] / "weather.epw")
    base, _ = read_epw(info["weather_path"])
    start = (100 - 1) * 24
    # EnergyPlus interpolates hourly weather within the hour; at 1 step/h the value at the
    # end of hour k is the file's row k.
    rows = slice(start, start + 48)
    np.testing.assert_allclose(steps["outdoor_temp"], df["temp_air"].to_numpy()[rows], atol=0.051)
    np.testing.assert_allclose(obs[1:, 5], df["relative_humidity"].to_numpy()[rows], atol=0.51)
    assert np.abs(df["temp_air"].to_numpy()[rows] - base["temp_air"].to_numpy()[rows]).max() > 1.0


def test_fifteen_minutes_holds_actions_and_aggregates_rewards(tmp_path):
    env = make_env(tmp_path, timesteps_per_hour=4)
    obs, info = env.reset(seed=2)
    actions = [setpoints_to_action(h, c) for h, c in ((21, 24), (18, 27), (22, 23))] * 4
    for a in actions:
        obs, reward, term, trunc, step_info = env.step(a)
        h, c = action_to_setpoints(a)
        np.testing.assert_allclose(env.substeps["heating_setpoint"], h, atol=1e-4)
        np.testing.assert_allclose(env.substeps["cooling_setpoint"], c, atol=1e-4)
        assert len(env.substeps["reward"]) == 4
        assert reward == pytest.approx(env.substeps["reward"].mean())
        assert step_info["power_w"] == pytest.approx(env.substeps["power_w"].mean())
    env.close()
    last = make_env(tmp_path, timesteps_per_hour=4, reward_aggregation="last")
    last.reset(seed=2)
    for a in actions:
        _, reward, *_ = last.step(a)
        assert reward == pytest.approx(last.substeps["reward"][-1])
    last.close()


def test_heating_above_cooling_is_clamped(tmp_path):
    env = make_env(tmp_path, raw_setpoints=True)
    env.reset(seed=0)
    for _ in range(24):
        obs, reward, term, trunc, info = env.step(np.array([27.0, 19.0], dtype=np.float32))
    env.close()
    assert trunc
    assert info["heating_setpoint"] == info["cooling_setpoint"] == 19.0
    assert obs[OBSERVATION_NAMES.index("heating_setpoint")] <= obs[OBSERVATION_NAMES.index("cooling_setpoint")]


def test_broken_model_raises_with_the_err_excerpt_and_keeps_the_folder(tmp_path, monkeypatch):
    real = env_module.prepare_model

    def broken(*args, **kwargs):
        model = real(*args, **kwargs)
        # (a People object with a missing schedule segfaults EnergyPlus 25.2 itself; this is a
        # clean Severe + termination)
        dual = next(iter(model["ThermostatSetpoint:DualSetpoint"].values()))
        dual["heating_setpoint_temperature_schedule_name"] = "NO_SUCH_SCHEDULE"
        return model

    monkeypatch.setattr(env_module, "prepare_model", broken)
    env = make_env(tmp_path)
    with pytest.raises(EnergyPlusError) as caught:
        env.reset(seed=0)
    err = caught.value
    assert "NO_SUCH_SCHEDULE" in err.err_excerpt and "Severe" in err.err_excerpt
    assert "NO_SUCH_SCHEDULE" in str(err)
    assert err.run_dir is not None and (err.run_dir / "eplus" / "eplusout.err").is_file()
    # the env is usable again once the model is fixed
    monkeypatch.setattr(env_module, "prepare_model", real)
    env.reset(seed=0)
    env.close()


def test_exception_inside_a_callback_surfaces(tmp_path, monkeypatch):
    env = make_env(tmp_path)
    env.reset(seed=0)
    env.step(setpoints_to_action(21, 24))

    def explode(self, state):
        raise ZeroDivisionError("boom in the callback")

    monkeypatch.setattr(Simulation, "_apply", explode)
    with pytest.raises(ZeroDivisionError, match="boom") as caught:
        for _ in range(5):
            env.step(setpoints_to_action(21, 24))
    assert any("EnergyPlus callback" in note for note in caught.value.__notes__)
    monkeypatch.undo()
    # EnergyPlus was stopped and its slot freed: a new episode runs
    run(env, setpoints_to_action(21, 24))
    env.close()


def test_unknown_variable_names_fail_with_the_name(tmp_path, monkeypatch):
    monkeypatch.setattr(env_module, "SITE_VARIABLES",
                        ("Site Outdoor Air Drybulb Temperatur",) + env_module.SITE_VARIABLES[1:])
    env = make_env(tmp_path)
    with pytest.raises(EnergyPlusError, match="Site Outdoor Air Drybulb Temperatur"):
        env.reset(seed=0)
    env.close()


def test_identical_seeds_give_identical_episodes_in_one_process(tmp_path):
    env = make_env(tmp_path)
    a_obs, a, _ = run(env, setpoints_to_action(20, 25), seed=5)
    b_obs, b, _ = run(env, setpoints_to_action(20, 25), seed=6)
    c_obs, c, _ = run(env, setpoints_to_action(20, 25), seed=5)
    env.close()
    other = make_env(tmp_path)
    d_obs, d, _ = run(other, setpoints_to_action(20, 25), seed=5)
    other.close()
    assert np.array_equal(a_obs, c_obs) and np.array_equal(a_obs, d_obs)
    pd.testing.assert_frame_equal(a, c)
    assert not np.array_equal(a_obs, b_obs)


def test_levels_configs_and_the_level_provider(tmp_path):
    calls = []

    def provider():
        calls.append(1)
        return [0.6, 0.2, 0.5, 0.5, 0.1]

    env = make_env(tmp_path, level_provider=provider)
    _, info = env.reset(seed=1)
    assert calls and np.allclose(info["level"], [0.6, 0.2, 0.5, 0.5, 0.1])
    _, info = env.reset(seed=1, options={"level": [0.1, 0.9, 0.5, 0.5, 0.5]})
    assert len(calls) == 1 and np.allclose(info["level"], [0.1, 0.9, 0.5, 0.5, 0.5])
    hot = {"drybulb": (1.0, 15.0, 0.001)}  # Sinergym weather_variability form
    _, info = env.reset(seed=1, options={"config": hot})
    assert info["config"][0, 1] == 15.0 and info["config"][1, 0] == 0.0
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(seed=1, options={"levle": [0.5] * 5})
    env.close()


def test_windows_cross_new_year_and_random_starts_follow_the_seed(tmp_path):
    env = make_env(tmp_path, episode_days=3, start_day=364)
    obs, steps, info = run(env, setpoints_to_action(20, 25))
    env.close()
    assert len(steps) == 72
    assert list(steps.groupby(["month", "day"], sort=False).size().index) == [(12, 30), (12, 31), (1, 1)]
    rnd = BuildingEnv(run_root=tmp_path, episode_days=1)
    starts = []
    for seed in (1, 2, 1):
        _, info = rnd.reset(seed=seed)
        starts.append(info["start_day"])
    rnd.close()
    assert starts[0] == starts[2] and 1 <= starts[0] <= 365
    assert starts[1] != starts[0] and 1 <= starts[1] <= 365  # another seed, another window


def _episode_alone(tmp_path, start_day, seed, actions):
    env = make_env(tmp_path, episode_days=2, start_day=start_day)
    out = [env.reset(seed=seed)[0]]
    rewards = []
    for a in actions:
        obs, reward, *_ = env.step(a)
        out.append(obs)
        rewards.append(reward)
    env.close()
    return np.array(out), np.array(rewards)


def test_simulations_live_together_in_one_process_as_if_alone(tmp_path):
    """Three envs stepped in turn in one process (a DummyVecEnv's rollout) give the very
    readings of each one run alone, and a fourth run started, finished and released in the
    middle leaves them running (it once dropped every registered callback: a crash)."""
    import os

    from training.env import simulation

    starts, seeds = (20, 120, 200), (0, 1, 2)
    actions = [np.random.default_rng(k).uniform(-1, 1, (48, 2)).astype(np.float32) for k in range(3)]
    alone = [_episode_alone(tmp_path, d, s, a) for d, s, a in zip(starts, seeds, actions, strict=True)]

    before = os.sched_getaffinity(0)
    envs = [make_env(tmp_path, episode_days=2, start_day=d) for d in starts]
    obs = [[env.reset(seed=s)[0]] for env, s in zip(envs, seeds, strict=True)]
    rewards = [[], [], []]
    assert len({env._sim.cpu for env in envs}) == 1  # every live run on the agent thread's CPU
    assert os.sched_getaffinity(0) == {envs[0]._sim.cpu}
    for t in range(48):
        if t == 24:
            run(make_env(tmp_path, episode_days=1), setpoints_to_action(20, 25), seed=5)
        for k, env in enumerate(envs):
            o, r, *_ = env.step(actions[k][t])
            obs[k].append(o)
            rewards[k].append(r)
    for k, env in enumerate(envs):
        env.close()
        np.testing.assert_array_equal(np.array(obs[k]), alone[k][0])
        np.testing.assert_array_equal(np.array(rewards[k]), alone[k][1])
    assert os.sched_getaffinity(0) == before  # restored once the last of them was released
    assert not simulation._LIVE and not simulation._PINS
    assert not simulation.engine_stuck()


def test_keep_run_dir(tmp_path):
    env = make_env(tmp_path, keep_run_dir=True)
    _, _, info = run(env, setpoints_to_action(20, 25))
    env.close()
    kept = tmp_path / info["run_dir"].split("/")[-1]
    assert (kept / "weather.epw").is_file() and (kept / "model.epJSON").is_file()
    assert (kept / "eplus" / "eplusout.err").is_file()


def test_each_episode_model_is_the_prepared_model_byte_for_byte(tmp_path):
    """The cached epJSON bytes are what json.dump of the freshly prepared model writes."""
    import json
    from pathlib import Path

    from training.env.building import prepare_model

    env = make_env(tmp_path, keep_run_dir=True, episode_days=2, start_day=None)
    infos = []
    for seed in (0, 1, 0):  # the third reset reuses the first's start day: the cached bytes
        _, info = env.reset(seed=seed)
        infos.append(info)
    env.close()
    assert infos[0]["start_day"] == infos[2]["start_day"] != infos[1]["start_day"]
    assert len(env._model_files) == 2
    for info in infos:
        fresh = prepare_model(env._model_base, design=env._design, site=env._site, timesteps_per_hour=1,
                              start_day=info["start_day"], days=2, building=env.building)
        ref = tmp_path / "ref.epJSON"
        with open(ref, "w") as fh:  # the write path before the cache
            json.dump(fresh, fh)
        written = Path(info["run_dir"]) / "model.epJSON"
        assert written.read_bytes() == ref.read_bytes()
        assert json.loads(written.read_text())["RunPeriod"]["episode"]["begin_day_of_month"] > 0


@pytest.mark.skipif(not hasattr(__import__("os"), "sched_setaffinity"), reason="Linux CPU affinity")
def test_both_threads_share_one_cpu_during_a_run_and_the_agents_cpus_come_back(tmp_path, monkeypatch):
    import os

    before = os.sched_getaffinity(0)
    env = make_env(tmp_path)
    env.reset(seed=0)
    sim = env._sim
    assert sim.cpu in before
    assert os.sched_getaffinity(0) == {sim.cpu} == os.sched_getaffinity(sim._thread.native_id)
    while True:
        *_, terminated, truncated, _ = env.step(setpoints_to_action(20, 25))
        if terminated or truncated:
            break
    assert os.sched_getaffinity(0) == before  # restored when the finished run was released
    env.reset(seed=1)
    env.close()  # and when a run is closed early
    assert os.sched_getaffinity(0) == before
    monkeypatch.setenv("WEATHERFIT_PIN_ENERGYPLUS", "0")
    env = make_env(tmp_path)
    env.reset(seed=0)
    assert env._sim.cpu is None and os.sched_getaffinity(0) == before
    env.close()


def test_gymnasium_check_env(tmp_path):
    from gymnasium.utils.env_checker import check_env

    env = make_env(tmp_path)
    check_env(env, skip_render_check=True)
    env.close()


def test_other_weather_files_and_levels_reach_the_building(tmp_path):
    import pyenergyplus
    from pathlib import Path

    denver = next((Path(pyenergyplus.__file__).parent / "data" / "weather").glob("USA_CO_Denver*.epw"))
    zero = np.tile([0.0, 0.0, 1.0], (5, 1))
    env = make_env(tmp_path, episode_days=2, start_day=15)
    _, tucson, _ = run(env, setpoints_to_action(20, 25), options={"config": zero})
    _, there, info = run(env, setpoints_to_action(20, 25), options={"config": zero, "weather_path": str(denver)})
    assert info["weather_path"] == str(denver)
    den, _ = read_epw(denver)
    np.testing.assert_allclose(there["outdoor_temp"], den["temp_air"].to_numpy()[14 * 24:16 * 24], atol=0.051)
    assert there["outdoor_temp"].mean() < tucson["outdoor_temp"].mean() - 5
    # a hot level: mu moves the dry-bulb towards lo + phi (hi - lo) = 42.35 degC
    _, hot, info = run(env, setpoints_to_action(20, 25), options={"level": [0.8, 0.5, 0.5, 0.5, 0.5]})
    env.close()
    assert info["level"][0] == pytest.approx(0.8)
    assert hot["outdoor_temp"].iloc[24:].mean() > tucson["outdoor_temp"].mean() + 15
    assert hot["power_w"].sum() > tucson["power_w"].sum()


def test_the_rbc_sends_raw_setpoints_that_reach_energyplus_unclamped(tmp_path):
    # a summer weekday and the night around it: occupied hours get 26/29 degC (heating above
    # the agent's 22.5 limit), empty ones (0, 50) degC
    env = make_env(tmp_path, episode_days=2, start_day=190)
    rbc = RuleBasedController()
    obs, _ = env.reset(seed=0)
    seen = []
    for _ in range(env.episode_steps):
        action = rbc.act(obs)
        obs, _, _, truncated, info = env.step(action)
        seen.append((tuple(action), float(obs[OBSERVATION_NAMES.index("heating_setpoint")]),
                     float(obs[OBSERVATION_NAMES.index("cooling_setpoint")])))
    env.close()
    sent = {a for a, _, _ in seen}
    assert sent == {(26.0, 29.0), (0.0, 50.0)}
    for (heating, cooling), read_h, read_c in seen:  # SPACE1-1's thermostat, read back from EnergyPlus
        assert (read_h, read_c) == pytest.approx((heating, cooling), abs=1e-4)


@pytest.mark.parametrize("building", ["5zone-sinergym3.5.1", "5zone"])
def test_rbc_off_leaves_only_the_air_system_running(tmp_path, building):
    # (0, 50) degC: the zones ask for neither heating nor cooling, so the zone reheat coils stay
    # off; the supply fan is always available and the main coils still temper the outdoor air
    # to the supply setpoint, so the HVAC demand is the fan plus those (measured in January:
    # fan alone in 40 % of the hours, in total 9 % of a 23/23.5 degC band's demand).
    main = [Sensor("Fan Electricity Rate", "Supply Fan 1"),
            Sensor("Cooling Coil Electricity Rate", "Main Cooling Coil 1"),
            Sensor("Heating Coil Electricity Rate", "Main heating Coil 1")]
    reheat = [Sensor("Heating Coil Electricity Rate", f"SPACE{k}-1 Zone Coil") for k in range(1, 6)]

    class Probed(BuildingEnv):
        def _probes(self):
            sensors, actuators = super()._probes()
            return sensors[:-1] + main + reheat + sensors[-1:], actuators  # the power stays last

    # 20-21 January for the 3.5.1 model (the weather file's Friday, Saturday); 21-22 for the 2.1.3
    # model (a Monday and Tuesday of 1991, its calendar)
    env = Probed(run_root=tmp_path, episode_days=2, start_day=20 if building != "5zone" else 21, building=building)
    rows = []
    for action in (Setpoints(0.0, 50.0), Setpoints(23.0, 23.5)):
        env.reset(seed=3)
        sim = env._sim  # the env drops it once the episode ends
        first = len(sim.sensors) - 1 - len(main) - len(reheat)
        while True:
            _, _, _, truncated, info = env.step(action)
            buf = sim._buf[-1]
            rows.append({"off": action.heating == 0.0, "power": info["power_w"], "fan": buf[first],
                         "main": buf[first:first + len(main)].sum(),
                         "reheat": buf[first + len(main):first + len(main) + len(reheat)].sum()})
            if truncated:
                break
    env.close()
    df = pd.DataFrame(rows)
    off, on = df[df["off"]], df[~df["off"]]
    assert (off["reheat"] == 0).all() and (on["reheat"] > 100).any()
    np.testing.assert_allclose(df["power"], df["main"] + df["reheat"], rtol=1e-6)  # P = fan + coils
    fan_only, share = (off["power"] == off["fan"]).mean(), off["power"].sum() / on["power"].sum()
    print(f"{building}: fan alone in {fan_only:.0%} of the off hours, off/band demand {share:.1%}")
    if building == "5zone":
        # the 2.1.3 outdoor air (1.0 on weekdays) is tempered by the main coils while "off":
        # measured 22 % of the band's demand on 21-22 January
        assert off["power"].sum() < 0.3 * on["power"].sum()
    else:
        assert (off["power"] == off["fan"]).mean() > 1 / 3
        assert off["power"].sum() < 0.15 * on["power"].sum()


def test_comfort_scopes_zone_and_building(tmp_path):
    # 22 January: a weekday on 1991's calendar (the 2.1.3 model's) and the weather file's
    zone = make_env(tmp_path, start_day=22)
    building = make_env(tmp_path, comfort="building", start_day=22)
    _, z, _ = run(zone, setpoints_to_action(17, 28), seed=1)
    zone.close()
    _, b, _ = run(building, setpoints_to_action(17, 28), seed=1)
    building.close()
    assert len(building.sensed_zones) == 5 and zone.sensed_zones == ("SPACE1-1",)
    occupied = z["occupants"] > 0
    assert (b["occupants"] >= z["occupants"]).all() and b["occupants"].max() > z["occupants"].max()
    assert z.loc[occupied, "ppd"].ne(b.loc[occupied, "ppd"]).any()
    np.testing.assert_allclose(z["power_w"], b["power_w"])  # same building, same actions
    with pytest.raises(ValueError, match="comfort must be one of"):
        BuildingEnv(comfort="everyone")


@pytest.mark.parametrize("building", ["5zone", "small_office"])
def test_reading_only_what_sub_steps_need_changes_nothing(tmp_path, building):
    # At 4 steps/h only the reward's and `substeps`' sensors are read at the first three
    # sub-steps; observations, rewards, infos and sub-steps must equal reading everything.
    def episode(partial):
        env = make_env(tmp_path, timesteps_per_hour=4, building=building, start_day=150)
        if not partial:
            env._substep_sensors = lambda: None
        obs, _ = env.reset(seed=1)
        policy = RandomController(seed=0)
        out = [obs]
        while True:
            obs, reward, _, truncated, info = env.step(policy.act(obs))
            out.append((obs, reward, info, {k: v.copy() for k, v in env.substeps.items()}))
            if truncated:
                env.close()
                return out

    partial, full = episode(True), episode(False)
    assert np.array_equal(partial[0], full[0])
    for (o1, r1, i1, s1), (o2, r2, i2, s2) in zip(partial[1:], full[1:], strict=True):
        assert np.array_equal(o1, o2) and r1 == r2 and i1 == i2
        assert all(np.array_equal(s1[k], s2[k]) for k in s2)
