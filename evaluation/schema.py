"""The results table: one row per (agent, scenario, fidelity, evaluation seed, settings) episode.

This is the contract between the evaluation harness and the reports: every
episode file, the compacted ``episodes.parquet`` and :func:`evaluation.load_results`
use exactly these columns and Arrow types, so files written by different runs
(or by older code missing a newer column) concatenate without dtype surprises.
"""
from __future__ import annotations

import pandas as pd
import pyarrow as pa

from weatherfit.fidelities import FIDELITIES

#: Columns that identify an episode (its key). Everything else is a measurement
#: or a description. ``episode_days``/``start_day`` are the *requested* settings
#: (null = full year / start drawn from the reset seed).
KEY_COLUMNS: tuple[str, ...] = (
    "agent",
    "scenario",
    "fidelity",
    "eval_seed",
    "episode_days",
    "start_day",
    "weather",
    "reward_aggregation",
    "actions",
)

#: Key columns added after results folders existed, with the value every earlier episode had.
#: An episode's key hashes such a column only when it differs from this default, so the
#: keys (and file names) of earlier results stay valid and a rerun resumes them.
LATER_KEY_DEFAULTS: dict[str, str] = {"actions": "deterministic"}

#: Columns on which two agents' episodes are paired (common random numbers:
#: same scenario, fidelity, seed and settings -> same OU noise realisation).
PAIR_COLUMNS: tuple[str, ...] = tuple(c for c in KEY_COLUMNS if c != "agent")

#: Metric columns (floats; NaN for failed episodes).
METRIC_COLUMNS: tuple[str, ...] = (
    "reward_mean",
    "reward_sum",
    "energy_kwh",
    "mean_power_w",
    "power_penalty_mean",
    "comfort_penalty_mean",
    "comfort_violation_pct",
    "ppd_mean_occupied",
)

SCHEMA = pa.schema(
    [
        ("key", pa.string()),
        ("agent", pa.string()),
        ("algo", pa.string()),
        ("train_seed", pa.int64()),
        ("scenario_set", pa.string()),
        ("scenario", pa.string()),
        ("fidelity", pa.string()),
        ("eval_seed", pa.int64()),
        ("episode_days", pa.int64()),
        ("start_day", pa.int64()),
        ("weather", pa.string()),
        ("reward_aggregation", pa.string()),
        ("actions", pa.string()),
        ("steps", pa.int64()),
        ("reward_mean", pa.float64()),
        ("reward_sum", pa.float64()),
        ("energy_kwh", pa.float64()),
        ("mean_power_w", pa.float64()),
        ("power_penalty_mean", pa.float64()),
        ("comfort_penalty_mean", pa.float64()),
        ("comfort_violation_pct", pa.float64()),
        ("comfort_violation_days", pa.int64()),
        ("ppd_mean_occupied", pa.float64()),
        ("first_month", pa.int64()),
        ("first_day", pa.int64()),
        ("wall_time_s", pa.float64()),
        ("status", pa.string()),
        ("error", pa.string()),
        ("err_excerpt", pa.string()),
        ("station", pa.string()),
        ("latitude", pa.float64()),
        ("longitude", pa.float64()),
        ("finished_at", pa.string()),
    ]
)

COLUMNS: tuple[str, ...] = tuple(SCHEMA.names)

#: Per-step trace columns (``--traces``), besides the key columns.
TRACE_SCHEMA = pa.schema(
    [
        ("key", pa.string()),
        ("agent", pa.string()),
        ("scenario", pa.string()),
        ("fidelity", pa.string()),
        ("eval_seed", pa.int64()),
        ("step", pa.int64()),
        ("month", pa.int64()),
        ("day", pa.int64()),
        ("hour", pa.int64()),
        ("reward", pa.float64()),
        ("energy_term", pa.float64()),
        ("comfort_term", pa.float64()),
        ("power_w", pa.float64()),
        ("ppd", pa.float64()),
        ("occupants", pa.float64()),
        ("comfort_violation", pa.bool_()),
        ("heating_setpoint", pa.float64()),
        ("cooling_setpoint", pa.float64()),
        ("zone_temp", pa.float64()),
        ("outdoor_temp", pa.float64()),
        ("action_0", pa.float64()),
        ("action_1", pa.float64()),
    ]
)


