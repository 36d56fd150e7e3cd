"""Analysis of evaluation results: loading, paired comparisons, Sim2Real drop, summaries.

All functions take and return tidy long DataFrames (one row per observation) and
use only episodes with ``status == "ok"``. Comparisons between agents are paired on
:data:`evaluation.schema.PAIR_COLUMNS` (scenario, fidelity, evaluation seed and the
episode settings): thanks to common random numbers two agents' episodes with the
same pair columns saw the same weather.

An ``agent`` argument may name an agent (``df.agent``, e.g. ``"activeplr_s3"``) or
an algorithm (``df.algo``, e.g. ``"activeplr"``); an algorithm with several training
seeds gives one set of rows per training seed.
"""
from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from evaluation.schema import LATER_KEY_DEFAULTS, PAIR_COLUMNS, SCHEMA, table_to_frame
from evaluation.store import ResultStore
from weatherfit.fidelities import SIM2REAL_FIDELITY, TRAINING_FIDELITY

AGENT_COLUMNS = ("agent", "algo", "train_seed")
FIDELITY_LOW, FIDELITY_HIGH = TRAINING_FIDELITY, SIM2REAL_FIDELITY


def load_results(path: str | os.PathLike) -> pd.DataFrame:
    """Load evaluation results.

    Parameters
    ----------
    path : path
        A results folder (``results/NAME``) or a parquet file of results rows. For a
        folder, the per-episode files are compacted into ``episodes.parquet`` first when
        that file is missing or older than them.

    Returns
    -------
    pandas.DataFrame
        One row per episode with the columns of :data:`evaluation.schema.SCHEMA`
        (failed episodes included; filter on ``status``).
    """
    path = Path(path)
    if path.is_dir():
        store = ResultStore(path)
        if store.is_compacted_stale():
            try:
                store.compact()
            except OSError:  # a read-only copy of a results folder: read the episode files
                return store.read_episodes()
        if not store.compacted_path.exists():
            raise FileNotFoundError(
                f"{path} holds no results (no {store.compacted_path.name} and no episodes/*.parquet); "
                f"run `python -m evaluation run --out {path} ...` first"
            )
        path = store.compacted_path
    elif not path.exists():
        raise FileNotFoundError(f"no results at {path}: give a results folder or a parquet file")
    return _complete(pq.read_table(path), path)


def _complete(table: pa.Table, path: Path) -> pd.DataFrame:
    """Check a results table and give it every schema column with the schema's dtypes."""
    missing = [c for c in ("agent", "scenario", "fidelity", "eval_seed", "status") if c not in table.column_names]
    if missing:
        raise ValueError(f"{path} is not an evaluation results file: columns {missing} are missing")
    # Older files may lack newer columns: add them as nulls so the schema is always complete.
    for field in SCHEMA:
        if field.name not in table.column_names:
            table = table.append_column(field, pa.nulls(table.num_rows, type=field.type))
    df = table_to_frame(table.select(SCHEMA.names + [c for c in table.column_names if c not in SCHEMA.names]))
    for col, default in LATER_KEY_DEFAULTS.items():  # episodes made before the column: its default
        df[col] = df[col].fillna(default)
    return df


def _ok(df: pd.DataFrame, metric: str) -> pd.DataFrame:
    if metric not in df.columns:
        raise KeyError(f"metric {metric!r} is not a column; available: {sorted(df.columns)}")
    if "status" in df.columns:
        df = df[df["status"] == "ok"]
    return df


def _select(df: pd.DataFrame, name: str, role: str) -> pd.DataFrame:
    """Rows of an agent name, or of every agent of an algorithm."""
    if name in set(df["agent"]):
        return df[df["agent"] == name]
    if "algo" in df.columns and name in set(df["algo"].dropna()):
        return df[df["algo"] == name]
    raise ValueError(
        f"{role} {name!r} is neither an agent nor an algo in these results; "
        f"agents: {sorted(set(df['agent']))}, algos: {sorted(set(df['algo'].dropna()))}"
    )


def _pair_columns(df: pd.DataFrame) -> list[str]:
    return [c for c in PAIR_COLUMNS if c in df.columns]


def relative_improvement(
    df: pd.DataFrame, agent: str, baseline: str, metric: str = "reward_mean"
) -> pd.DataFrame:
    """Paired relative improvement of an agent over a baseline, in percent.

    ``100 * (R_A - R_B) / |R_B|`` for every pair of episodes with equal
    :data:`~evaluation.schema.PAIR_COLUMNS`. When the baseline has several training
    seeds, ``R_B`` is its mean over them for that pair; the agent keeps one row per
    training seed.

    Parameters
    ----------
    df : DataFrame
        Results rows (:func:`load_results`).
    agent, baseline : str
        Agent names or algorithms.
    metric : str
        Column to compare; higher is better for rewards (for penalties/energy a negative
        improvement means the agent used less).

    Returns
    -------
    DataFrame
        Columns agent, algo, train_seed, baseline, the pair columns, scenario_set (and
        station/latitude/longitude when present), metric, value, baseline_value,
        relative_improvement_pct.
    """
    df = _ok(df, metric)
    pairs = _pair_columns(df)
    a = _select(df, agent, "agent")
    b = _select(df, baseline, "baseline")
    b_mean = b.groupby(pairs, dropna=False, sort=False)[metric].mean().rename("baseline_value").reset_index()
    keep = [c for c in (*AGENT_COLUMNS, "scenario_set", "station", "latitude", "longitude") if c in a.columns]
    merged = a[list(dict.fromkeys([*keep, *pairs, metric]))].merge(b_mean, on=pairs, how="inner")
    if merged.empty:
        raise ValueError(
            f"no paired episodes of {agent!r} and {baseline!r} (same scenario, fidelity, eval seed "
            "and episode settings): evaluate both with the same --scenarios/--fidelity/--seeds"
        )
    merged = merged.rename(columns={metric: "value"})
    merged["baseline"] = baseline
    merged["metric"] = metric
    merged["relative_improvement_pct"] = 100.0 * (merged["value"] - merged["baseline_value"]) / merged[
        "baseline_value"
    ].abs()
    cols = [*keep[:3], "baseline", *keep[3:], *pairs, "metric", "value", "baseline_value", "relative_improvement_pct"]
    return merged[cols].reset_index(drop=True)


