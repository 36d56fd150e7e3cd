"""The tidy tables behind every figure (each written to ``tables/NAME.csv`` as plotted)."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from reports import scopes, stats
from reports.inputs import RunInfo
from reports.style import SCENARIO_ORDER, algo_order, scenario_order, variant_of
from weatherfit.fidelities import SIM2REAL_FIDELITY, TRAINING_FIDELITY, display_rank

#: Label of the "mean over the environments" group in per-scenario figures.
MEAN_OF_SIX = "mean of 6"


def _ordered(df: pd.DataFrame, scenario_col: str | None = "scenario") -> pd.DataFrame:
    """Sort rows by the paper's algorithm order (then scenario order)."""
    if df.empty:
        return df
    algos = {a: i for i, a in enumerate(algo_order(df["algo"]))}
    keys = [df["algo"].map(algos)]
    if scenario_col and scenario_col in df.columns:
        scen = {s: i for i, s in enumerate(scenario_order(df[scenario_col]) + [MEAN_OF_SIX])}
        keys.append(df[scenario_col].map(scen))
    order = np.lexsort(tuple(reversed([k.to_numpy() for k in keys])))
    return df.iloc[order].reset_index(drop=True)


def handcrafted_names(ok: pd.DataFrame) -> list[str]:
    """The handcrafted environments present in the results (phi0 first, paper order)."""
    return scenario_order(scopes.handcrafted(ok, None)["scenario"].unique())


def _curves_per_run(runs: dict[str, RunInfo], agent_algo: dict[str, str],
                    handcrafted: list[str] | None) -> tuple[dict[str, dict[str, pd.Series]], list[str]]:
    """Each run's curve per panel (timesteps -> reward) and the environments of panel B."""
    wanted = list(handcrafted or SCENARIO_ORDER)
    curves = {a: r.eval_curve for a, r in runs.items()
              if r.eval_curve is not None and not r.eval_curve.empty and a in agent_algo}
    per_run: dict[str, dict[str, pd.Series]] = {"phi0": {}, "handcrafted": {}}
    if not curves:
        return per_run, []
    common = [s for s in wanted if all(s in set(c["scenario"]) for c in curves.values())]
    for agent, c in curves.items():
        pivot = c.pivot_table(index="timesteps", columns="scenario", values="reward_mean",
                              aggfunc="mean").sort_index()
        if "phi0" in pivot.columns:
            per_run["phi0"][agent] = pivot["phi0"].dropna()
        if common:
            per_run["handcrafted"][agent] = pivot[common].dropna().mean(axis=1)
    return per_run, common


def training_curves_per_run(runs: dict[str, RunInfo], agent_algo: dict[str, str],
                            handcrafted: list[str] | None = None) -> pd.DataFrame:
    """Each run's own training curve, to its last evaluation (the seeds' mean stops at the shortest).

    Returns
    -------
    DataFrame
        ``panel`` ("phi0" or "handcrafted"), ``algo``, ``agent``, ``timesteps``, ``reward``
        (mean reward per hour; panel B: averaged over the environments
        :func:`training_curves` returns).
    """
    per_run, _ = _curves_per_run(runs, agent_algo, handcrafted)
    rows = [{"panel": panel, "algo": agent_algo[agent], "agent": agent, "timesteps": t, "reward": r}
            for panel, series in per_run.items() for agent, s in sorted(series.items())
            for t, r in s.items()]
    df = pd.DataFrame(rows, columns=["panel", "algo", "agent", "timesteps", "reward"])
    return _ordered(df, None)


