"""Paired statistics, the claims' verdicts and the conclusion titles, on hand-computed cases."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from reports import claims, stats, tables, titles
from reports.inputs import load_results
from reports.stats import Estimate
from synthetic_results import make_synthetic_results


def episodes(records: list[dict]) -> pd.DataFrame:
    """Finished-episode rows with the contract's columns (defaults for what a test ignores)."""
    base = {"scenario_set": "phi0", "scenario": "phi0", "fidelity": "1h", "weather": "ou",
            "eval_seed": 0, "episode_days": None, "start_day": None,
            "reward_aggregation": "mean", "station": None, "latitude": np.nan,
            "longitude": np.nan, "comfort_violation_days": 0.0, "energy_kwh": 0.0,
            "status": "ok"}
    df = pd.DataFrame([{**base, **r} for r in records])
    df["agent"] = [r.get("agent") or (f"{r['algo']}_s{r['train_seed']}"
                                      if r.get("train_seed") is not None else r["algo"])
                   for r in records]
    for col in ("train_seed", "eval_seed", "episode_days", "start_day"):
        df[col] = pd.array([None if v is None or v != v else int(v) for v in df[col]],
                           dtype="Int64")
    return df


def test_improvement_units_are_the_agents_training_seeds():
    """evaluation.analysis pairs on scenario/fidelity/eval seed and averages the baseline over
    its training seeds; the report's units are the agent's training seeds."""
    recs = []
    for ev in (0, 1):
        recs += [{"algo": "activeplr", "train_seed": 0, "eval_seed": ev, "reward_mean": -0.9},
                 {"algo": "activeplr", "train_seed": 1, "eval_seed": ev, "reward_mean": -0.8},
                 {"algo": "vanilla", "train_seed": 0, "eval_seed": ev, "reward_mean": -1.0},
                 {"algo": "vanilla", "train_seed": 1, "eval_seed": ev, "reward_mean": -0.5}]
    df = episodes(recs)
    p = stats.improvement_pairs(df, "activeplr", "vanilla")
    assert len(p) == 4  # 2 agent seeds x 2 evaluation seeds
    by_seed = p.groupby("unit")[stats.IMPROVEMENT].mean()
    assert by_seed[0] == pytest.approx(100 * (-0.9 + 0.75) / 0.75)  # baseline mean -0.75
    assert by_seed[1] == pytest.approx(100 * (-0.8 + 0.75) / 0.75)
    est = stats.mean_estimate(p, stats.IMPROVEMENT)
    assert est.value == pytest.approx(by_seed.mean())
    assert est.sem == pytest.approx(np.std(by_seed, ddof=1) / np.sqrt(2))
    half = sps.t.ppf(0.975, 1) * est.sem
    assert (est.ci_low, est.ci_high) == pytest.approx((est.value - half, est.value + half))
    assert est.n_units == 2 and est.unit_kind == "training seed"
    assert stats.improvement_pairs(df, "activeplr", "ppo").empty  # absent: empty, no error


def test_untrained_baseline_pairs_every_seed_with_the_same_eval_seed():
    recs = [{"algo": "activeplr", "train_seed": s, "eval_seed": ev, "reward_mean": r}
            for s, r in ((0, -0.76), (1, -0.8)) for ev in (0, 1)]
    recs += [{"algo": "rbc", "train_seed": None, "eval_seed": 0, "reward_mean": -1.0},
             {"algo": "rbc", "train_seed": None, "eval_seed": 1, "reward_mean": -2.0}]
    df = episodes(recs)
    p = stats.improvement_pairs(df, "activeplr", "rbc")
    assert len(p) == 4
    row = p[(p["unit"] == 0) & (p["eval_seed"] == 1)].iloc[0]
    assert row[stats.IMPROVEMENT] == pytest.approx(100 * (-0.76 + 2.0) / 2.0)
    assert set(p["unit_kind"]) == {"training seed"}


def test_an_untrained_agent_is_one_unit_without_interval():
    recs = [{"algo": "rbc", "train_seed": None, "eval_seed": e, "reward_mean": -1.0 - e}
            for e in (0, 1, 2)]
    recs += [{"algo": "random", "train_seed": None, "eval_seed": e, "reward_mean": -2.0 - e}
             for e in (0, 1, 2)]
    p = stats.improvement_pairs(episodes(recs), "rbc", "random")
    est = stats.mean_estimate(p, stats.IMPROVEMENT)
    assert est.unit_kind == "untrained agent" and est.n_units == 1
    assert est.value == pytest.approx(np.mean([50.0, 100 / 3, 25.0]))
    assert not est.has_interval
    assert claims.verdict(10.0, est)[0] == claims.INCONCLUSIVE


