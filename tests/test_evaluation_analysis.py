"""evaluation.analysis against hand-computed values."""
from __future__ import annotations

import math

import pandas as pd
import pytest

from evaluation.analysis import load_results, relative_improvement, sim2real_drop, summarize
from evaluation.store import ResultStore, episode_key

SETTINGS = dict(episode_days=2, start_day=10, weather="ou", reward_aggregation="mean")
AGENTS = {"ppo_s0": ("ppo", 0), "ppo_s1": ("ppo", 1), "rbc": ("rbc", None)}


def row(agent, scenario, fidelity, seed, reward, status="ok", **extra):
    algo, train_seed = AGENTS[agent]
    r = dict(
        agent=agent, algo=algo, train_seed=train_seed, scenario=scenario, fidelity=fidelity, eval_seed=seed,
        scenario_set="phi0" if scenario == "phi0" else "extreme", steps=48, reward_mean=reward,
        reward_sum=48 * reward if reward is not None else None, status=status, **SETTINGS,
    )
    r.update(extra)
    r["key"] = episode_key(r)
    return r


# reward_mean by (agent, scenario, fidelity, seed); chosen so the expected numbers are easy by hand.
REWARDS = {
    ("rbc", "phi0", "1h", 0): -2.0, ("rbc", "phi0", "1h", 1): -4.0,
    ("ppo_s0", "phi0", "1h", 0): -1.5, ("ppo_s0", "phi0", "1h", 1): -3.0,
    ("ppo_s1", "phi0", "1h", 0): -3.0, ("ppo_s1", "phi0", "1h", 1): -5.0,
    ("rbc", "phi0", "15min", 0): -2.0, ("rbc", "phi0", "15min", 1): -4.0,
    ("ppo_s0", "phi0", "15min", 0): -1.65, ("ppo_s0", "phi0", "15min", 1): -3.6,
    ("ppo_s1", "phi0", "15min", 0): -3.0, ("ppo_s1", "phi0", "15min", 1): -5.5,
    ("rbc", "drought", "1h", 0): -10.0,
    ("ppo_s0", "drought", "1h", 0): -8.0,
    ("ppo_s1", "drought", "1h", 0): -12.0,
}


@pytest.fixture()
def df():
    rows = [row(a, s, f, e, r) for (a, s, f, e), r in REWARDS.items()]
    # A failed episode must be ignored everywhere (it would pair with rbc drought seed 1 otherwise).
    rows.append(row("rbc", "drought", "1h", 1, None, status="failed", error="EnergyPlusError: boom"))
    rows.append(row("ppo_s0", "drought", "1h", 1, -1.0))
    return pd.DataFrame(rows)


def test_relative_improvement_per_train_seed(df):
    out = relative_improvement(df, "ppo", "rbc")
    got = {(r.agent, r.scenario, r.fidelity, r.eval_seed): r.relative_improvement_pct for r in out.itertuples()}
    # 100 (R_A - R_B) / |R_B|
    assert got[("ppo_s0", "phi0", "1h", 0)] == pytest.approx(25.0)  # (-1.5 + 2) / 2
    assert got[("ppo_s0", "phi0", "1h", 1)] == pytest.approx(25.0)  # (-3 + 4) / 4
    assert got[("ppo_s1", "phi0", "1h", 0)] == pytest.approx(-50.0)  # (-3 + 2) / 2
    assert got[("ppo_s0", "phi0", "15min", 0)] == pytest.approx(17.5)  # (-1.65 + 2) / 2
    assert got[("ppo_s1", "drought", "1h", 0)] == pytest.approx(-20.0)  # (-12 + 10) / 10
    # rbc drought seed 1 failed: ppo_s0's drought seed 1 has no partner
    assert ("ppo_s0", "drought", "1h", 1) not in got
    assert len(out) == 2 * 5  # per seed: phi0 at two fidelities x two seeds + drought seed 0
    assert set(out["train_seed"]) == {0, 1}
    assert (out["baseline"] == "rbc").all() and (out["metric"] == "reward_mean").all()


def test_relative_improvement_by_agent_name_and_multi_seed_baseline(df):
    one = relative_improvement(df, "ppo_s0", "rbc")
    assert set(one["agent"]) == {"ppo_s0"} and len(one) == 5
    # A baseline with several training seeds is averaged over them per pair:
    # rbc phi0 1h seed 0 = -2 vs ppo mean(-1.5, -3) = -2.25 -> 100 * 0.25 / 2.25
    out = relative_improvement(df, "rbc", "ppo")
    r = out[(out.scenario == "phi0") & (out.fidelity == "1h") & (out.eval_seed == 0)]
    assert r["relative_improvement_pct"].item() == pytest.approx(100 * 0.25 / 2.25)
    assert r["baseline_value"].item() == pytest.approx(-2.25)


def test_relative_improvement_errors(df):
    with pytest.raises(ValueError, match="neither an agent nor an algo"):
        relative_improvement(df, "activeplr", "rbc")
    other = df[df.scenario == "drought"].copy()
    other.loc[other.agent == "rbc", "episode_days"] = 7  # different settings never pair
    with pytest.raises(ValueError, match="no paired episodes"):
        relative_improvement(other, "ppo", "rbc")


