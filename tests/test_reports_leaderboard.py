"""The leaderboard: ranks per scenario set on the episodes every agent played, intervals over
training seeds (several) or evaluation seeds (one training seed), the reason when there is none."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from reports.leaderboard import leaderboard_table, section


def _rows(agent, algo, train_seed, scenario_set, scenarios, seeds, reward, fidelity="1h"):
    return [{"agent": agent, "algo": algo, "train_seed": train_seed, "scenario_set": scenario_set,
             "scenario": sc, "fidelity": fidelity, "weather": "ou", "eval_seed": s, "episode_days": 1.0,
             "start_day": np.nan, "reward_aggregation": "mean", "actions": "deterministic",
             "reward_mean": reward(sc, s), "energy_kwh": 10.0, "comfort_violation_pct": 5.0}
            for sc in scenarios for s in seeds]


def _episodes():
    rows = []
    # Two training seeds of "mine" (better), one of "solo", the RBC; 2 eval seeds each on phi0.
    for k, offset in enumerate((0.0, 0.01)):
        rows += _rows(f"mine-s{k}", "mine", float(k), "phi0", ["phi0"], [0, 1],
                      lambda sc, s, o=offset: -0.10 - o - 0.001 * s)
    rows += _rows("solo", "solo", 3.0, "phi0", ["phi0"], [0, 1], lambda sc, s: -0.20 - 0.01 * s)
    rows += _rows("rbc", "rbc", np.nan, "phi0", ["phi0"], [0, 1], lambda sc, s: -0.30 - 0.02 * s)
    # An extra episode only "solo" played: not ranked (the others did not play it).
    rows += _rows("solo", "solo", 3.0, "phi0", ["phi0"], [7], lambda sc, s: 5.0)
    # Extremes: one eval seed only -> the one-seed agents have no interval.
    rows += _rows("solo", "solo", 3.0, "extreme", ["drought", "erratic"], [0], lambda sc, s: -0.5)
    rows += _rows("rbc", "rbc", np.nan, "extreme", ["drought", "erratic"], [0], lambda sc, s: -0.7)
    return pd.DataFrame(rows)


def test_ranks_intervals_and_the_common_episodes():
    t = leaderboard_table(_episodes())
    phi0 = t[t["scenario_set"] == "phi0"].set_index("algo")
    assert list(phi0.index) == ["mine", "solo", "rbc"] and list(phi0["rank"]) == [1, 2, 3]
    assert (phi0["common_episodes"] == 2).all() and phi0["paired"].all()
    assert phi0.loc["solo", "episodes"] == 2  # its extra seed-7 episode is left out
    mine = phi0.loc["mine"]
    assert mine["interval_over"] == "2 training seeds" and mine["training_seeds"] == 2
    unit_means = np.array([-0.1005, -0.1105])
    assert mine["reward_mean"] == pytest.approx(unit_means.mean())
    assert mine["ci_low"] < mine["reward_mean"] < mine["ci_high"]
    solo = phi0.loc["solo"]
    assert solo["interval_over"] == "2 evaluation seeds" and solo["reward_mean"] == pytest.approx(-0.205)
    ext = t[t["scenario_set"] == "extreme"].set_index("algo")
    assert list(ext.index) == ["solo", "rbc"]
    assert ext["interval_over"].eq("none: one training seed and one evaluation seed").all()
    assert ext["ci_low"].isna().all() and ext["ahead_of_next"].isna().all()


def test_agents_without_a_common_episode_are_ranked_on_their_own_and_the_caption_says_so(tmp_path):
    df = pd.DataFrame(_rows("a", "a", 0.0, "phi0", ["phi0"], [0], lambda sc, s: -0.1)
                      + _rows("b", "b", 0.0, "phi0", ["phi0"], [1], lambda sc, s: -0.2))
    t = leaderboard_table(df)
    assert not t["paired"].any() and (t["common_episodes"] == 0).all()

    class W:
        def table(self, name, frame):
            frame.to_csv(tmp_path / f"{name}.csv", index=False)
            return f"tables/{name}.csv"

    blocks = section(df, W())
    captions = [b.caption for b in blocks if hasattr(b, "caption")]
    assert any("ranks compare different weather" in c for c in captions)
    assert (tmp_path / "leaderboard.csv").is_file()