def test_sim2real_drop_is_relative_to_the_1h_reward():
    recs = [{"algo": "vanilla", "train_seed": 0, "fidelity": "1h", "reward_mean": -1.0},
            {"algo": "vanilla", "train_seed": 0, "fidelity": "15min", "reward_mean": -1.1},
            {"algo": "vanilla", "train_seed": 1, "fidelity": "1h", "reward_mean": -0.5},
            {"algo": "vanilla", "train_seed": 1, "fidelity": "15min", "reward_mean": -0.52}]
    d = stats.drop_pairs(episodes(recs), "vanilla")
    assert sorted(d["drop_pct"].round(9)) == pytest.approx([4.0, 10.0])
    assert stats.mean_estimate(d, "drop_pct").value == pytest.approx(7.0)
    one_fidelity = episodes([r for r in recs if r["fidelity"] == "1h"])
    assert stats.drop_pairs(one_fidelity, "vanilla").empty


def test_median_and_reduction_estimates():
    recs = []
    for i, imp_a in enumerate((-0.9, -0.8, -0.5)):  # improvements 10, 20, 50 % per scenario
        for s in (0, 1):
            recs += [{"algo": "activerl", "train_seed": s, "scenario_set": "us120",
                      "scenario": f"st{i}", "reward_mean": imp_a},
                     {"algo": "vanilla", "train_seed": s, "scenario_set": "us120",
                      "scenario": f"st{i}", "reward_mean": -1.0}]
    df = episodes(recs)
    p = stats.improvement_pairs(df, "activerl", "vanilla")
    est = stats.median_estimate(p, stats.IMPROVEMENT, n_boot=500)
    assert est.value == pytest.approx(20.0)
    assert est.ci_low >= 10.0 - 1e-9 and est.ci_high <= 50.0 + 1e-9

    days = episodes([
        {"algo": "activeplr", "train_seed": 0, "scenario": "a", "comfort_violation_days": 10.0},
        {"algo": "activeplr", "train_seed": 0, "scenario": "b", "comfort_violation_days": 0.0},
        {"algo": "vanilla", "train_seed": 0, "scenario": "a", "comfort_violation_days": 15.0},
        {"algo": "vanilla", "train_seed": 0, "scenario": "b", "comfort_violation_days": 5.0}])
    days["reward_mean"] = -1.0
    red = stats.reduction_estimate(days, "activeplr", "vanilla")
    assert red.value == pytest.approx(50.0)  # 10 vs 20 days in total; zero-day env is no problem


@pytest.mark.parametrize("lo,hi,expected", [
    (5.0, 12.0, claims.HOLDS),
    (1.0, 3.0, claims.DIRECTION_ONLY),
    (12.0, 20.0, claims.DIRECTION_ONLY),
    (-2.0, 12.0, claims.INCONCLUSIVE),
    (-4.0, 2.0, claims.DOES_NOT_HOLD),
    (-9.0, -2.0, claims.DOES_NOT_HOLD),
])
def test_verdict_rule(lo, hi, expected):
    est = Estimate((lo + hi) / 2, 1.0, lo, hi, 5, "training seed", 10, "")
    v, text = claims.verdict(9.0, est)
    assert v == expected
    assert "9.0" in text


def test_verdict_without_interval_or_data():
    assert claims.verdict(9.0, None)[0] == claims.NOT_MEASURABLE
    one = Estimate(8.0, np.nan, np.nan, np.nan, 1, "training seed", 2, "")
    assert claims.verdict(9.0, one)[0] == claims.INCONCLUSIVE


def _claims_for(tmp_path, **kw) -> pd.DataFrame:
    res = load_results(make_synthetic_results(tmp_path, n_stations=10, n_failed=0, **kw))
    return claims.evaluate_claims(res.ok).set_index("key")


