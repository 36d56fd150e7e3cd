"""Named subsets of the finished episodes that the report's sections and claims work on."""
from __future__ import annotations

import pandas as pd

from evaluation.schema import ACTION_MODES as SCHEMA_ACTION_MODES
from evaluation.schema import REWARD_AGGREGATIONS
from weatherfit.fidelities import SIM2REAL_FIDELITY, TRAINING_FIDELITY

#: The paper's handcrafted environments are the phi0 and extreme sets (6 environments).
HANDCRAFTED_SETS: tuple[str, ...] = ("phi0", "extreme")


def handcrafted(ok: pd.DataFrame, fidelity: str | None = TRAINING_FIDELITY) -> pd.DataFrame:
    """Episodes on phi0 and the extreme environments (OU weather), at ``fidelity`` (None: both)."""
    rows = ok[ok["scenario_set"].isin(HANDCRAFTED_SETS) & (ok["weather"] == "ou")]
    return rows if fidelity is None else rows[rows["fidelity"] == fidelity]


def phi0(ok: pd.DataFrame, fidelity: str = TRAINING_FIDELITY) -> pd.DataFrame:
    """Episodes on the base environment phi0 at ``fidelity``."""
    return ok[(ok["scenario_set"] == "phi0") & (ok["fidelity"] == fidelity)
              & (ok["weather"] == "ou")]


def us120(ok: pd.DataFrame, weather: str = "ou", fidelity: str = TRAINING_FIDELITY) -> pd.DataFrame:
    """Episodes on the US configurations with ``weather`` ("ou" as in the paper, or "real")."""
    return ok[(ok["scenario_set"] == "us120") & (ok["fidelity"] == fidelity)
              & (ok["weather"] == weather)]


#: The original code's 15 min convention: the hour's reward and observation are the last
#: sub-step's (Sinergym 2.x); "mean" averages the four sub-steps.
ORIGINAL_AGGREGATION = "last"
#: The results' reward aggregations (evaluation.schema), the original's first.
AGGREGATIONS: tuple[str, ...] = (ORIGINAL_AGGREGATION,
                                 *(a for a in REWARD_AGGREGATIONS if a != ORIGINAL_AGGREGATION))
#: The original evaluated with exploration on (sampled actions).
ORIGINAL_ACTIONS = "stochastic"
#: The results' action modes (evaluation.schema), the original's first.
ACTION_MODES: tuple[str, ...] = (ORIGINAL_ACTIONS, *(m for m in SCHEMA_ACTION_MODES if m != ORIGINAL_ACTIONS))


def protocol_view(ok: pd.DataFrame, actions: str = ORIGINAL_ACTIONS,
                  aggregation: str = ORIGINAL_AGGREGATION) -> tuple[pd.DataFrame, dict]:
    """One consistent set of episodes: one action mode per scenario set, one 15 min convention.

    A results folder may hold each episode under both action modes and, at 15 min, both reward
    conventions; comparisons must not mix them. Per scenario set the trained agents' episodes
    with ``actions`` are kept when there are any (else the deterministic ones: e.g. the US-120
    set is evaluated deterministically only); the untrained baselines act the same in both
    modes, so theirs are taken in the mode used, else from the other mode. At 15 min the
    episodes with ``aggregation`` are kept (else the other convention, when it is the only one
    evaluated); the 1 h episodes are the same under both (one sub-step per hour) and are
    labelled with the convention used so that they pair with the 15 min ones.

    Parameters
    ----------
    ok : DataFrame
        Finished episodes (with ``actions`` and ``reward_aggregation``).
    actions : {"stochastic", "deterministic"}
        Preferred action mode.
    aggregation : {"last", "mean"}
        Preferred 15 min convention.

    Returns
    -------
    DataFrame
        The selected episodes, ``actions`` and ``reward_aggregation`` relabelled as used.
    dict
        ``actions``: scenario set -> mode used; ``aggregation``: the convention used at 15 min
        (None when there are no 15 min episodes); ``baselines_only``: the sets with no agent
        that has a training seed (there the mode means nothing: the others act the same in both).
    """
    if actions not in ACTION_MODES:
        raise ValueError(f"actions must be one of {ACTION_MODES}, got {actions!r}")
    if aggregation not in AGGREGATIONS:
        raise ValueError(f"aggregation must be one of {AGGREGATIONS}, got {aggregation!r}")
    df = ok.copy()
    if "actions" not in df.columns:
        df["actions"] = "deterministic"
    df["actions"] = df["actions"].fillna("deterministic")
    quarter = df["fidelity"] == SIM2REAL_FIDELITY
    have = set(df.loc[quarter, "reward_aggregation"].dropna())
    used_agg = aggregation if aggregation in have or not have else sorted(have)[0]
    df = df[~quarter | (df["reward_aggregation"] == used_agg)].copy()
    hourly = df["fidelity"] != SIM2REAL_FIDELITY
    df.loc[hourly, "reward_aggregation"] = used_agg
    untrained = df["train_seed"].isna()
    used: dict[str, str] = {}
    baselines_only: list[str] = []
    parts = []
    for sset, g in df.groupby("scenario_set", sort=False):
        trained_modes = set(g.loc[g["train_seed"].notna(), "actions"])
        if not trained_modes:
            baselines_only.append(str(sset))
        mode = actions if actions in trained_modes or not trained_modes else "deterministic"
        if mode not in trained_modes and trained_modes:
            mode = sorted(trained_modes)[0]
        used[str(sset)] = mode
        t = g[g["train_seed"].notna() & (g["actions"] == mode)]
        b = g[untrained.loc[g.index]]
        # Baselines: their episodes in the mode used, else the other mode's (they act the same).
        b = b.assign(_pref=(b["actions"] != mode).astype(int)).sort_values("_pref", kind="stable")
        key = [c for c in ("agent", "scenario", "fidelity", "eval_seed", "episode_days", "start_day",
                           "weather", "reward_aggregation") if c in b.columns]
        b = b.drop_duplicates(key, keep="first").drop(columns="_pref")
        parts += [t, b]
    out = pd.concat(parts) if parts else df.iloc[0:0]
    out = out.assign(actions=out["scenario_set"].map(used)) if len(out) else out
    # 1 h episodes evaluated under both conventions are the same episode: keep one.
    key = [c for c in ("agent", "scenario", "fidelity", "eval_seed", "episode_days", "start_day",
                       "weather", "reward_aggregation", "actions") if c in out.columns]
    out = out.drop_duplicates(key, keep="first").sort_index()
    return out, {"actions": used, "aggregation": used_agg if have else None, "baselines_only": baselines_only}
