"""The results table: one row per (agent, scenario, fidelity, evaluation seed, settings) episode.

This is the contract between the evaluation harness and the reports: every
episode file, the compacted ``episodes.parquet`` and :func:`evaluation.load_results`
use exactly these columns and Arrow types, so files written by different runs
(or by older code missing a newer column) concatenate without dtype surprises.
"""
from __future__ import annotations

import pandas as pd
import pyarrow as pa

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