def test_claims_follow_the_data(tmp_path):
    # ActivePLR 9 % better than vanilla on phi0 (cost 0.91), everything else as generated
    good = _claims_for(tmp_path / "good", cost={"activeplr": 0.91}, jitter_sd=0.0,
                       seed_sd=0.0, noise_sd=0.002)
    # (exact verdicts per claim kind are in the deterministic tests below; the generator's
    # episode noise only has to leave the values where they were put)
    row = good.loc["plr_vs_vanilla_phi0"]
    assert row["value"] == pytest.approx(9.0, abs=1.0)  # 100 (1 - 0.91), up to episode noise
    assert row["ci_low"] > 0
    drop = good.loc["drop_activeplr"]
    assert drop["value"] == pytest.approx(3.1, abs=0.5)  # the generator's 3.1 % drop
    # ActivePLR 5 % worse than vanilla: the claim must not hold
    bad = _claims_for(tmp_path / "bad", cost={"activeplr": 1.05}, jitter_sd=0.0, seed_sd=0.01,
                      noise_sd=0.002, drop={"activeplr": 12.0})
    assert bad.loc["plr_vs_vanilla_phi0", "verdict"] == claims.DOES_NOT_HOLD
    assert bad.loc["plr_vs_vanilla_phi0", "value"] < 0
    # it still loses reward at 15 min, four times as much as claimed: the sign only
    assert bad.loc["drop_activeplr", "verdict"] == claims.DIRECTION_ONLY
    assert "larger" in bad.loc["drop_activeplr", "explanation"]
    assert bad.loc["drop_gap_plr_vanilla", "verdict"] == claims.DOES_NOT_HOLD


def test_claims_not_measurable_when_agents_or_fidelities_are_absent(tmp_path):
    t = _claims_for(tmp_path, algos=("vanilla", "activeplr", "rbc"), fidelities=("1h",))
    assert t.loc["rplr_vs_rbc_phi0", "verdict"] == claims.NOT_MEASURABLE
    assert "RPLR" in t.loc["rplr_vs_rbc_phi0", "explanation"]
    assert t.loc["drop_vanilla", "verdict"] == claims.NOT_MEASURABLE
    assert "15min" in t.loc["drop_vanilla", "explanation"]
    assert t.loc["us120_activerl_vs_rbc", "verdict"] == claims.NOT_MEASURABLE
    assert t.loc["plr_vs_vanilla_phi0", "verdict"] != claims.NOT_MEASURABLE
    # coverage is stated when fewer than 120 configurations were run
    full = _claims_for(tmp_path / "all")
    assert "10 of the 120" in full.loc["us120_activerl_vs_rbc", "explanation"]


def test_titles_state_a_conclusion_only_when_supported():
    clear = pd.DataFrame({"algo": ["activeplr", "vanilla"], "scenario": "phi0",
                          "fidelity": "1h", "mean": [-0.40, -0.50], "sem": [0.005, 0.005],
                          "n_train_seeds": 5})
    assert titles.per_scenario(clear, "activeplr").startswith(
        "ActivePLR has the highest reward in every environment")
    close = clear.assign(mean=[-0.40, -0.405], sem=[0.02, 0.02])
    t = titles.per_scenario(close, "activeplr")
    assert "no agent is clearly best" in t
    one_seed = clear.assign(n_train_seeds=1, sem=np.nan)
    assert "no agent is clearly best" in titles.per_scenario(one_seed, "activeplr")

    days = pd.DataFrame({"algo": ["activeplr", "vanilla"], "scenario": tables.MEAN_OF_SIX,
                         "mean": [50.0, 70.0], "sem": [1.0, 1.0], "n_train_seeds": 5})
    assert titles.violation_days(days).startswith("ActivePLR has the fewest")
    assert "no agent clearly" in titles.violation_days(days.assign(sem=[15.0, 15.0]))

    summ = pd.DataFrame({"baseline": ["vanilla", "rbc"], "median": [5.0, 24.0],
                         "ci_low": [-1.0, 20.0], "ci_high": [9.0, 28.0], "wins": [80, 120],
                         "n_configs": [120, 120]})
    assert titles.us120(summ, "activerl") == \
        "ActiveRL improves on 1 of 2 baselines in the median US configuration"
    assert "every baseline on all 120" in titles.us120(summ.assign(wins=120), "activerl")


def test_clearly_different_needs_two_units_each():
    assert stats.clearly_different(1.0, 0.01, 3, 0.0, 0.01, 3)
    assert not stats.clearly_different(1.0, 0.01, 1, 0.0, 0.01, 3)
    assert not stats.clearly_different(1.0, 0.6, 3, 0.0, 0.6, 3)