def training_curves(runs: dict[str, RunInfo], agent_algo: dict[str, str],
                    handcrafted: list[str] | None = None) -> tuple[pd.DataFrame, list[str]]:
    """Reward during training, mean ± SEM across the seeds of each algorithm.

    Parameters
    ----------
    runs : dict
        Agent name -> run folder info (``eval_curve`` with timesteps, scenario, reward_mean).
    agent_algo : dict
        Agent name -> algorithm.
    handcrafted : list of str, optional
        Environments averaged in panel B (default: the paper's six).

    Returns
    -------
    DataFrame
        ``panel`` ("phi0" or "handcrafted"), ``algo``, ``timesteps``, ``mean``, ``sem``,
        ``n_seeds``. Seeds evaluated at different timesteps are linearly interpolated onto the
        union of their timesteps within the range they all cover.
    list of str
        The environments averaged in panel B (those every run's curve has).
    """
    per_run, common = _curves_per_run(runs, agent_algo, handcrafted)
    if not common and not per_run["phi0"]:
        return pd.DataFrame(columns=["panel", "algo", "timesteps", "mean", "sem", "n_seeds"]), []
    rows = []
    for panel, series in per_run.items():
        by_algo: dict[str, list[pd.Series]] = {}
        for agent, s in series.items():
            if len(s):
                by_algo.setdefault(agent_algo[agent], []).append(s)
        for algo, ss in by_algo.items():
            lo = max(s.index.min() for s in ss)
            hi = min(s.index.max() for s in ss)
            grid = np.unique(np.concatenate([s.index.to_numpy(float) for s in ss]))
            grid = grid[(grid >= lo) & (grid <= hi)]
            mat = np.vstack([np.interp(grid, s.index.to_numpy(float), s.to_numpy(float))
                             for s in ss])
            n = mat.shape[0]
            sem = mat.std(axis=0, ddof=1) / np.sqrt(n) if n >= 2 else np.full(len(grid), np.nan)
            rows += [{"panel": panel, "algo": algo, "timesteps": t, "mean": m, "sem": e,
                      "n_seeds": n} for t, m, e in zip(grid, mat.mean(axis=0), sem, strict=False)]
    df = pd.DataFrame(rows, columns=["panel", "algo", "timesteps", "mean", "sem", "n_seeds"])
    return _ordered(df, None), common


def per_scenario_rewards(ok: pd.DataFrame) -> pd.DataFrame:
    """Mean reward ± SEM over training seeds per algorithm, handcrafted environment, fidelity.

    Returns
    -------
    DataFrame
        ``algo``, ``scenario``, ``fidelity``, ``mean``, ``sem``, ``n_train_seeds``.
    """
    rows = scopes.handcrafted(ok, None)
    df = _ordered(stats.group_summary(rows, "reward_mean", ["algo", "scenario", "fidelity"]))
    return df.sort_values("fidelity", key=lambda s: s.map(display_rank), kind="stable").reset_index(drop=True)


def sim2real(ok: pd.DataFrame) -> pd.DataFrame:
    """Sim2Real drop per algorithm over the handcrafted environments, and the rewards behind it.

    Returns
    -------
    DataFrame
        ``algo``, ``drop_mean``, ``drop_sem``, ``n_train_seeds``, ``n_pairs``,
        ``reward_1h_mean``/``_sem``, ``reward_15min_mean``/``_sem`` (means over the paired
        episodes of each training seed, then over seeds).
    """
    rows = scopes.handcrafted(ok, None)
    out = []
    for algo in algo_order(rows["algo"].unique()):
        d = stats.drop_pairs(rows, algo)
        est = stats.mean_estimate(d, "drop_pct")
        if est is None:
            continue
        rec = {"algo": algo, "drop_mean": est.value, "drop_sem": est.sem,
               "n_train_seeds": est.n_units, "n_pairs": est.n_pairs}
        for fid in (TRAINING_FIDELITY, SIM2REAL_FIDELITY):
            e = stats.mean_estimate(d, f"value_{fid}")
            rec[f"reward_{fid}_mean"], rec[f"reward_{fid}_sem"] = e.value, e.sem
        out.append(rec)
    return pd.DataFrame(out, columns=[
        "algo", "drop_mean", "drop_sem", "n_train_seeds", "n_pairs", "reward_1h_mean",
        "reward_1h_sem", "reward_15min_mean", "reward_15min_sem"])