def test_sim2real_drop(df):
    out = sim2real_drop(df)
    got = out.set_index("agent")["drop_pct"]
    # ppo_s0: seed 0 100 (-1.5 + 1.65) / 1.5 = 10, seed 1 100 (-3 + 3.6) / 3 = 20 -> mean 15
    assert got["ppo_s0"] == pytest.approx(15.0)
    # ppo_s1: 0 and 100 * 0.5 / 5 = 10 -> 5
    assert got["ppo_s1"] == pytest.approx(5.0)
    assert got["rbc"] == pytest.approx(0.0)
    assert out.set_index("agent")["n_pairs"]["ppo_s0"] == 2  # drought has no 15 min episode
    pairs = sim2real_drop(df, per="pair")
    assert len(pairs) == 6 and {"value_1h", "value_15min"} <= set(pairs.columns)
    with pytest.raises(ValueError, match="both fidelities"):
        sim2real_drop(df[df.fidelity == "1h"])


def test_summarize_mean_sem_over_training_seeds(df):
    s = summarize(df[df.fidelity == "1h"], by=["algo", "scenario"]).set_index(["algo", "scenario"])
    # ppo phi0: seed means -2.25 (s0) and -4.0 (s1) -> mean -3.125, std |d|/sqrt 2, sem |d|/2
    ppo = s.loc[("ppo", "phi0")]
    assert ppo["mean"] == pytest.approx(-3.125)
    assert ppo["std"] == pytest.approx(1.75 / math.sqrt(2))
    assert ppo["sem"] == pytest.approx(1.75 / 2)
    assert ppo["n_train_seeds"] == 2 and ppo["n_rows"] == 4
    # ppo drought: s0 mean(-8, -1) = -4.5, s1 -12 -> mean -8.25, sem 7.5 / 2
    assert s.loc[("ppo", "drought"), "mean"] == pytest.approx(-8.25)
    assert s.loc[("ppo", "drought"), "sem"] == pytest.approx(3.75)
    # rbc has no training seed: one "seed", SEM undefined; the failed row is not counted
    assert s.loc[("rbc", "drought"), "n_rows"] == 1
    assert math.isnan(s.loc[("rbc", "phi0"), "sem"]) and s.loc[("rbc", "phi0"), "mean"] == pytest.approx(-3.0)


def test_summarize_chains_with_comparisons(df):
    imp = relative_improvement(df[df.fidelity == "1h"], "ppo", "rbc")
    s = summarize(imp, by=["algo"], metric="relative_improvement_pct")
    # s0: mean(25, 25, 20) = 23.333; s1: mean(-50, -25, -20) = -31.667
    assert s["mean"].item() == pytest.approx((70 / 3 - 95 / 3) / 2)
    assert s["sem"].item() == pytest.approx(abs(70 / 3 + 95 / 3) / 2)
    drop = summarize(sim2real_drop(df), by=["algo"], metric="drop_pct").set_index("algo")
    assert drop.loc["ppo", "mean"] == pytest.approx(10.0) and drop.loc["ppo", "sem"] == pytest.approx(5.0)
    multi = summarize(df, by=["algo"], metric=["reward_mean", "reward_sum"])
    assert set(multi["metric"]) == {"reward_mean", "reward_sum"} and len(multi) == 4


def test_load_results_compacts_when_stale(tmp_path, df):
    store = ResultStore(tmp_path / "res")
    rows = df.to_dict("records")
    for r in rows[:-1]:
        store.write_episode({k: (None if pd.isna(v) else v) for k, v in r.items()})
    first = load_results(tmp_path / "res")
    assert store.compacted_path.exists() and len(first) == len(rows) - 1
    assert first["train_seed"].dtype == "Int64" and first["agent"].dtype == "str"
    # A new episode makes the compacted file stale: loading picks it up.
    last = {k: (None if pd.isna(v) else v) for k, v in rows[-1].items()}
    store.write_episode(last)
    again = load_results(tmp_path / "res")
    assert len(again) == len(rows)
    # The compacted parquet itself loads the same.
    direct = load_results(store.compacted_path)
    pd.testing.assert_frame_equal(direct, again)
    # The same numbers come back.
    ok = again[again.status == "ok"].set_index(["agent", "scenario", "fidelity", "eval_seed"])["reward_mean"]
    assert ok[("ppo_s0", "phi0", "15min", 0)] == pytest.approx(-1.65)


def test_load_results_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no results"):
        load_results(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="holds no results"):
        load_results(tmp_path / "empty")
    pd.DataFrame({"a": [1]}).to_parquet(tmp_path / "x.parquet")
    with pytest.raises(ValueError, match="not an evaluation results file"):
        load_results(tmp_path / "x.parquet")


def test_load_results_from_a_read_only_folder(tmp_path, df, monkeypatch):
    store = ResultStore(tmp_path / "res")
    for r in df.to_dict("records")[:3]:
        store.write_episode({k: (None if pd.isna(v) else v) for k, v in r.items()})

    def refuse(self):
        raise PermissionError("read-only file system")

    monkeypatch.setattr(ResultStore, "compact", refuse)
    out = load_results(tmp_path / "res")
    assert len(out) == 3 and not store.compacted_path.exists()
