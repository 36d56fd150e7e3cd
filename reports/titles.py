"""Figure titles: a conclusion only when the numbers support it (95 % Welch intervals).

Else a neutral description that says no clear conclusion was found.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from reports import stats
from reports.style import UNTRAINED, algo_label, scenario_label
from reports.tables import MEAN_OF_SIX
from weatherfit.fidelities import TRAINING_FIDELITY


def _leader(df: pd.DataFrame, key: str, higher: bool) -> tuple[str | None, bool]:
    """The best row's algo and whether it is clearly ahead of the runner-up.

    ``df`` has ``algo``, ``mean``, ``sem``, ``n_train_seeds``; ``higher`` says which is better.
    """
    d = df.dropna(subset=["mean"]).sort_values("mean", ascending=not higher)
    if len(d) == 0:
        return None, False
    if len(d) == 1:
        return str(d.iloc[0][key]), False
    a, b = d.iloc[0], d.iloc[1]
    clear = stats.clearly_different(a["mean"], a["sem"], int(a["n_train_seeds"]), b["mean"],
                                    b["sem"], int(b["n_train_seeds"]))
    return str(a[key]), clear


def training_curves(df: pd.DataFrame) -> str:
    """Title for the training curves (leader at the end on phi0)."""
    base = "Reward during training"
    d = df[df["panel"] == "phi0"]
    if d.empty:
        return base
    last = (d.sort_values("timesteps").groupby("algo").tail(1)
            .rename(columns={"n_seeds": "n_train_seeds"}))
    best, clear = _leader(last, "algo", higher=True)
    if clear:
        return f"{algo_label(best)} ends training with the highest reward on φ0"
    return base + " (no agent is clearly ahead on φ0 at the end)"


def per_scenario(df: pd.DataFrame, reference: str) -> str:
    """Title for the per-environment bars (which agent is clearly best where, at 1 h)."""
    hourly = df["fidelity"] == TRAINING_FIDELITY
    d = df[hourly] if hourly.any() else df
    scen = list(dict.fromkeys(d["scenario"]))
    wins: dict[str, list[str]] = {}
    for s in scen:
        best, clear = _leader(d[d["scenario"] == s], "algo", higher=True)
        if clear:
            wins.setdefault(best, []).append(s)
    if not wins:
        return "Mean reward per environment: no agent is clearly best in any environment"
    if len(wins) == 1 and len(next(iter(wins.values()))) == len(scen):
        return f"{algo_label(next(iter(wins)))} has the highest reward in every environment"
    who = reference if reference in wins else max(wins, key=lambda a: len(wins[a]))
    names = ", ".join(scenario_label(s) for s in wins[who])
    return (f"{algo_label(who)} clearly has the highest reward in {len(wins[who])} of "
            f"{len(scen)} environments ({names})")


def sim2real(df: pd.DataFrame) -> str:
    """Title for the Sim2Real figure (which trained agent loses least)."""
    d = df[~df["algo"].isin(UNTRAINED)].rename(columns={"drop_mean": "mean", "drop_sem": "sem"})
    best, clear = _leader(d, "algo", higher=False)
    if clear:
        v = float(d.loc[d["algo"] == best, "mean"].iloc[0])
        return (f"{algo_label(best)} loses the least reward of the trained agents in the "
                f"15 min simulation ({v:.1f} %)")
    return "Sim2Real: reward drop from the 1 h to the 15 min simulation " \
           "(no trained agent clearly loses least)"


def us120(summary: pd.DataFrame, reference: str) -> str:
    """Title for the US-120 distributions (median intervals above 0, wins)."""
    ref = algo_label(reference)
    if summary.empty:
        return f"Improvement of {ref} on the US configurations"
    n = int(summary["n_configs"].max())
    if (summary["wins"] == summary["n_configs"]).all():
        return f"{ref} beats every baseline on all {n} US configurations"
    above = summary[summary["ci_low"] > 0]
    if len(above) == len(summary):
        return f"{ref} improves on every baseline in the median US configuration"
    if len(above):
        return (f"{ref} improves on {len(above)} of {len(summary)} baselines in the median "
                "US configuration")
    return f"Improvement of {ref} over each baseline across {n} US configurations " \
           "(no baseline clearly beaten in the median)"


def us120_map(reference: str) -> str:
    """Title for the station map (descriptive)."""
    return f"Improvement of {algo_label(reference)} over each baseline, by station location"


def energy_comfort(ok_hand: pd.DataFrame) -> str:
    """Title for energy vs comfort: an agent clearly lowest on both (over the six environments)."""
    base = "HVAC energy against comfort-violation days"
    e = stats.group_summary(ok_hand, "energy_kwh", ["algo"]).set_index("algo")
    d = stats.group_summary(ok_hand, "comfort_violation_days", ["algo"]).set_index("algo")
    if len(e) < 2:
        return base
    for algo in e.index:
        others = [o for o in e.index if o != algo]
        ok = all(
            e.loc[algo, "mean"] < e.loc[o, "mean"] and d.loc[algo, "mean"] < d.loc[o, "mean"]
            and stats.clearly_different(*e.loc[algo, ["mean", "sem", "n_train_seeds"]],
                                        *e.loc[o, ["mean", "sem", "n_train_seeds"]])
            and stats.clearly_different(*d.loc[algo, ["mean", "sem", "n_train_seeds"]],
                                        *d.loc[o, ["mean", "sem", "n_train_seeds"]])
            for o in others)
        if ok:
            return f"{algo_label(algo)} uses the least energy and has the fewest violation days"
    return base + " (no agent is clearly best on both)"


def violation_days(df: pd.DataFrame) -> str:
    """Title for the violation-day bars (fewest over the six environments)."""
    d = df[df["scenario"] == MEAN_OF_SIX]
    best, clear = _leader(d, "algo", higher=False)
    if clear:
        return f"{algo_label(best)} has the fewest comfort-violation days over the environments"
    return "Comfort-violation days per environment (no agent clearly has the fewest)"


def ou_vs_real(summary: pd.DataFrame, n_stations: int) -> str:
    """Title for the OU-vs-real comparison: how closely and how widely the surrogate tracks.

    States the median over agents of the Pearson r over stations and of the ratio of the
    spreads over stations (real EPW / OU surrogate), read from
    :func:`reports.tables.ou_vs_real_summary`'s table.
    """
    per = summary[summary["algo"] != "all"].pivot_table(index="algo", columns="statistic",
                                                          values="value")
    need = {"pearson_over_stations", "std_over_stations_ou", "std_over_stations_real"}
    if per.empty or not need <= set(per.columns):
        return "Reward under the OU surrogate against the real weather"
    per = per[np.isfinite(per["pearson_over_stations"])]
    if per.empty:
        return "Reward under the OU surrogate against the real weather"
    spread = per["std_over_stations_real"] / per["std_over_stations_ou"]
    return (f"OU vs real weather: median r over stations "
            f"{per['pearson_over_stations'].median():.2f}, real spread "
            f"{spread.median():.1f}× the surrogate's ({n_stations} stations)")
