"""The leaderboard, the report's first section: every agent ranked per scenario set, with intervals.

It reads any results folder (the paper's algorithms, the baselines, anyone's own agents): per
scenario set, fidelity and weather, each algorithm (its training seeds pooled) is ranked by
its mean reward per hour on the episodes every agent of that group played (the same
scenarios, evaluation seeds and episode settings: common random numbers), with a 95 % t
interval over its training seeds when it has two or more, else over the evaluation seeds
when there are two or more, else none (the row says which condition was not met).
Every label is computed from the episodes.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from reports.document import Heading, Paragraph, Table
from reports.stats import CONFIDENCE, clearly_different
from reports.style import algo_label, algo_order
from weatherfit.fidelities import display_rank
from weatherfit.scenarios import SCENARIO_SETS

#: The ranked metric: the mean hourly reward of an episode (higher is better).
METRIC = "reward_mean"
#: What makes two episodes the same weather and the same task (besides the agent).
EPISODE_KEYS = ("scenario", "eval_seed", "episode_days", "start_day", "reward_aggregation", "actions")
GROUP_KEYS = ("scenario_set", "fidelity", "weather")


def _episode_id(df: pd.DataFrame) -> pd.Series:
    cols = [c for c in EPISODE_KEYS if c in df.columns]
    return df[cols].map(str).agg("|".join, axis=1)  # NaN and None become text too


def _t_half(sem: float, n: int) -> float:
    from scipy import stats as sps

    return float(sps.t.ppf(0.5 + CONFIDENCE / 2, n - 1)) * sem


def _entry(rows: pd.DataFrame) -> dict:
    """One algorithm's line: mean, interval and over what."""
    seeds = rows["train_seed"].dropna().unique()
    n_agents = rows["agent"].nunique()
    if n_agents >= 2:
        units, kind = rows.groupby("agent")[METRIC].mean(), "training seeds"
    else:
        units, kind = rows.groupby("eval_seed")[METRIC].mean(), "evaluation seeds"
    n = len(units)
    mean = float(units.mean())
    if n >= 2:
        sem = float(units.std(ddof=1) / np.sqrt(n))
        half = _t_half(sem, n)
        lo, hi, over = mean - half, mean + half, f"{n} {kind}"
    else:
        sem, lo, hi = float("nan"), float("nan"), float("nan")
        over = ("none: one training seed and one evaluation seed" if n_agents < 2
                else f"none: one {kind[:-1]}")
    return {"algo": rows["algo"].iloc[0], "agents": n_agents, "training_seeds": len(seeds),
            "eval_seeds": int(rows["eval_seed"].nunique()), "episodes": len(rows), "reward_mean": mean,
            "sem": sem, "ci_low": lo, "ci_high": hi, "interval_over": over, "n_units": n,
            "energy_kwh": float(rows["energy_kwh"].mean()) if "energy_kwh" in rows else float("nan"),
            "comfort_violation_pct": (float(rows["comfort_violation_pct"].mean())
                                      if "comfort_violation_pct" in rows else float("nan"))}


def _group_order(groups: list[tuple]) -> list[tuple]:
    sets = {s: k for k, s in enumerate(SCENARIO_SETS)}
    return sorted(groups, key=lambda g: (sets.get(g[0], len(sets)), str(g[0]), display_rank(g[1]), str(g[1]),
                                         str(g[2])))


def leaderboard_table(ok: pd.DataFrame) -> pd.DataFrame:
    """The ranking of every algorithm per scenario set, fidelity and weather.

    Parameters
    ----------
    ok : DataFrame
        Finished episodes (``evaluation.schema`` columns), one consistent view of them.

    Returns
    -------
    DataFrame
        One row per (group, algorithm): ``rank`` (1 = best mean reward per hour), the
        counts, ``reward_mean`` with ``sem``, ``ci_low``/``ci_high`` (NaN without an
        interval) and ``interval_over``, mean ``energy_kwh`` and ``comfort_violation_pct``,
        ``common_episodes`` (the episodes every agent of the group played, the ones
        ranked; ``paired`` False when there were none and each ranks on its own) and
        ``ahead_of_next`` (its 95 % Welch interval against the next one excludes 0).
    """
    out = []
    if ok.empty:
        return pd.DataFrame()
    ok = ok.assign(_episode=_episode_id(ok))
    for key, g in ok.groupby(list(GROUP_KEYS), sort=False, dropna=False):
        per_agent = [set(a["_episode"]) for _, a in g.groupby("agent")]
        common = set.intersection(*per_agent) if per_agent else set()
        paired = bool(common)
        rows = g[g["_episode"].isin(common)] if paired else g
        entries = [_entry(rows[rows["algo"] == a]) for a in algo_order(rows["algo"].unique())]
        entries.sort(key=lambda e: -e["reward_mean"])
        for k, e in enumerate(entries):
            nxt = entries[k + 1] if k + 1 < len(entries) else None
            # No claim without an interval on both sides: None (shown blank) then.
            e["ahead_of_next"] = (None if nxt is None or min(e["n_units"], nxt["n_units"]) < 2 else clearly_different(
                e["reward_mean"], e["sem"], e["n_units"], nxt["reward_mean"], nxt["sem"], nxt["n_units"]))
        ranks = pd.Series([e["reward_mean"] for e in entries]).rank(ascending=False, method="min")
        for e, r in zip(entries, ranks, strict=True):
            out.append({**dict(zip(GROUP_KEYS, key, strict=True)), "rank": int(r), **e,
                        "common_episodes": len(common), "paired": paired})
    table = pd.DataFrame(out)
    order = _group_order(list(dict.fromkeys(zip(*(table[k] for k in GROUP_KEYS), strict=True))))
    pos = {g: i for i, g in enumerate(order)}
    table["_g"] = [pos[g] for g in zip(*(table[k] for k in GROUP_KEYS), strict=True)]
    return table.sort_values(["_g", "rank"], kind="stable").drop(columns=["_g", "n_units"]).reset_index(drop=True)


