"""The tidy tables behind every figure (each written to ``tables/NAME.csv`` as plotted)."""
from __future__ import annotations

import numpy as np
import pandas as pd

from reports import scopes, stats
from reports.inputs import RunInfo
from reports.style import SCENARIO_ORDER, algo_order, scenario_order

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
    wanted = list(handcrafted or SCENARIO_ORDER)
    curves = {a: r.eval_curve for a, r in runs.items()
              if r.eval_curve is not None and not r.eval_curve.empty and a in agent_algo}
    if not curves:
        return pd.DataFrame(columns=["panel", "algo", "timesteps", "mean", "sem", "n_seeds"]), []
    common = [s for s in wanted if all(s in set(c["scenario"]) for c in curves.values())]
    per_run: dict[str, dict[str, pd.Series]] = {"phi0": {}, "handcrafted": {}}
    for agent, c in curves.items():
        pivot = c.pivot_table(index="timesteps", columns="scenario", values="reward_mean",
                              aggfunc="mean").sort_index()
        if "phi0" in pivot.columns:
            per_run["phi0"][agent] = pivot["phi0"].dropna()
        if common:
            per_run["handcrafted"][agent] = pivot[common].dropna().mean(axis=1)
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
    return df.sort_values("fidelity", key=lambda s: s.map({"1h": 0, "15min": 1}),
                          kind="stable").reset_index(drop=True)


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
        for fid, col in (("1h", "value_1h"), ("15min", "value_15min")):
            e = stats.mean_estimate(d, col)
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
    rows = ok[(ok["fidelity"] == scopes.TRAIN_FIDELITY) & (ok["weather"] == "ou")]
    keys = ["algo", "scenario_set", "scenario"]
    e = stats.group_summary(rows, "energy_kwh", keys)
    d = stats.group_summary(rows, "comfort_violation_days", keys)
    df = e.merge(d, on=keys + ["n_train_seeds"], suffixes=("_e", "_d"))
    df = df.rename(columns={"mean_e": "energy_kwh_mean", "sem_e": "energy_kwh_sem",
                            "mean_d": "violation_days_mean", "sem_d": "violation_days_sem"})
    df = df[keys + ["energy_kwh_mean", "energy_kwh_sem", "violation_days_mean",
                    "violation_days_sem", "n_train_seeds"]]
    return _ordered(df)


def violation_days(ok: pd.DataFrame) -> pd.DataFrame:
    """Comfort-violation days per algorithm and handcrafted environment, plus their mean.

    Returns
    -------
    DataFrame
        ``algo``, ``scenario`` (an environment or :data:`MEAN_OF_SIX`), ``mean``, ``sem``,
        ``n_train_seeds``.
    """
    rows = scopes.handcrafted(ok)
    df = stats.group_summary(rows, "comfort_violation_days", ["algo", "scenario"])
    overall = stats.group_summary(rows, "comfort_violation_days", ["algo"])
    overall.insert(1, "scenario", MEAN_OF_SIX)
    return _ordered(pd.concat([df, overall], ignore_index=True))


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