def us120_improvement(ok: pd.DataFrame, reference: str,
                      baselines: list[str]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Relative improvement of the reference agent over each baseline on every US configuration.

    Parameters
    ----------
    ok : DataFrame
        Finished episodes.
    reference : str
        Algorithm (or agent) whose improvement is shown.
    baselines : list of str
        Algorithms compared against.

    Returns
    -------
    DataFrame
        Per configuration: ``baseline``, ``scenario``, ``station``, ``latitude``, ``longitude``,
        ``improvement_pct`` (mean over the reference's training seeds and evaluation seeds),
        ``n_pairs``.
    DataFrame
        Per baseline: ``baseline``, ``median``, ``ci_low``, ``ci_high`` (bootstrap),
        ``wins``, ``n_configs``, ``win_share_pct``, ``mean``.
    """
    rows = scopes.us120(ok)
    per, summ = [], []
    for b in baselines:
        p = stats.improvement_pairs(rows, reference, b)
        if p.empty:
            continue
        m = p.groupby("scenario").agg(
            station=("station", "first"), latitude=("latitude", "first"),
            longitude=("longitude", "first"), improvement_pct=(stats.IMPROVEMENT, "mean"),
            n_pairs=(stats.IMPROVEMENT, "size")).reset_index()
        m.insert(0, "baseline", b)
        per.append(m)
        est = stats.median_estimate(p, stats.IMPROVEMENT)
        wins = int((m["improvement_pct"] > 0).sum())
        summ.append({"baseline": b, "median": est.value, "ci_low": est.ci_low,
                     "ci_high": est.ci_high, "wins": wins, "n_configs": len(m),
                     "win_share_pct": 100.0 * wins / len(m),
                     "mean": float(m["improvement_pct"].mean())})
    per_df = pd.concat(per, ignore_index=True) if per else pd.DataFrame(columns=[
        "baseline", "scenario", "station", "latitude", "longitude", "improvement_pct",
        "n_pairs"])
    return per_df, pd.DataFrame(summ, columns=[
        "baseline", "median", "ci_low", "ci_high", "wins", "n_configs", "win_share_pct", "mean"])


def energy_comfort(ok: pd.DataFrame) -> pd.DataFrame:
    """HVAC energy and comfort-violation days per algorithm and environment (1 h, OU weather).

    Returns
    -------
    DataFrame
        ``algo``, ``scenario_set``, ``scenario``, ``energy_kwh_mean``/``_sem``,
        ``violation_days_mean``/``_sem``, ``n_train_seeds``.
    """
    rows = ok[(ok["fidelity"] == TRAINING_FIDELITY) & (ok["weather"] == "ou")]
    keys = ["algo", "scenario_set", "scenario"]
    e = stats.group_summary(rows, "energy_kwh", keys)
    d = stats.group_summary(rows, "comfort_violation_days", keys)
    df = e.merge(d, on=keys + ["n_train_seeds"], suffixes=("_e", "_d"))
    df = df.rename(columns={"mean_e": "energy_kwh_mean", "sem_e": "energy_kwh_sem",
                            "mean_d": "violation_days_mean", "sem_d": "violation_days_sem"})
    df = df[keys + ["energy_kwh_mean", "energy_kwh_sem", "violation_days_mean",
                    "violation_days_sem", "n_train_seeds"]]
    return _ordered(df)


def violation_days(ok: pd.DataFrame, metric: str = "comfort_violation_days") -> pd.DataFrame:
    """Comfort violations per algorithm and handcrafted environment (1 h), plus their mean.

    Parameters
    ----------
    ok : DataFrame
        Finished episodes.
    metric : str
        ``comfort_violation_days`` (days with any occupied hour of PPD > 20 %) or
        ``comfort_violation_pct`` (the paper's comfort violation time: % of occupied hours).

    Returns
    -------
    DataFrame
        ``algo``, ``scenario`` (an environment or :data:`MEAN_OF_SIX`), ``mean``, ``sem``,
        ``n_train_seeds``.
    """
    rows = scopes.handcrafted(ok)
    df = stats.group_summary(rows, metric, ["algo", "scenario"])
    overall = stats.group_summary(rows, metric, ["algo"])
    overall.insert(1, "scenario", MEAN_OF_SIX)
    return _ordered(pd.concat([df, overall], ignore_index=True))


#: Training budgets at which the report is rebuilt (issue: 250 k, 500 k and 1 M steps).
MILESTONES: tuple[int, ...] = (250_000, 500_000, 1_000_000)
#: The milestones of a zoo trained past 1 M steps: the paper's 3 M budget in thirds (issue 30).
PAPER_BUDGET_MILESTONES: tuple[int, ...] = (1_000_000, 2_000_000, 3_000_000)
#: The 1 M zoo's budget, rounded up to whole updates (40 of 26,280 steps).
ONE_MILLION_BUDGET = 1_051_200


def milestones_for(max_timesteps: float) -> tuple[int, ...]:
    """The milestones a report marks, given how far its training curves go.

    Parameters
    ----------
    max_timesteps : float
        The last training step of any curve (NaN: no curve).

    Returns
    -------
    tuple of int
        :data:`MILESTONES` for curves up to the 1 M budget (:data:`ONE_MILLION_BUDGET`) or
        none at all, :data:`PAPER_BUDGET_MILESTONES` beyond it.
    """
    if math.isnan(max_timesteps) or max_timesteps <= ONE_MILLION_BUDGET:
        return MILESTONES
    return PAPER_BUDGET_MILESTONES


def milestone_rewards(curves: pd.DataFrame, milestones: tuple[int, ...] | None = None) -> pd.DataFrame:
    """The training curves' reward at each milestone an algorithm's seeds all reached.

    Parameters
    ----------
    curves : DataFrame
        :func:`training_curves`'s table (panel, algo, timesteps, mean, sem, n_seeds).
    milestones : tuple of int, optional
        Timesteps (default: :func:`milestones_for` the curves' last step).

    Returns
    -------
    DataFrame
        ``panel``, ``algo``, ``milestone``, ``reached`` (the seeds' common curve reaches it),
        ``timesteps`` (the last evaluation at or before the milestone), ``mean``, ``sem``,
        ``n_seeds``; not-reached milestones have NaN values.
    """
    if milestones is None:
        milestones = milestones_for(float(curves["timesteps"].max()) if len(curves) else math.nan)
    rows = []
    for (panel, algo), g in curves.groupby(["panel", "algo"], sort=False):
        g = g.sort_values("timesteps")
        for m in milestones:
            reached = bool(g["timesteps"].max() >= m)
            at = g[g["timesteps"] <= m].tail(1) if reached else g.iloc[0:0]
            rows.append({"panel": panel, "algo": algo, "milestone": m, "reached": reached,
                         "timesteps": float(at["timesteps"].iloc[0]) if len(at) else np.nan,
                         "mean": float(at["mean"].iloc[0]) if len(at) else np.nan,
                         "sem": float(at["sem"].iloc[0]) if len(at) else np.nan,
                         "n_seeds": int(g["n_seeds"].iloc[0])})
    return pd.DataFrame(rows, columns=["panel", "algo", "milestone", "reached", "timesteps", "mean",
                                       "sem", "n_seeds"])


#: levels.csv columns written by the ascent (ActiveRL / ActivePLR) per proposed level.
ASCENT_COLUMNS: tuple[str, ...] = ("ascent_uncertainty_phi0", "ascent_uncertainty_end",
                                   "ascent_grad_norm_phi0", "ascent_regulariser", "ascent_distance")


def ascent_diagnostics(runs: dict[str, RunInfo], agent_algo: dict[str, str]) -> pd.DataFrame:
    """The ascent diagnostics of levels.csv over training, mean ± SEM over seeds per round.

    Each run's rows that carry ascent diagnostics (levels proposed by the gradient ascent) are
    averaged per training timestep (the round's start), then over the algorithm's seeds at
    each timestep that seeds share.

    Parameters
    ----------
    runs : dict
        Agent name -> run folder info (``levels``).
    agent_algo : dict
        Agent name -> algorithm.

    Returns
    -------
    DataFrame
        ``algo``, ``diagnostic`` (a levels.csv column), ``timesteps``, ``mean``, ``sem``,
        ``n_seeds``, ``n_levels`` (levels averaged).
    """
    per_run = []
    for agent, r in runs.items():
        lv = r.levels
        if lv is None or lv.empty or agent not in agent_algo:
            continue
        cols = [c for c in ASCENT_COLUMNS if c in lv.columns]
        if not cols:
            continue
        d = lv[["timesteps", *cols]].apply(pd.to_numeric, errors="coerce")
        d = d.dropna(subset=cols, how="all")
        if d.empty:
            continue
        long = d.melt(id_vars="timesteps", var_name="diagnostic", value_name="value").dropna()
        g = long.groupby(["diagnostic", "timesteps"])["value"].agg(["mean", "size"]).reset_index()
        g["agent"], g["algo"] = agent, agent_algo[agent]
        per_run.append(g)
    cols = ["algo", "diagnostic", "timesteps", "mean", "sem", "n_seeds", "n_levels"]
    if not per_run:
        return pd.DataFrame(columns=cols)
    allr = pd.concat(per_run, ignore_index=True)
    out = allr.groupby(["algo", "diagnostic", "timesteps"]).agg(
        n_seeds=("mean", "size"), n_levels=("size", "sum"),
        sem=("mean", lambda v: v.std(ddof=1) / np.sqrt(len(v)) if len(v) > 1 else np.nan),
        mean=("mean", "mean")).reset_index()
    return _ordered(out[cols], None)


def ou_vs_real(ok: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """How well the OU surrogate stands in for each station's real weather (US configurations).

    Returns
    -------
    DataFrame
        Per algorithm and station: ``algo``, ``scenario``, ``reward_ou``, ``reward_real``.
    DataFrame
        Per station: ``scenario``, ``spearman`` (rank agreement of the algorithms' mean rewards
        under OU and real weather), ``same_best`` (the same algorithm is best under both),
        ``n_algos``.
    """
    ou, real = scopes.us120(ok, "ou"), scopes.us120(ok, "real")
    cols = ["algo", "scenario", "reward_ou", "reward_real"]
    if ou.empty or real.empty:
        return pd.DataFrame(columns=cols), pd.DataFrame(
            columns=["scenario", "spearman", "same_best", "n_algos"])
    mo = ou.groupby(["algo", "scenario"])["reward_mean"].mean().rename("reward_ou")
    mr = real.groupby(["algo", "scenario"])["reward_mean"].mean().rename("reward_real")
    both = pd.concat([mo, mr], axis=1, join="inner").reset_index()
    agree = []
    for scen, g in both.groupby("scenario"):
        if len(g) < 2:
            continue
        rho = g["reward_ou"].rank().corr(g["reward_real"].rank())
        best_same = g.loc[g["reward_ou"].idxmax(), "algo"] == g.loc[g["reward_real"].idxmax(),
                                                                       "algo"]
        agree.append({"scenario": scen, "spearman": float(rho), "same_best": bool(best_same),
                      "n_algos": len(g)})
    return _ordered(both[cols]), pd.DataFrame(
        agree, columns=["scenario", "spearman", "same_best", "n_algos"])


def ou_vs_real_extremes(both: pd.DataFrame, n: int = 5) -> pd.DataFrame:
    """The stations where the OU surrogate is furthest from the real weather, on each side.

    Parameters
    ----------
    both : DataFrame
        :func:`ou_vs_real`'s per algorithm and station table.
    n : int
        Stations per side.

    Returns
    -------
    DataFrame
        ``scenario``, ``reward_ou``, ``reward_real`` (means over the agents evaluated under both
        on that station), ``difference`` (real − OU), ``side`` (``lowest`` for the ``n`` most
        negative differences, ``highest`` for the ``n`` most positive), most negative first.
    """
    cols = ["scenario", "reward_ou", "reward_real", "difference", "side"]
    if both.empty:
        return pd.DataFrame(columns=cols)
    per = both.groupby("scenario")[["reward_ou", "reward_real"]].mean()
    per["difference"] = per["reward_real"] - per["reward_ou"]
    per = per.sort_values("difference").reset_index()
    k = min(n, len(per) // 2)
    low = per.head(k).assign(side="lowest")
    high = per.tail(k).assign(side="highest")
    return pd.concat([low, high], ignore_index=True)[cols]


def ou_vs_real_summary(both: pd.DataFrame) -> pd.DataFrame:
    """How far the OU surrogate stands in for real weather, as tidy statistics.

    Parameters
    ----------
    both : DataFrame
        :func:`ou_vs_real`'s per algorithm and station table (``reward_ou``, ``reward_real``).

    Returns
    -------
    DataFrame
        ``statistic``, ``algo`` (an algorithm, or ``all``), ``value``, ``n``:

        - ``pearson_over_stations`` / ``spearman_over_stations``: per agent, the correlation
          over stations of its reward under OU and under the real EPW (all agents pooled in
          ``all``); n = stations;
        - ``ranking_spearman`` / ``ranking_kendall``: agreement of the agents' ranking by mean
          reward over the stations evaluated under both; n = agents;
        - ``same_best_agent``: 1 when the same agent is best under both, else 0;
        - ``mean_reward_ou`` / ``mean_reward_real``: each agent's mean over those stations;
        - ``std_over_stations_ou`` / ``std_over_stations_real``: per agent, the spread of its
          reward over stations under each weather (how much of the climates' differences the
          surrogate keeps); n = stations;
        - ``mean_difference_real_minus_ou``: per agent, the mean over stations of reward under
          the real EPW minus reward under OU (reward per hour, dimensionless); n = stations.
    """
    from scipy import stats as sps

    rows: list[dict] = []
    if both.empty:
        return pd.DataFrame(rows, columns=["statistic", "algo", "value", "n"])

    def corr(g: pd.DataFrame, algo: str) -> None:
        n = len(g)
        ok = n >= 3 and g["reward_ou"].nunique() > 1 and g["reward_real"].nunique() > 1
        rows.append({"statistic": "pearson_over_stations", "algo": algo, "n": n,
                     "value": float(g["reward_ou"].corr(g["reward_real"])) if ok else np.nan})
        rows.append({"statistic": "spearman_over_stations", "algo": algo, "n": n,
                     "value": float(sps.spearmanr(g["reward_ou"], g["reward_real"])[0]) if ok
                     else np.nan})
        if algo == "all":
            return  # a spread or shift pooled over agents mixes the agents' levels
        for weather in ("ou", "real"):
            rows.append({"statistic": f"std_over_stations_{weather}", "algo": algo, "n": n,
                         "value": float(g[f"reward_{weather}"].std(ddof=1)) if n > 1 else np.nan})
        rows.append({"statistic": "mean_difference_real_minus_ou", "algo": algo, "n": n,
                     "value": float((g["reward_real"] - g["reward_ou"]).mean())})

    for algo in algo_order(both["algo"].unique()):
        corr(both[both["algo"] == algo], algo)
    corr(both, "all")
    # Ranking of agents: on the stations every agent has under both weathers.
    wide_ou = both.pivot_table(index="scenario", columns="algo", values="reward_ou")
    wide_real = both.pivot_table(index="scenario", columns="algo", values="reward_real")
    common = wide_ou.dropna().index.intersection(wide_real.dropna().index)
    m_ou, m_real = wide_ou.loc[common].mean(), wide_real.loc[common].mean()
    n_agents = len(m_ou)
    for algo in algo_order(m_ou.index):
        rows.append({"statistic": "mean_reward_ou", "algo": algo, "value": float(m_ou[algo]),
                     "n": len(common)})
        rows.append({"statistic": "mean_reward_real", "algo": algo, "value": float(m_real[algo]),
                     "n": len(common)})
    enough = n_agents >= 3 and len(common) > 0
    rows.append({"statistic": "ranking_spearman", "algo": "all", "n": n_agents,
                 "value": float(sps.spearmanr(m_ou, m_real)[0]) if enough else np.nan})
    rows.append({"statistic": "ranking_kendall", "algo": "all", "n": n_agents,
                 "value": float(sps.kendalltau(m_ou, m_real)[0]) if enough else np.nan})
    rows.append({"statistic": "same_best_agent", "algo": "all", "n": n_agents,
                 "value": float(m_ou.idxmax() == m_real.idxmax()) if n_agents and len(common)
                 else np.nan})
    return pd.DataFrame(rows, columns=["statistic", "algo", "value", "n"])



#: The algorithm every variant and its main algorithm are also compared with.
VARIANT_REFERENCE = "vanilla"
#: Columns of :func:`variant_comparison`.
VARIANT_COLUMNS = ("variant", "main", "scope", "comparison", "agent", "baseline", "improvement_pct",
                   "ci_low", "ci_high", "n_units", "interval_excludes_0", "method")


def variant_comparison(ok: pd.DataFrame, reference: str = VARIANT_REFERENCE) -> pd.DataFrame:
    """Each labelled variant (an ablation's runs) against its main algorithm and against ``reference``.

    For a variant V of algorithm A (``activerl-firstobs`` of ``activerl``), on φ0 and on the
    six handcrafted environments at the training fidelity: V against A, and, when
    ``reference`` (vanilla) was evaluated and is not A, V against it and A against it, so a
    variant's gain over vanilla stands beside its main algorithm's. Each is the paper's
    relative improvement of means (:func:`reports.stats.ratio_of_means_improvement`: the
    claims' measure) with its 95 % interval over training seeds.

    Parameters
    ----------
    ok : DataFrame
        Finished episodes of the report's view (one action mode, one 15 min convention).
    reference : str
        The algorithm both are also compared with.

    Returns
    -------
    DataFrame
        :data:`VARIANT_COLUMNS`, one row per (variant, scope, comparison) that has episodes on
        both sides; empty when there is no variant of an evaluated algorithm.
    """
    algos = set(ok["algo"].unique()) if len(ok) else set()
    rows = []
    for variant in algo_order(algos):
        main = variant_of(variant)
        if main is None or main not in algos:
            continue
        pairs = [("variant vs main", variant, main)]
        if reference in algos and reference != main:
            pairs += [("variant vs " + reference, variant, reference), ("main vs " + reference, main, reference)]
        for scope, scoped in (("phi0", scopes.phi0(ok, TRAINING_FIDELITY)),
                              ("handcrafted", scopes.handcrafted(ok, TRAINING_FIDELITY))):
            for comparison, a, b in pairs:
                est = stats.ratio_of_means_improvement(scoped, a, b)
                if est is None:
                    continue
                rows.append({"variant": variant, "main": main, "scope": scope, "comparison": comparison,
                             "agent": a, "baseline": b, "improvement_pct": est.value, "ci_low": est.ci_low,
                             "ci_high": est.ci_high, "n_units": est.n_units,
                             "interval_excludes_0": est.excludes_zero(), "method": est.method})
    return pd.DataFrame(rows, columns=list(VARIANT_COLUMNS))