def sim2real_drop(
    df: pd.DataFrame,
    metric: str = "reward_mean",
    by: Sequence[str] = (),
    per: str = "agent",
) -> pd.DataFrame:
    """Relative drop from the 1 h to the 15 min simulation, in percent.

    ``100 * (R_1h - R_15min) / |R_1h|`` for each episode pair (same agent, scenario,
    eval seed and settings), then averaged per agent (the paper's Fig. 1C measure).
    Positive = worse at high fidelity.

    Parameters
    ----------
    df : DataFrame
        Results rows with both fidelities.
    metric : str
        Column compared.
    by : sequence of str
        Extra grouping columns kept in the per-agent average (e.g. ``["scenario"]``).
    per : {"agent", "pair"}
        ``"agent"``: mean over pairs per agent (and ``by``); ``"pair"``: one row per pair.

    Returns
    -------
    DataFrame
        ``per="agent"``: agent, algo, train_seed, *by, metric, drop_pct, n_pairs.
        ``per="pair"``: agent, algo, train_seed, scenario_set, the pair columns except
        fidelity, metric, value_1h, value_15min, drop_pct.
    """
    if per not in ("agent", "pair"):
        raise ValueError(f"per must be 'agent' or 'pair', got {per!r}")
    df = _ok(df, metric)
    index = [c for c in (*AGENT_COLUMNS, "scenario_set", *_pair_columns(df)) if c in df.columns and c != "fidelity"]
    wide = df.pivot_table(index=index, columns="fidelity", values=metric, aggfunc="mean", dropna=False)
    if FIDELITY_LOW not in wide.columns or FIDELITY_HIGH not in wide.columns:
        raise ValueError(
            f"sim2real_drop needs episodes at both fidelities {FIDELITY_LOW!r} and {FIDELITY_HIGH!r}; "
            f"found {sorted(df['fidelity'].unique())}"
        )
    wide = wide[[FIDELITY_LOW, FIDELITY_HIGH]].dropna().reset_index()
    if wide.empty:
        raise ValueError("no episode has results at both fidelities (same agent, scenario, seed and settings)")
    wide = wide.rename(columns={FIDELITY_LOW: "value_1h", FIDELITY_HIGH: "value_15min"})
    wide.columns.name = None
    wide["metric"] = metric
    wide["drop_pct"] = 100.0 * (wide["value_1h"] - wide["value_15min"]) / wide["value_1h"].abs()
    if per == "pair":
        return wide
    group = [*AGENT_COLUMNS, *by]
    out = wide.groupby(group, dropna=False, sort=True).agg(drop_pct=("drop_pct", "mean"), n_pairs=("drop_pct", "size"))
    out = out.reset_index()
    out.insert(len(group), "metric", metric)
    return out


def summarize(
    df: pd.DataFrame,
    by: Sequence[str] = ("algo",),
    metric: str | Sequence[str] = "reward_mean",
) -> pd.DataFrame:
    """Mean ± SEM over training seeds.

    Each training seed (per group) is first averaged over its rows (scenarios, eval
    seeds, ... not in ``by``); the group's mean, standard deviation (ddof=1) and standard
    error of the mean are then taken over those per-seed means. Agents without a
    training seed (rbc, random) count as one seed, so their SEM is NaN.

    Parameters
    ----------
    df : DataFrame
        Results rows, or the output of :func:`relative_improvement` / :func:`sim2real_drop`.
    by : sequence of str
        Grouping columns, e.g. ``["algo", "scenario"]``.
    metric : str or sequence of str
        Column(s) to summarize (e.g. ``"reward_mean"``, ``"relative_improvement_pct"``).

    Returns
    -------
    DataFrame
        Columns *by, metric, mean, sem, std, n_train_seeds, n_rows.
    """
    metrics = [metric] if isinstance(metric, str) else list(metric)
    by = list(by)
    frames = []
    for m in metrics:
        d = _ok(df, m)
        seed_cols = [c for c in ("algo", "train_seed") if c in d.columns and c not in by]
        if "train_seed" not in d.columns:
            raise KeyError("summarize needs a train_seed column")
        per_seed = (
            d.groupby([*by, *seed_cols], dropna=False, sort=True)[m]
            .agg(value="mean", n_rows="size")
            .reset_index()
        )
        g = per_seed.groupby(by, dropna=False, sort=True) if by else per_seed.groupby(lambda _: 0)
        out = g.agg(
            mean=("value", "mean"),
            std=("value", lambda v: v.std(ddof=1) if len(v) > 1 else np.nan),
            n_train_seeds=("value", "size"),
            n_rows=("n_rows", "sum"),
        )
        out["sem"] = out["std"] / np.sqrt(out["n_train_seeds"])
        out = out.reset_index(drop=not by)
        out.insert(len(by), "metric", m)
        frames.append(out[[*by, "metric", "mean", "sem", "std", "n_train_seeds", "n_rows"]])
    return pd.concat(frames, ignore_index=True)
