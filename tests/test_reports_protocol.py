"""The paper's protocol in the report: ratios of means, the 15 min conventions, action modes,
OU vs real weather, milestones, ascent diagnostics and the hyperparameter tables — on small
hand-computed frames."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from reports import claims, scopes, stats, tables, titles
from reports.inputs import Results, RunInfo
from reports.setup_section import (_code_text, _invocation_versions, hyperparameter_tables,
                                   invocations_table)
from test_reports_stats import episodes


def _claim(key: str) -> claims.Claim:
    (c,) = [c for c in claims.PAPER_CLAIMS if c.key == key]
    return c


def _hand(algo: str, by_seed_env: dict[int | None, dict[str, float]], **extra) -> list[dict]:
    out = []
    for seed, envs in by_seed_env.items():
        for env, r in envs.items():
            out.append({"algo": algo, "train_seed": seed, "scenario": env,
                        "scenario_set": "phi0" if env == "phi0" else "extreme",
                        "reward_mean": r, **extra})
    return out


# -- ratio of means against paired per-episode ratios --------------------------------------

def test_ratio_of_means_differs_from_the_mean_of_paired_ratios():
    # Two environments with very different reward scales: the paired per-episode ratios are
    # +50 % and -10 % (mean +20 %); the ratio of the means over the environments is 2 %.
    a = _hand("activeplr", {0: {"phi0": -0.5, "drought": -4.4}, 1: {"phi0": -0.5, "drought": -4.4}})
    b = _hand("vanilla", {0: {"phi0": -1.0, "drought": -4.0}, 1: {"phi0": -1.0, "drought": -4.0}})
    rows = episodes(a + b)
    paper = stats.ratio_of_means_improvement(rows, "activeplr", "vanilla")
    # means over the environments: A = -2.45, B = -2.5 -> 100 * 0.05 / 2.5 = 2 %
    assert paper.value == pytest.approx(2.0)
    paired = stats.mean_estimate(stats.improvement_pairs(rows, "activeplr", "vanilla"),
                                 stats.IMPROVEMENT)
    # per episode: +50 % on phi0, -10 % on drought -> 20 %
    assert paired.value == pytest.approx(20.0)
    # no spread over seeds on either side: a zero-width interval
    assert paper.sem == pytest.approx(0.0)


def test_ratio_of_means_delta_interval_by_hand():
    # Agent: 3 seeds with means over environments -0.9, -1.0, -1.1; baseline untrained -1.25.
    a = _hand("activeplr", {s: {"phi0": r} for s, r in enumerate([-0.9, -1.0, -1.1])})
    b = _hand("rbc", {None: {"phi0": -1.25}})
    est = stats.ratio_of_means_improvement(episodes(a + b), "activeplr", "rbc")
    assert est.value == pytest.approx(100 * 0.25 / 1.25)
    se_a = np.std([-0.9, -1.0, -1.1], ddof=1) / np.sqrt(3)
    assert est.sem == pytest.approx(100 / 1.25 * se_a)
    half = sps.t.ppf(0.975, 2) * est.sem
    assert (est.ci_low, est.ci_high) == pytest.approx((est.value - half, est.value + half))
    assert est.n_units == 3 and est.unit_kind == "training seed"


def test_ratio_of_means_baseline_spread_widens_the_interval():
    a = _hand("activeplr", {s: {"phi0": r} for s, r in enumerate([-0.9, -1.0, -1.1])})
    b_fixed = _hand("vanilla", {s: {"phi0": -1.25} for s in range(3)})
    b_spread = _hand("vanilla", {s: {"phi0": r} for s, r in enumerate([-1.15, -1.25, -1.35])})
    e0 = stats.ratio_of_means_improvement(episodes(a + b_fixed), "activeplr", "vanilla")
    e1 = stats.ratio_of_means_improvement(episodes(a + b_spread), "activeplr", "vanilla")
    assert e0.value == pytest.approx(e1.value)
    # delta method: SE^2 = (100/|b|)^2 (se_a^2 + (a/b)^2 se_b^2)
    se = np.std([-0.9, -1.0, -1.1], ddof=1) / np.sqrt(3)
    expected = 100 / 1.25 * np.sqrt(se ** 2 + (1.0 / 1.25) ** 2 * se ** 2)
    assert e1.sem == pytest.approx(expected) and e1.sem > e0.sem


def test_ratio_of_means_drop_by_hand():
    # Per seed (1h, 15min) over two environments: means x = (-1, -1.2, -0.8), y = 1.1 x.
    recs = []
    for s, x in enumerate([-1.0, -1.2, -0.8]):
        for env, scale in (("phi0", 0.5), ("drought", 1.5)):
            recs.append({"algo": "vanilla", "train_seed": s, "scenario": env, "fidelity": "1h",
                         "scenario_set": "phi0" if env == "phi0" else "extreme",
                         "reward_mean": x * scale})
            recs.append({"algo": "vanilla", "train_seed": s, "scenario": env,
                         "fidelity": "15min", "reward_mean": 1.1 * x * scale,
                         "scenario_set": "phi0" if env == "phi0" else "extreme"})
    est = stats.ratio_of_means_drop(episodes(recs), "vanilla")
    assert est.value == pytest.approx(10.0)
    assert est.sem == pytest.approx(0.0, abs=1e-9)  # y = 1.1 x exactly: no spread of the ratio
    assert est.n_pairs == 6


def test_paper_way_decides_the_verdict_and_the_paired_one_is_beside():
    # phi0 only, so both ways agree in value; the table carries both columns and verdicts.
    recs = (_hand("activeplr", {s: {"phi0": -1.0 + 0.09 + d} for s, d in enumerate([-0.01, 0, 0.01])})
            + _hand("vanilla", {s: {"phi0": -1.0} for s in range(3)}))
    t = claims.evaluate_claims(episodes(recs), claims=(_claim("plr_vs_vanilla_phi0"),)).iloc[0]
    assert t["value"] == pytest.approx(9.0) and t["paired_value"] == pytest.approx(9.0)
    assert t["verdict"] == claims.HOLDS and t["paired_verdict"] == claims.HOLDS
    assert "ratio of means" in t["method"] and "ratio of means" not in t["paired_method"]


def test_verdicts_can_differ_between_the_two_ways():
    # Paired ratios: +50 % and -10 % per episode (mean +20 %); the ratio of means over the
    # environments is +2 %. A claim of +2 % holds the paper's way only.
    a = _hand("activeplr", {s: {"phi0": -0.5 + d, "drought": -4.4 + d}
                            for s, d in enumerate([-0.02, 0.0, 0.02])})
    b = _hand("vanilla", {s: {"phi0": -1.0, "drought": -4.0} for s in range(3)})
    claim = claims.Claim("x", "ActivePLR gets 2 % more over 6", "improvement", 2.0, "activeplr",
                         "vanilla", scope="handcrafted")
    t = claims.evaluate_claims(episodes(a + b), claims=(claim,)).iloc[0]
    assert t["value"] == pytest.approx(2.0, abs=0.01)
    assert t["paired_value"] == pytest.approx(20.0, abs=0.2)
    assert t["verdict"] == claims.HOLDS
    assert t["paired_verdict"] == claims.DIRECTION_ONLY


# -- the protocol view: one action mode per set, one 15 min convention ---------------------

def _both_modes() -> pd.DataFrame:
    recs = []
    for mode, r in (("deterministic", -1.0), ("stochastic", -1.2)):
        for fid, aggs in (("1h", ("mean",)), ("15min", ("mean", "last"))):
            for agg in aggs:
                off = {"mean": 0.0, "last": -0.05}[agg] if fid == "15min" else 0.0
                recs.append({"algo": "vanilla", "train_seed": 0, "fidelity": fid,
                             "actions": mode, "reward_aggregation": agg, "reward_mean": r + off})
    # the RBC evaluated deterministically only, on every fidelity/convention
    for fid, agg in (("1h", "mean"), ("15min", "mean"), ("15min", "last")):
        recs.append({"algo": "rbc", "train_seed": None, "fidelity": fid, "actions": "deterministic",
                     "reward_aggregation": agg, "reward_mean": -1.3})
    # US-120 deterministic only
    recs.append({"algo": "vanilla", "train_seed": 0, "scenario_set": "us120", "scenario": "st1",
                 "actions": "deterministic", "reward_mean": -0.7})
    return episodes(recs)


def test_protocol_view_picks_one_mode_per_set_and_one_convention():
    view, used = scopes.protocol_view(_both_modes(), "stochastic", "last")
    assert used == {"actions": {"phi0": "stochastic", "us120": "deterministic"},
                    "aggregation": "last", "baselines_only": []}
    v = view[(view["scenario_set"] == "phi0") & (view["algo"] == "vanilla")]
    assert set(v["actions"]) == {"stochastic"}
    assert sorted(v["reward_mean"]) == pytest.approx([-1.25, -1.2])  # 15min last, 1h
    assert set(v["reward_aggregation"]) == {"last"}  # the 1 h episode relabelled to pair
    rbc = view[view["algo"] == "rbc"]
    assert len(rbc) == 2 and set(rbc["actions"]) == {"stochastic"}  # borrowed, relabelled
    drop = stats.drop_pairs(view, "vanilla")
    assert drop["drop_pct"].iloc[0] == pytest.approx(100 * 0.05 / 1.2)


def test_protocol_view_mean_convention_and_deterministic():
    view, used = scopes.protocol_view(_both_modes(), "deterministic", "mean")
    assert used["actions"]["phi0"] == "deterministic" and used["aggregation"] == "mean"
    v = view[(view["scenario_set"] == "phi0") & (view["algo"] == "vanilla")]
    assert sorted(v["reward_mean"]) == pytest.approx([-1.0, -1.0])
    assert len(view[view["algo"] == "rbc"]) == 2


def test_protocol_view_falls_back_to_what_was_evaluated():
    df = _both_modes()
    only_mean = df[~((df["fidelity"] == "15min") & (df["reward_aggregation"] == "last"))]
    _, used = scopes.protocol_view(only_mean, "stochastic", "last")
    assert used["aggregation"] == "mean"  # the only 15 min convention evaluated
    _, used = scopes.protocol_view(df[df["fidelity"] == "1h"], "stochastic", "last")
    assert used["aggregation"] is None
    with pytest.raises(ValueError, match="actions must be one of"):
        scopes.protocol_view(df, "greedy", "last")


def test_claims_table_shows_the_mean_convention_beside_the_original():
    df = _both_modes()
    view, _ = scopes.protocol_view(df, "stochastic", "last")
    mean_view, _ = scopes.protocol_view(df, "stochastic", "mean")
    t = claims.evaluate_claims(view, claims=(_claim("drop_vanilla"), _claim("plr_vs_vanilla_phi0")),
                               mean_convention=mean_view).set_index("key")
    assert t.loc["drop_vanilla", "value"] == pytest.approx(100 * 0.05 / 1.2)
    assert t.loc["drop_vanilla", "mean_convention_value"] == pytest.approx(0.0)
    assert t.loc["plr_vs_vanilla_phi0", "mean_convention"] == ""  # not a 15 min claim


# -- OU vs real -----------------------------------------------------------------------------

def test_ou_vs_real_correlations_and_ranking_agreement():
    rng = np.random.default_rng(0)
    recs = []
    level = {"vanilla": -1.0, "activeplr": -0.9, "rbc": -1.2, "random": -1.5}
    for i in range(8):
        site = rng.normal(0, 0.1)
        for algo, base in level.items():
            seed = None if algo in ("rbc", "random") else 0
            for weather, shift in (("ou", 0.0), ("real", -0.05)):
                recs.append({"algo": algo, "train_seed": seed, "scenario_set": "us120",
                             "scenario": f"st{i}", "weather": weather,
                             "reward_mean": base + site + shift + (0.3 * site if weather == "real"
                                                                   else 0.0)})
    both, agree = tables.ou_vs_real(episodes(recs))
    s = tables.ou_vs_real_summary(both).set_index(["statistic", "algo"])["value"]
    # real = ou - 0.05 + 0.3 site: a perfect linear relation per agent over stations
    assert s[("pearson_over_stations", "vanilla")] == pytest.approx(1.0)
    assert s[("spearman_over_stations", "rbc")] == pytest.approx(1.0)
    assert s[("ranking_spearman", "all")] == pytest.approx(1.0)
    assert s[("ranking_kendall", "all")] == pytest.approx(1.0)
    assert s[("same_best_agent", "all")] == 1.0
    assert agree["same_best"].all()
    # the real weather spreads the stations 1.3 times as far and shifts them by -0.05 + 0.3 site
    sites = both[both["algo"] == "vanilla"].set_index("scenario")["reward_ou"] + 1.0
    assert s[("std_over_stations_real", "rbc")] / s[("std_over_stations_ou", "rbc")] == \
        pytest.approx(1.3)
    assert s[("mean_difference_real_minus_ou", "random")] == pytest.approx(
        -0.05 + 0.3 * sites.mean())
    assert ("std_over_stations_ou", "all") not in s.index  # pooled levels would mix agents


def test_ou_vs_real_title_states_the_tracking_and_the_spread():
    both = pd.DataFrame({"algo": ["a"] * 4 + ["b"] * 4, "scenario": [f"s{i}" for i in range(4)] * 2,
                         "reward_ou": [-1.0, -1.1, -1.2, -1.3] * 2,
                         "reward_real": [-1.0, -1.2, -1.4, -1.6] * 2})
    assert titles.ou_vs_real(tables.ou_vs_real_summary(both), 4) == (
        "OU vs real weather: median r over stations 1.00, real spread 2.0× the surrogate's "
        "(4 stations)")
    assert "OU surrogate" in titles.ou_vs_real(tables.ou_vs_real_summary(both.iloc[:0]), 0)


def test_ou_vs_real_extremes_name_the_stations_furthest_off():
    recs = []
    for i, gap in enumerate([-0.3, -0.1, 0.0, 0.05, 0.2]):
        for algo in ("vanilla", "rbc"):
            for weather, r in (("ou", -1.0), ("real", -1.0 + gap)):
                recs.append({"algo": algo, "train_seed": 0 if algo == "vanilla" else None,
                             "scenario_set": "us120", "scenario": f"st{i}", "weather": weather,
                             "reward_mean": r})
    both, _ = tables.ou_vs_real(episodes(recs))
    ext = tables.ou_vs_real_extremes(both, n=2)
    assert list(ext["scenario"]) == ["st0", "st1", "st3", "st4"]
    assert list(ext["side"]) == ["lowest", "lowest", "highest", "highest"]
    assert ext["difference"].tolist() == pytest.approx([-0.3, -0.1, 0.05, 0.2])
    assert tables.ou_vs_real_extremes(both.iloc[:0]).empty


def test_ou_vs_real_ranking_that_disagrees():
    recs = []
    for i in range(4):
        for algo, ou, real in (("vanilla", -1.0, -1.4), ("activeplr", -0.9, -1.5),
                               ("rbc", -1.2, -1.1), ("random", -1.5, -1.6)):
            for w, r in (("ou", ou + 0.01 * i), ("real", real + 0.02 * i)):
                recs.append({"algo": algo, "train_seed": None if algo in ("rbc", "random") else 0,
                             "scenario_set": "us120", "scenario": f"st{i}", "weather": w,
                             "reward_mean": r})
    both, _ = tables.ou_vs_real(episodes(recs))
    s = tables.ou_vs_real_summary(both).set_index(["statistic", "algo"])["value"]
    # OU order: activeplr > vanilla > rbc > random; real: rbc > vanilla > activeplr > random
    assert s[("ranking_spearman", "all")] == pytest.approx(sps.spearmanr([1, 2, 3, 4],
                                                                         [3, 2, 1, 4])[0])
    assert s[("ranking_kendall", "all")] == pytest.approx(sps.kendalltau([1, 2, 3, 4],
                                                                         [3, 2, 1, 4])[0])
    assert s[("same_best_agent", "all")] == 0.0


def test_setup_names_the_code_versions_of_a_folder_resumed_over_commits():
    invs = [{"id": "a"}, {"id": "b", "code_version": {"describe": "abc1234"}},
            {"id": "c", "code_version": {"describe": "abc1234"}},
            {"id": "d", "code_version": {"describe": "def5678-dirty"}}]
    assert _invocation_versions(invocations_table(invs)) == ("; the invocations ran abc1234, def5678-dirty (1 earlier "
                                          "invocation(s) did not record theirs)")
    assert _invocation_versions(invocations_table(invs[:1])) == ""


def test_code_text_tells_changed_code_from_changed_outputs():
    base = {"version": "0.1.0", "describe": "abc1234-dirty", "commit": "abc1234" + "0" * 33}
    assert _code_text(base).endswith(f"commit={base['commit']}")  # not recorded: nothing said
    assert "no code file changed" in _code_text({**base, "changed_code": []})
    assert _code_text({**base, "changed_code": ["a.py", "b.py"]}).endswith(
        "code files changed from the commit: a.py, b.py")


def test_invocations_table_keeps_each_invocations_settings():
    invs = [{"id": "a", "start_time": "t0", "end_time": None, "wall_time_s": None, "to_run": 720,
             "argv": ["run", "--out", "r", "--agents", "runs/a", "rbc", "--scenarios", "phi0",
                      "extreme", "--fidelity", "1h"],
             "settings": {"fidelities": ["1h"], "seeds": [0, 1], "weather": "ou",
                          "reward_aggregation": "mean", "actions": "deterministic"}},
            {"id": "b", "start_time": "t1", "end_time": "t2", "wall_time_s": 7200.0, "to_run": 720,
             "ran": 720, "ok": 719, "failed": 1, "argv": ["run", "--scenarios", "us120"],
             "settings": {"fidelities": ["1h"], "seeds": [0], "weather": "real",
                          "actions": "stochastic"},
             "code_version": {"describe": "abc1234"}}]
    t = invocations_table(invs)
    assert t["scenarios"].tolist() == ["phi0 extreme", "us120"]
    assert t["agents"].tolist() == ["runs/a rbc", ""]
    assert t["wall_time_h"].isna().iloc[0] and t["wall_time_h"].iloc[1] == pytest.approx(2.0)
    assert t["ran"].isna().iloc[0] and t["failed"].iloc[1] == 1
    assert t["weather"].tolist() == ["ou", "real"] and t["seeds"].tolist() == ["0 1", "0"]
    assert t["code_version"].tolist()[1] == "abc1234"
    assert t["changed_code"].isna().all()  # neither invocation recorded it


# -- training milestones, ascent diagnostics, hyperparameters ------------------------------

def test_milestones_are_reached_or_not_yet():
    curves = pd.DataFrame({"panel": "phi0", "algo": "vanilla", "timesteps": [0, 262800, 525600],
                           "mean": [-1.0, -0.6, -0.5], "sem": [0.1, 0.05, 0.04], "n_seeds": 3})
    m = tables.milestone_rewards(curves).set_index("milestone")
    assert bool(m.loc[250_000, "reached"]) and m.loc[250_000, "mean"] == -1.0  # last eval <= 250k
    assert m.loc[500_000, "timesteps"] == 262800 and m.loc[500_000, "mean"] == -0.6
    assert not m.loc[1_000_000, "reached"] and np.isnan(m.loc[1_000_000, "mean"])


def test_milestones_follow_the_budget_the_curves_reach():
    # The 1 M zoo keeps its milestones; curves past its budget get the paper's 3 M in thirds.
    assert tables.milestones_for(1_051_200) == (250_000, 500_000, 1_000_000)
    assert tables.milestones_for(1_077_480) == (1_000_000, 2_000_000, 3_000_000)
    assert tables.milestones_for(float("nan")) == (250_000, 500_000, 1_000_000)  # no curve yet
    empty = pd.DataFrame(columns=["panel", "algo", "timesteps", "mean", "sem", "n_seeds"])
    assert tables.milestone_rewards(empty).empty
    curves = pd.DataFrame({"panel": "phi0", "algo": "vanilla", "timesteps": [0, 1_051_200, 2_102_400],
                           "mean": [-0.6, -0.5, -0.45], "sem": 0.01, "n_seeds": 3})
    m = tables.milestone_rewards(curves).set_index("milestone")
    assert list(m.index) == [1_000_000, 2_000_000, 3_000_000]
    assert m.loc[2_000_000, "mean"] == -0.5 and not m.loc[3_000_000, "reached"]


def test_ascent_diagnostics_average_levels_then_seeds():
    def run(dist):
        lv = pd.DataFrame({"timesteps": [0, 0, 26280], "source": "ascent",
                           "ascent_distance": dist, "ascent_regulariser": [0.1, 0.3, 0.2]})
        return RunInfo("x", None, levels=lv)
    runs = {"activerl-s0": run([0.0, 0.2, 0.4]), "activerl-s1": run([0.2, 0.4, 0.8]),
            "vanilla-s0": RunInfo("v", None, levels=pd.DataFrame({"timesteps": [0]}))}
    algo = {"activerl-s0": "activerl", "activerl-s1": "activerl", "vanilla-s0": "vanilla"}
    d = tables.ascent_diagnostics(runs, algo).set_index(["diagnostic", "timesteps"])
    assert d.loc[("ascent_distance", 0), "mean"] == pytest.approx(0.2)  # (0.1 + 0.3) / 2
    assert d.loc[("ascent_distance", 26280), "mean"] == pytest.approx(0.6)
    assert d.loc[("ascent_distance", 26280), "sem"] == pytest.approx(np.std([0.4, 0.8], ddof=1)
                                                                      / np.sqrt(2))
    assert d.loc[("ascent_distance", 0), "n_levels"] == 4
    assert set(d.reset_index()["algo"]) == {"activerl"}


def test_hyperparameter_tables_show_differences_once():
    def rj(algo, seed, **hp):
        return RunInfo(f"{algo}-s{seed}", None, run_json={
            "algo": algo, "seed": seed, "timesteps": 1_000_000,
            "hyperparameters": {"learning_rate": 5e-5, "gamma": 0.8, **hp}})
    runs = {r.agent: r for r in (rj("vanilla", 0, rho=None), rj("vanilla", 1, rho=None),
                                 rj("rplr", 0, rho=0.045), rj("activeplr", 0, rho=0.1),
                                 rj("activeplr", 1, rho=0.2))}
    res = Results(path=None, episodes=pd.DataFrame(), manifest={}, manifest_problem=None, runs=runs)
    differing, shared = hyperparameter_tables(res)
    assert list(differing["parameter"]) == ["rho"]
    row = differing.iloc[0]
    assert row["Vanilla RL"] == "null" and row["RPLR"] == "0.045"
    assert row["ActivePLR"] == "differs per seed: 0.1 / 0.2"
    assert set(shared["parameter"]) == {"learning_rate", "gamma", "timesteps (target)"}


def test_a_set_with_only_baselines_is_not_said_to_use_an_action_mode():
    from reports.sections import protocol_text

    recs = [{"algo": "rbc", "train_seed": None, "fidelity": "1h", "actions": "deterministic",
             "reward_aggregation": "mean", "reward_mean": -1.3}]
    _, used = scopes.protocol_view(episodes(recs), "stochastic", "last")
    assert used["baselines_only"] == ["phi0"]
    text = protocol_text(used)
    assert "phi0: no agent with a training seed" in text and "phi0: stochastic" not in text


# -- labelled variants (ablations) against their main runs --------------------------------------

def test_a_variant_is_its_algorithm_with_a_label():
    from reports.style import variant_of

    assert variant_of("activerl-firstobs") == "activerl"
    assert variant_of("activeplr-gamma0.005") == "activeplr"
    assert variant_of("activerl") is None and variant_of("rbc") is None
    assert variant_of("someone-elses") is None  # no variant of a known algorithm


def test_variants_are_compared_with_their_main_algorithm_and_beside_it_with_vanilla():
    # Variant: -0.9 / -1.1 on phi0 / drought for both seeds; main -1.0 / -1.2; vanilla -1.0 / -1.0.
    v = _hand("activerl-firstobs", {0: {"phi0": -0.9, "drought": -1.1}, 1: {"phi0": -0.9, "drought": -1.1}})
    m = _hand("activerl", {0: {"phi0": -1.0, "drought": -1.2}, 1: {"phi0": -1.0, "drought": -1.2}})
    van = _hand("vanilla", {0: {"phi0": -1.0, "drought": -1.0}, 1: {"phi0": -1.0, "drought": -1.0}})
    df = tables.variant_comparison(episodes(v + m + van)).set_index(["scope", "comparison"])
    assert list(df.columns[:2]) == ["variant", "main"] and len(df) == 6
    assert (df["variant"] == "activerl-firstobs").all() and (df["main"] == "activerl").all()
    assert df.loc[("phi0", "variant vs main"), "improvement_pct"] == pytest.approx(10.0)
    assert df.loc[("phi0", "variant vs vanilla"), "improvement_pct"] == pytest.approx(10.0)
    assert df.loc[("phi0", "main vs vanilla"), "improvement_pct"] == pytest.approx(0.0)
    # over both environments: means -1.0 (variant), -1.1 (main), -1.0 (vanilla)
    assert df.loc[("handcrafted", "variant vs main"), "improvement_pct"] == pytest.approx(100 * 0.1 / 1.1)
    assert df.loc[("handcrafted", "main vs vanilla"), "improvement_pct"] == pytest.approx(-10.0)
    assert df.loc[("handcrafted", "variant vs vanilla"), "improvement_pct"] == pytest.approx(0.0)
    # Without vanilla only the variant against its main algorithm; without the main, nothing.
    only = tables.variant_comparison(episodes(v + m))
    assert set(only["comparison"]) == {"variant vs main"} and len(only) == 2
    assert tables.variant_comparison(episodes(v + van)).empty