def test_training_curves_average_seeds_and_leave_gaps_for_failed_evaluations():
    from reports.inputs import RunInfo

    def curve(times, phi0, drought):
        rows = []
        for t, p, d in zip(times, phi0, drought, strict=False):
            rows += [{"timesteps": t, "episode": 0, "scenario": "phi0", "reward_mean": p},
                     {"timesteps": t, "episode": 0, "scenario": "drought", "reward_mean": d}]
        return pd.DataFrame(rows)

    runs = {
        "vanilla_s0": RunInfo("vanilla_s0", None, eval_curve=curve(
            [0, 10, 20], [-1.0, -0.8, -0.6], [-2.0, np.nan, -1.6])),  # drought failed at 10
        "vanilla_s1": RunInfo("vanilla_s1", None, eval_curve=curve(
            [0, 20, 30], [-1.2, -0.8, -0.7], [-2.2, -1.8, -1.7])),    # other grid, longer
    }
    df, common = tables.training_curves(runs, {"vanilla_s0": "vanilla", "vanilla_s1": "vanilla"},
                                        ["phi0", "drought"])
    assert common == ["phi0", "drought"]
    phi = df[df["panel"] == "phi0"].set_index("timesteps")
    assert list(phi.index) == [0, 10, 20]  # common range of both seeds, union of their steps
    assert phi.loc[0, "mean"] == pytest.approx(-1.1)
    assert phi.loc[10, "mean"] == pytest.approx((-0.8 + -1.0) / 2)  # s1 interpolated at 10
    assert phi.loc[0, "sem"] == pytest.approx(np.std([-1.0, -1.2], ddof=1) / np.sqrt(2))
    hand = df[df["panel"] == "handcrafted"].set_index("timesteps")
    assert list(hand.index) == [0, 20]  # s0 has no complete set at 10: a gap, not a number
    assert hand.loc[20, "mean"] == pytest.approx(((-0.6 - 1.6) / 2 + (-0.8 - 1.8) / 2) / 2)
    assert set(df["n_seeds"]) == {2}
    # Each seed's own curve keeps its whole range (the mean stops where the shorter one does).
    per_run = tables.training_curves_per_run(runs, {"vanilla_s0": "vanilla", "vanilla_s1": "vanilla"},
                                             ["phi0", "drought"])
    own = per_run[(per_run["panel"] == "phi0") & (per_run["agent"] == "vanilla_s1")]
    assert list(own["timesteps"]) == [0, 20, 30] and list(own["reward"]) == [-1.2, -0.8, -0.7]
    assert list(per_run[(per_run["panel"] == "handcrafted") & (per_run["agent"] == "vanilla_s0")]
                ["timesteps"]) == [0, 20]


# --- Exact verdicts on deterministic synthetic results -------------------------------------
# Every claim kind gets hand-built episodes whose interval is known in advance (t(0.975, 2) =
# 4.303 with three training seeds: seed values v-1, v, v+1 give v ± 2.48), so each case has
# exactly one right verdict.

HANDCRAFTED = ("phi0", "drought", "wet_windy", "humid_heatwave", "cold_snap", "erratic")


def _claim(key: str) -> claims.Claim:
    (c,) = [c for c in claims.PAPER_CLAIMS if c.key == key]
    return c


def _trained(algo: str, rewards: list[float], *, scenarios=("phi0",),
             fidelity="1h") -> list[dict]:
    """One episode per (training seed, scenario) of the handcrafted sets: seed ``s`` gets
    ``rewards[s]``."""
    return [{"algo": algo, "train_seed": s, "scenario": sc, "fidelity": fidelity,
             "scenario_set": "phi0" if sc == "phi0" else "extreme", "reward_mean": r}
            for s, r in enumerate(rewards) for sc in scenarios]


def _verdict(records: list[dict], claim: claims.Claim) -> pd.Series:
    return claims.evaluate_claims(episodes(records), claims=(claim,)).iloc[0]