def _types_mapper(arrow_type: pa.DataType):
    # Nullable integers stay integers in pandas (train_seed is null for baselines).
    if pa.types.is_integer(arrow_type):
        return pd.Int64Dtype()
    return None


def table_to_frame(table: pa.Table) -> pd.DataFrame:
    """Convert an Arrow table of results (or traces) to pandas with stable dtypes.

    Parameters
    ----------
    table : pyarrow.Table
        Table following :data:`SCHEMA` or :data:`TRACE_SCHEMA`.

    Returns
    -------
    pandas.DataFrame
        Integers as nullable ``Int64``, strings as pandas ``str``, floats as float64.
    """
    return table.to_pandas(types_mapper=_types_mapper)


def rows_to_table(rows: list[dict], schema: pa.Schema = SCHEMA) -> pa.Table:
    """Build an Arrow table from row dicts, filling absent columns with nulls.

    Parameters
    ----------
    rows : list of dict
        One dict per row; unknown keys raise ``ValueError`` (they would be lost silently).
    schema : pyarrow.Schema
        Target schema.

    Returns
    -------
    pyarrow.Table
    """
    names = set(schema.names)
    for row in rows:
        extra = set(row) - names
        if extra:
            raise ValueError(f"result row has columns outside the schema: {sorted(extra)}")
    return pa.Table.from_pylist([{n: r.get(n) for n in schema.names} for r in rows], schema=schema)


# -- the vocabulary of the table and the checks a reader makes -----------------------------

# ``fidelity`` values: weatherfit.fidelities.FIDELITIES (name -> EnergyPlus steps per hour).
#: ``status`` values.
STATUSES: tuple[str, ...] = ("ok", "failed")
#: ``reward_aggregation`` values: how the 4 sub-step rewards of an hour combine at 15 min.
REWARD_AGGREGATIONS: tuple[str, ...] = ("mean", "last")
#: ``actions`` values: how a trained agent acts: the Gaussian policy's mean (default), or a
#: sample from it (the original code evaluated with RLlib's exploration on). Baselines act
#: the same in both.
ACTION_MODES: tuple[str, ...] = ("deterministic", "stochastic")
#: What an empty value of a column means in results written before the column existed.
EMPTY_MEANS: dict[str, str] = {"weather": "ou", "actions": "deterministic", "reward_aggregation": "mean"}
#: Columns a finished episode must have filled (``evaluation.load_results`` adds any schema
#: column a file lacks as nulls, so an absent column shows up here as empty values).
REQUIRED_FILLED: tuple[str, ...] = (
    "agent", "algo", "scenario_set", "scenario", "fidelity", "eval_seed", "steps",
    "reward_mean", "energy_kwh", "comfort_violation_days", "status",
)
#: Columns read as floats.
NUMERIC_COLUMNS: tuple[str, ...] = (
    "steps", "reward_mean", "reward_sum", "energy_kwh", "mean_power_w", "power_penalty_mean",
    "comfort_penalty_mean", "comfort_violation_pct", "comfort_violation_days",
    "ppd_mean_occupied", "wall_time_s", "latitude", "longitude",
)
#: Columns read as nullable integers.
INTEGER_COLUMNS: tuple[str, ...] = ("train_seed", "eval_seed", "episode_days", "start_day")
#: Columns read as strings (None where null).
STRING_COLUMNS: tuple[str, ...] = ("agent", "algo", "scenario_set", "scenario", "fidelity", "status", "weather",
                                   "actions", "reward_aggregation")


class SchemaError(ValueError):
    """An episodes table that breaks the contract (the message names the file, column and value)."""


def _describe(row: pd.Series) -> str:
    return f"{row['agent']}/{row['scenario']}/{row['fidelity']}/eval seed {row['eval_seed']}"


