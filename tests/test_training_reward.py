"""The reward class: the paper's default reproduces the env's former arithmetic exactly, and
``reward=`` / ``reward_kwargs=`` put another reward in its place (on real EnergyPlus steps)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from training.env.reward import BaseReward, Reward, make_reward

RHO, L_E, L_P, THRESHOLD = 0.5, 1e-4, 0.1, 20.0


def former_step(power, ppd, occupants, aggregation="mean"):
    """The env's reward before the reward class (its two formulas, written out as they were)."""
    k = len(power)
    if k == 1:
        energy = (-RHO * L_E) * float(power[0])
        comfort = (-(1.0 - RHO) * L_P) * float(ppd[0]) if occupants[0] > 0 and ppd[0] > THRESHOLD else 0.0
        return energy, comfort, np.array([energy + comfort])
    energy = (-RHO * L_E) * np.asarray(power, float)
    comfort = (-(1.0 - RHO) * L_P) * (ppd * ((occupants > 0) & (ppd > THRESHOLD)))
    if aggregation == "last":
        return float(energy[-1]), float(comfort[-1]), energy + comfort
    return (-RHO * L_E) * (float(power.sum()) / k), float(comfort.sum()) / k, energy + comfort


def _same(a, b):
    assert a[0] == b[0] and a[1] == b[1]  # bit for bit, not approximately
    np.testing.assert_array_equal(a[2], b[2])


@pytest.mark.parametrize("k", [1, 4])
@pytest.mark.parametrize("aggregation", ["mean", "last"])
def test_the_paper_reward_is_the_former_arithmetic(k, aggregation):
    rng = np.random.default_rng(k)
    for _ in range(200):
        power = rng.uniform(0, 9000, k) * (rng.random(k) > 0.2)
        ppd = rng.uniform(5, 60, k)
        occupants = rng.integers(0, 3, k).astype(float)
        _same(Reward().step_terms(power, ppd, occupants, aggregation),
              former_step(power, ppd, occupants, aggregation))


@dataclass(frozen=True)
class SquaredPower(BaseReward):
    """A reward not linear in power: -(P / scale)^2 - weight * [occupied and PPD > 20]."""

    scale: float = 1000.0
    weight: float = 1.0

    def terms(self, power_w, ppd, occupants):
        """Squared power and a flat penalty per uncomfortable occupied sub-step."""
        return -(np.asarray(power_w) / self.scale) ** 2, -self.weight * ((occupants > 0) & (ppd > 20.0))


def test_make_reward_takes_a_class_with_kwargs_an_instance_or_nothing():
    assert make_reward() == Reward()
    assert make_reward(Reward, {"energy_weight": 0.3}) == Reward(energy_weight=0.3)
    assert make_reward(SquaredPower(scale=2.0)) == SquaredPower(scale=2.0)
    with pytest.raises(ValueError, match="reward_kwargs go with a reward class"):
        make_reward(Reward(), {"energy_weight": 0.3})
    with pytest.raises(ValueError, match="BaseReward subclass"):
        make_reward(dict)
    with pytest.raises(TypeError):
        make_reward(Reward, {"energy_wieght": 0.3})  # a misspelt parameter is not ignored
    # A nonlinear reward's hour is the mean of its sub-steps (no linearity assumed).
    power, ppd, occ = np.array([0.0, 2000.0, 4000.0, 0.0]), np.array([30.0, 10.0, 25.0, 25.0]), np.ones(4)
    energy, comfort, rewards = SquaredPower().step_terms(power, ppd, occ)
    assert energy == -(0 + 4 + 16 + 0) / 4 and comfort == -3 / 4
    np.testing.assert_array_equal(rewards, [-1.0, -4.0, -17.0, -1.0])


@pytest.mark.energyplus
@pytest.mark.parametrize("timesteps_per_hour", [1, 4])
def test_real_steps_give_the_former_rewards_and_a_class_with_kwargs_replaces_them(tmp_path, timesteps_per_hour):
    from training.env.building_env import BuildingEnv, setpoints_to_action

    actions = [setpoints_to_action(h, c) for h, c in ((21, 24), (15, 30), (22, 23), (12, 35))] * 6
    results = {}
    for name, kw in {"default": {}, "class": {"reward": Reward, "reward_kwargs": {"energy_weight": 0.5}},
                     "squared": {"reward": SquaredPower, "reward_kwargs": {"scale": 500.0}}}.items():
        env = BuildingEnv(run_root=tmp_path, episode_days=1, start_day=200, timesteps_per_hour=timesteps_per_hour,
                          **kw)
        env.reset(seed=3)
        rows = []
        for a in actions:
            _, reward, _, truncated, info = env.step(a)
            sub = {key: env.substeps[key].copy() for key in ("power_w", "ppd", "occupants", "reward")}
            rows.append((reward, info, sub))
            if truncated:
                break
        env.close()
        results[name] = rows
    assert len(results["default"]) == 24
    violations = sum(info["comfort_violation"] for _, info, _ in results["default"])
    assert 0 < violations < 24 and max(info["power_w"] for _, info, _ in results["default"]) > 0
    for (reward, info, sub), (reward_c, *_) , (reward_sq, info_sq, sub_sq) in zip(
            results["default"], results["class"], results["squared"], strict=True):
        energy, comfort, rewards = former_step(sub["power_w"], sub["ppd"], sub["occupants"])
        assert (reward, info["energy_term"], info["comfort_term"]) == (energy + comfort, energy, comfort)
        np.testing.assert_array_equal(sub["reward"], rewards)
        assert reward_c == reward
        # The same physics (its power and comfort do not depend on the reward), another reward.
        np.testing.assert_array_equal(sub_sq["power_w"], sub["power_w"])
        expected = SquaredPower(scale=500.0).step_terms(sub["power_w"], sub["ppd"], sub["occupants"])
        assert (info_sq["energy_term"], info_sq["comfort_term"]) == expected[:2]
        assert reward_sq == expected[0] + expected[1]