@pytest.mark.parametrize("improvements,expected,size", [
    ((8.0, 9.0, 10.0), claims.HOLDS, None),             # [6.5, 11.5] contains 9, excludes 0
    ((12.0, 13.0, 14.0), claims.DIRECTION_ONLY, "larger"),   # [10.5, 15.5]
    ((2.0, 3.0, 4.0), claims.DIRECTION_ONLY, "smaller"),     # [0.5, 5.5]
    ((-5.0, 0.0, 5.0), claims.INCONCLUSIVE, None),       # [-12.4, 12.4] holds 0 and 9
    ((-3.0, -2.0, -1.0), claims.DOES_NOT_HOLD, None),    # opposite side of 0
    ((0.0, 1.0, 2.0), claims.DOES_NOT_HOLD, None),       # [-1.5, 3.5]: holds 0, excludes 9
])
def test_improvement_claim_exact_verdicts(improvements, expected, size):
    recs = _trained("vanilla", [-1.0, -1.0, -1.0])
    recs += _trained("activeplr", [-1.0 + i / 100 for i in improvements])
    row = _verdict(recs, _claim("plr_vs_vanilla_phi0"))
    assert row["verdict"] == expected, row["explanation"]
    assert row["value"] == pytest.approx(np.mean(improvements))
    half = sps.t.ppf(0.975, 2) * np.std(improvements, ddof=1) / np.sqrt(3)
    assert (row["ci_low"], row["ci_high"]) == pytest.approx(
        (np.mean(improvements) - half, np.mean(improvements) + half))
    if size:
        assert size in row["explanation"]


@pytest.mark.parametrize("improvements,expected", [
    ((-9.0, -8.0, -7.0), claims.HOLDS),
    ((-4.0, -3.0, -2.0), claims.DIRECTION_ONLY),        # [-5.5, -0.5]: the claim's side of 0
    ((-5.0, 0.0, 5.0), claims.INCONCLUSIVE),
    ((1.0, 2.0, 3.0), claims.DOES_NOT_HOLD),            # opposite side
    ((-2.0, -1.0, 0.0), claims.DOES_NOT_HOLD),          # [-3.5, 1.5]: holds 0, excludes -8
])
def test_a_negative_claim_uses_the_negative_side(improvements, expected):
    """A claimed loss (v < 0): "its side of 0" is below 0."""
    loss = claims.Claim("dr_loses_to_vanilla", "DR gets 8 % less reward than vanilla RL",
                        "improvement", -8.0, "dr", "vanilla")
    recs = _trained("vanilla", [-1.0] * 3) + _trained("dr", [-1.0 + i / 100 for i in improvements])
    row = _verdict(recs, loss)
    assert row["verdict"] == expected, row["explanation"]


@pytest.mark.parametrize("lo,hi,paper,expected", [
    (0.0, 12.0, 9.0, claims.INCONCLUSIVE),     # lower end exactly 0: 0 is inside
    (0.0, 9.0, 9.0, claims.INCONCLUSIVE),      # both ends on the two values
    (9.0, 12.0, 9.0, claims.HOLDS),            # lower end exactly at the claim: contains it
    (2.0, 9.0, 9.0, claims.HOLDS),             # upper end exactly at the claim
    (0.0, 8.0, 9.0, claims.DOES_NOT_HOLD),     # touches 0, misses 9
    (1e-9, 8.0, 9.0, claims.DIRECTION_ONLY),   # just above 0
    (-3.0, 0.0, 9.0, claims.DOES_NOT_HOLD),    # upper end at 0: no effect of 9's sign
    (-8.0, 0.0, -8.0, claims.INCONCLUSIVE),    # negative claim: upper end exactly 0
    (-12.0, -8.0, -8.0, claims.HOLDS),         # negative claim: end exactly at the claim
    (-7.0, -1e-9, -8.0, claims.DIRECTION_ONLY),
    (0.0, 3.0, -8.0, claims.DOES_NOT_HOLD),
])
def test_verdict_at_the_interval_endpoints(lo, hi, paper, expected):
    est = Estimate((lo + hi) / 2, 1.0, lo, hi, 3, "training seed", 3, "")
    assert claims.verdict(paper, est)[0] == expected


def test_degenerate_intervals_through_the_pipeline():
    """Identical seeds give a zero-width interval: exactly the claimed value holds, exactly 0
    does not."""
    at_claim = claims.Claim("k", "ActivePLR gets 25 % more reward", "improvement", 25.0,
                            "activeplr", "vanilla")
    recs = _trained("vanilla", [-1.0] * 3) + _trained("activeplr", [-0.75] * 3)  # exactly 25 %
    row = _verdict(recs, at_claim)
    assert (row["ci_low"], row["ci_high"]) == (25.0, 25.0) and row["verdict"] == claims.HOLDS
    recs = _trained("vanilla", [-1.0] * 3) + _trained("activeplr", [-1.0] * 3)    # exactly 0 %
    row = _verdict(recs, at_claim)
    assert (row["ci_low"], row["ci_high"]) == (0.0, 0.0)
    assert row["verdict"] == claims.DOES_NOT_HOLD