def _typed(df: pd.DataFrame, path: object) -> pd.DataFrame:
    """Strings, floats and nullable integers as the table's columns promise them."""
    df = df.copy()
    for col in STRING_COLUMNS:
        df[col] = df[col].astype("str").where(df[col].notna(), None)
    for col, value in EMPTY_MEANS.items():
        df[col] = df[col].fillna(value)
    for col in NUMERIC_COLUMNS:
        try:
            df[col] = pd.to_numeric(df[col], errors="raise").astype(float)
        except (TypeError, ValueError) as exc:
            raise SchemaError(f"{path}: column {col!r} is not numeric ({exc}).") from exc
    for col in INTEGER_COLUMNS:
        values = pd.to_numeric(df[col], errors="coerce")
        bad = df[col].notna() & (values.isna() | (values.fillna(0) % 1 != 0))
        if bad.any():
            raise SchemaError(
                f"{path}: column {col!r} must hold integers (or be empty); got "
                f"{df.loc[bad, col].iloc[0]!r} for {_describe(df[bad].iloc[0])}.")
        df[col] = values.astype("Int64")
    return df


def _check_values(df: pd.DataFrame, path: object) -> None:
    """Every categorical column holds known values; finished episodes have their columns filled."""
    from weatherfit.scenarios import SCENARIO_SETS, WEATHER_MODES

    for col, allowed in (("scenario_set", SCENARIO_SETS), ("fidelity", tuple(FIDELITIES)),
                         ("status", STATUSES), ("weather", WEATHER_MODES), ("actions", ACTION_MODES),
                         ("reward_aggregation", REWARD_AGGREGATIONS)):
        bad = sorted({str(v) for v in df[col]} - set(allowed))
        if bad:
            raise SchemaError(f"{path}: column {col!r} has value(s) {bad}; allowed: {list(allowed)}.")
    ok = df["status"] == "ok"
    for col in REQUIRED_FILLED:
        empty = ok & df[col].isna()
        if empty.any():
            raise SchemaError(
                f"{path}: column {col!r} is empty for {int(empty.sum())} finished episode(s) "
                f"(first: {_describe(df[empty].iloc[0])}); re-run those episodes with the "
                "current harness.")


def _check_keys(df: pd.DataFrame, path: object) -> None:
    """One algorithm per agent, one row per episode key."""
    per_agent = df.groupby("agent")["algo"].nunique()
    if (per_agent > 1).any():
        raise SchemaError(
            f"{path}: agent {per_agent[per_agent > 1].index[0]!r} appears with several algos; "
            "each agent name must belong to one algorithm.")
    key = [c for c in KEY_COLUMNS if c in df.columns]
    counts = df.groupby(key, dropna=False).size()
    if (counts > 1).any():
        k = counts[counts > 1].index[0]
        first = dict(zip(key, k if isinstance(k, tuple) else (k,), strict=True))
        raise SchemaError(
            f"{path}: episode {first['agent']}/{first['scenario']}/{first['fidelity']}/eval seed "
            f"{first['eval_seed']} appears {int(counts.max())} times; each episode key must "
            "appear once (compact the results folder again).")


def validate_episodes(df: pd.DataFrame, path: object = "episodes") -> pd.DataFrame:
    """Type and check an episodes table read from disk.

    Parameters
    ----------
    df : pandas.DataFrame
        Rows as :func:`evaluation.load_results` returns them (every :data:`SCHEMA` column).
    path : object
        Where they came from (named in the error).

    Returns
    -------
    pandas.DataFrame
        A copy with metrics as float, integers as ``Int64``, empty ``weather``, ``actions``
        and ``reward_aggregation`` read as :data:`EMPTY_MEANS` says, the index reset.

    Raises
    ------
    SchemaError
        On a non-numeric metric, a non-integer seed, an unknown scenario set, fidelity,
        status, weather, action mode or reward aggregation, an empty required column in a
        finished episode, an agent with several algorithms or a repeated episode key.
    """
    df = _typed(df, path)
    _check_values(df, path)
    _check_keys(df, path)
    return df.reset_index(drop=True)