def _fmt(v: float, digits: int = 4) -> str:
    return "" if not np.isfinite(v) else f"{v:.{digits}f}"


def _display(g: pd.DataFrame) -> pd.DataFrame:
    def interval(r) -> str:
        return f"[{_fmt(r.ci_low)}, {_fmt(r.ci_high)}] over {r.interval_over}" if np.isfinite(r.ci_low) \
            else f"{r.interval_over}"

    def ahead(v) -> str:
        return "" if v is None or (isinstance(v, float) and np.isnan(v)) else ("yes" if v else "no")

    return pd.DataFrame({
        "rank": g["rank"].astype(int),
        "agent (algorithm)": g["algo"].map(algo_label),
        "training seeds": g["training_seeds"].astype(int),
        "episodes": g["episodes"].astype(int),
        "reward per hour": g["reward_mean"].map(_fmt),
        f"{CONFIDENCE * 100:.0f} % interval": [interval(r) for r in g.itertuples()],
        "ahead of the next (95 % Welch)": g["ahead_of_next"].map(ahead),
        "energy (kWh)": g["energy_kwh"].map(lambda v: _fmt(v, 1)),
        "comfort violation (% of occupied hours)": g["comfort_violation_pct"].map(lambda v: _fmt(v, 1)),
    })


def section(ok: pd.DataFrame, w, protocol_sentence: str = "") -> list:
    """The leaderboard blocks: a heading, how it is ranked, one table per scenario set, fidelity and weather.

    Parameters
    ----------
    ok : DataFrame
        The report's view of the finished episodes.
    w : reports.build.Writer
        Writes ``tables/leaderboard.csv``.
    protocol_sentence : str
        Which episodes the view holds (action mode, 15 min convention).
    """
    table = leaderboard_table(ok)
    blocks: list = [Heading("Leaderboard")]
    if table.empty:
        return blocks + [Paragraph("No finished episodes: nothing to rank.")]
    path = w.table("leaderboard", table)
    blocks.append(Paragraph(
        "Every agent ranked by its mean reward per hour (higher is better; an episode's reward is "
        "the mean of its hourly rewards), per scenario set, fidelity and weather, on the episodes "
        "every agent of that group played: the same scenarios, evaluation seeds and episode "
        "settings, so the same weather noise. An algorithm with several training seeds is one "
        f"line: its {CONFIDENCE * 100:.0f} % t interval is over its training seeds (each seed's mean over "
        "the episodes); with one training seed over the evaluation seeds (each seed's mean over "
        "the scenarios); otherwise there is none, and the row says why. 'Ahead of the next': a "
        f"{CONFIDENCE * 100:.0f} % Welch interval of the difference to the next line excludes 0 (never "
        "claimed without intervals on both)." + (" " + protocol_sentence if protocol_sentence else "")))
    for key, g in table.groupby(list(GROUP_KEYS), sort=False, dropna=False):
        sset, fid, weather = key
        n_common = int(g["common_episodes"].iloc[0])
        if bool(g["paired"].iloc[0]):
            where = (f"{n_common} episode{'s' if n_common != 1 else ''} per agent, the same for all "
                     f"({g['algo'].nunique()} algorithms, {int(g['agents'].sum())} agents)")
        else:
            where = ("no episode was played by every agent: each line is ranked on its own episodes, "
                     "so the ranks compare different weather")
        blocks += [Heading(f"{sset} at {fid}, {weather} weather", level=3),
                   Table(_display(g), f"{sset} at {fid}, {weather} weather: {where}.", path)]
    return blocks