@pytest.mark.parametrize("plr_totals,expected", [
    ((51.6, 51.0, 50.4), claims.HOLDS),            # reductions 14, 15, 16 % of 60 days
    ((30.0, 30.6, 29.4), claims.DIRECTION_ONLY),   # 49, 50, 51 %
    ((66.0, 60.0, 54.0), claims.INCONCLUSIVE),     # -10, 0, 10 %
    ((66.0, 66.6, 65.4), claims.DOES_NOT_HOLD),    # -11, -10, -9 %
])
def test_reduction_claim_exact_verdicts(plr_totals, expected):
    """Violation days over the six environments, vanilla 10 per environment (60 in total);
    ActivePLR's days all fall in phi0."""
    recs = _trained("vanilla", [-1.0] * 3, scenarios=HANDCRAFTED)
    recs = [{**r, "comfort_violation_days": 10.0} for r in recs]
    plr = _trained("activeplr", [-1.0] * 3, scenarios=HANDCRAFTED)
    recs += [{**r, "comfort_violation_days": plr_totals[r["train_seed"]] if r["scenario"] == "phi0"
              else 0.0} for r in plr]
    row = _verdict(recs, _claim("plr_days_vs_vanilla"))
    assert row["verdict"] == expected, row["explanation"]
    assert row["value"] == pytest.approx(100 * (60 - np.mean(plr_totals)) / 60)


def test_reduction_counts_environments_where_the_baseline_had_no_violations():
    """Vanilla 20 days in phi0 and 0 in drought, ActivePLR 10 and 6: 16 vs 20 days is a 20 %
    reduction. (Dropping the environment where the baseline had 0 days would claim 50 %.)"""
    recs = []
    for s in (0, 1, 2):
        for algo, days in (("vanilla", {"phi0": 20.0, "drought": 0.0}),
                           ("activeplr", {"phi0": 10.0, "drought": 6.0})):
            recs += [{"algo": algo, "train_seed": s, "scenario": sc, "reward_mean": -1.0,
                      "scenario_set": "phi0" if sc == "phi0" else "extreme",
                      "comfort_violation_days": d} for sc, d in days.items()]
    est = stats.reduction_estimate(episodes(recs), "activeplr", "vanilla")
    assert est.value == pytest.approx(20.0)
    assert est.n_pairs == 6


def _drops(algo: str, drops: list[float]) -> list[dict]:
    """1 h reward -1 in all six environments; 15 min reward -(1 + drop/100) per seed."""
    return (_trained(algo, [-1.0] * len(drops), scenarios=HANDCRAFTED)
            + _trained(algo, [-1.0 - d / 100 for d in drops], scenarios=HANDCRAFTED,
                       fidelity="15min"))


@pytest.mark.parametrize("drops,expected,size", [
    ((3.0, 3.1, 3.2), claims.HOLDS, None),
    ((11.0, 12.0, 13.0), claims.DIRECTION_ONLY, "larger"),   # loses reward, 4x the paper's
    ((-1.0, 0.0, 1.0), claims.DOES_NOT_HOLD, None),         # [-2.5, 2.5]: holds 0, not 3.1
])
def test_drop_claim_exact_verdicts(drops, expected, size):
    row = _verdict(_drops("activeplr", list(drops)), _claim("drop_activeplr"))
    assert row["verdict"] == expected, row["explanation"]
    assert row["value"] == pytest.approx(np.mean(drops))
    assert row["n_units"] == 3 and row["n_pairs"] == 18
    if size:
        assert size in row["explanation"]


@pytest.mark.parametrize("vanilla,plr,expected", [
    ((8.4, 8.5, 8.6), (3.0, 3.1, 3.2), claims.HOLDS),          # gap 5.4 pp
    ((8.4, 8.5, 8.6), (12.0, 12.1, 12.2), claims.DOES_NOT_HOLD),  # ActivePLR drops more
    ((8.4, 8.5, 8.6), (7.9, 8.0, 8.1), claims.DIRECTION_ONLY),    # gap 0.5 pp
])
def test_drop_gap_claim_exact_verdicts(vanilla, plr, expected):
    recs = _drops("vanilla", list(vanilla)) + _drops("activeplr", list(plr))
    row = _verdict(recs, _claim("drop_gap_plr_vanilla"))
    assert row["verdict"] == expected, row["explanation"]
    assert row["value"] == pytest.approx(np.mean(vanilla) - np.mean(plr))


def _us(algo: str, improvement_by_station: list[float], seeds=(0, 1)) -> list[dict]:
    """us120 rows on len(...) stations: reward -1 + imp/100 (the RBC baseline has -1)."""
    return [{"algo": algo, "train_seed": s, "scenario": f"st{k}", "scenario_set": "us120",
             "reward_mean": -1.0 + imp / 100}
            for s in seeds for k, imp in enumerate(improvement_by_station)]


def _rbc(n: int, reward: float = -1.0) -> list[dict]:
    return [{"algo": "rbc", "train_seed": None, "scenario": f"st{k}", "scenario_set": "us120",
             "reward_mean": reward} for k in range(n)]


@pytest.mark.parametrize("imps,expected", [
    ([21.0, 22.0, 23.0, 24.0, 25.0, 26.0, 27.0], claims.HOLDS),
    ([41.0, 42.0, 43.0, 44.0, 45.0, 46.0, 47.0], claims.DIRECTION_ONLY),
    ([-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0], claims.DOES_NOT_HOLD),
])
def test_us120_median_claim_exact_verdicts_and_coverage(imps, expected):
    row = _verdict(_us("activerl", imps) + _rbc(len(imps)), _claim("us120_activerl_vs_rbc"))
    assert row["verdict"] == expected, row["explanation"]
    assert row["value"] == pytest.approx(np.median(imps))
    assert min(imps) <= row["ci_low"] <= row["value"] <= row["ci_high"] <= max(imps)
    assert "Measured on 7 of the 120 configurations." in row["explanation"]


def _all_baselines(n: int, best_other: list[float]) -> list[dict]:
    """Five baselines on n stations; station k's best baseline reward is best_other[k]."""
    recs = []
    for algo in ("vanilla", "dr", "rplr"):
        recs += [{"algo": algo, "train_seed": s, "scenario": f"st{k}", "scenario_set": "us120",
                  "reward_mean": best_other[k] - (0.1 if algo != "vanilla" else 0.0)}
                 for s in (0, 1) for k in range(n)]
    recs += [{"algo": b, "train_seed": None, "scenario": f"st{k}", "scenario_set": "us120",
              "reward_mean": best_other[k] - 0.5} for b in ("rbc", "random") for k in range(n)]
    return recs


def test_wins_all_counts_configurations_and_needs_all_120():
    claim = _claim("us120_activerl_wins_all")
    n = claims.US120_SIZE
    ahead = [{"algo": "activerl", "train_seed": s, "scenario": f"st{k}", "scenario_set": "us120",
              "reward_mean": -0.9} for s in (0, 1) for k in range(n)]
    full = _verdict(ahead + _all_baselines(n, [-1.0] * n), claim)
    assert full["verdict"] == claims.HOLDS and full["value"] == 120.0
    assert full["measured"] == "120 of 120"
    # one configuration where vanilla is better: the claim ("all 120") does not hold
    best = [-1.0] * n
    best[7] = -0.85
    one_loss = _verdict(ahead + _all_baselines(n, best), claim)
    assert one_loss["verdict"] == claims.DOES_NOT_HOLD and one_loss["value"] == 119.0
    assert "119 of 120 configurations" in one_loss["explanation"]
    # a tie is not a win
    best[7] = -0.9
    assert _verdict(ahead + _all_baselines(n, best), claim)["value"] == 119.0
    # only 7 of the 120 configurations measured, all won: "all 120" is not shown
    few = [r for r in ahead + _all_baselines(n, [-1.0] * n) if int(r["scenario"][2:]) < 7]
    part = _verdict(few, claim)
    assert part["value"] == 7.0 and part["measured"] == "7 of 7"
    assert "Measured on 7 of the 120 configurations." in part["explanation"]
    assert part["verdict"] == claims.INCONCLUSIVE
    # a baseline missing from the run: beating the others does not show the claim either
    no_dr = [r for r in ahead + _all_baselines(n, [-1.0] * n) if r["algo"] != "dr"]
    missing = _verdict(no_dr, claim)
    assert missing["value"] == 120.0 and "Baselines absent from this run: DR" in missing["explanation"]
    assert missing["verdict"] == claims.INCONCLUSIVE
