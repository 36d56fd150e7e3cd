"""Load and validate an evaluation's results folder (episodes, manifest, run folders).

The episodes table follows the project's cross-package contract (one row per episode); the
manifest and run folders are optional: sections that need them say so when they are missing.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

#: Columns every episodes table must have (the evaluation harness's contract).
REQUIRED_COLUMNS: tuple[str, ...] = (
    "agent", "algo", "train_seed", "scenario_set", "scenario", "fidelity", "eval_seed", "steps",
    "reward_mean", "reward_sum", "energy_kwh", "mean_power_w", "power_penalty_mean",
    "comfort_penalty_mean", "comfort_violation_pct", "comfort_violation_days",
    "ppd_mean_occupied", "wall_time_s", "status", "error",
)
#: Columns that may be absent (station columns only make sense on us120 rows).
OPTIONAL_COLUMNS: tuple[str, ...] = (
    "station", "latitude", "longitude", "episode_days", "start_day", "weather",
)
NUMERIC_COLUMNS: tuple[str, ...] = (
    "steps", "reward_mean", "reward_sum", "energy_kwh", "mean_power_w", "power_penalty_mean",
    "comfort_penalty_mean", "comfort_violation_pct", "comfort_violation_days",
    "ppd_mean_occupied", "wall_time_s", "latitude", "longitude", "episode_days", "start_day",
)
SCENARIO_SETS: tuple[str, ...] = ("phi0", "extreme", "us120")
FIDELITIES: tuple[str, ...] = ("1h", "15min")
STATUSES: tuple[str, ...] = ("ok", "failed")
WEATHERS: tuple[str, ...] = ("ou", "real")


class ReportInputError(ValueError):
    """A results folder or file that cannot be turned into a report (the message says why)."""


@dataclass
class RunInfo:
    """One trained agent's run folder: ``run.json`` and its ``eval_curve.csv`` (if present)."""

    agent: str
    run_dir: Path | None
    run_json: dict[str, Any] = field(default_factory=dict)
    eval_curve: pd.DataFrame | None = None
    problem: str | None = None  # why run.json / eval_curve.csv could not be read


@dataclass
class Results:
    """Everything a report is built from."""

    path: Path
    episodes: pd.DataFrame
    manifest: dict[str, Any]
    manifest_problem: str | None
    runs: dict[str, RunInfo]

    @property
    def ok(self) -> pd.DataFrame:
        """Episodes that finished (``status == "ok"``) with a finite reward."""
        df = self.episodes
        return df[(df["status"] == "ok") & np.isfinite(df["reward_mean"])]

    @property
    def failed(self) -> pd.DataFrame:
        """Episodes recorded as failed."""
        return self.episodes[self.episodes["status"] != "ok"]


def load_episodes(path: Path) -> pd.DataFrame:
    """Read and validate ``episodes.parquet``.

    Parameters
    ----------
    path : Path
        The parquet file (one row per episode).

    Returns
    -------
    DataFrame
        Validated table: ``train_seed``/``eval_seed`` as nullable Int64, numeric columns as
        float, a ``weather`` column (default ``"ou"``), station columns present (NaN if absent).
    """
    path = Path(path)
    if not path.is_file():
        raise ReportInputError(
            f"{path}: no episodes table. Run `python -m evaluation run ... --out {path.parent}` "
            "first (it writes episodes.parquet when it finishes).")
    try:
        df = pd.read_parquet(path)
    except Exception as exc:  # pyarrow raises several types for a corrupt file
        raise ReportInputError(f"{path}: not a readable parquet file ({exc}).") from exc
    missing = [c for c in REQUIRED_COLUMNS if c not in df.columns]
    if missing:
        raise ReportInputError(
            f"{path}: missing column(s) {', '.join(missing)}; the evaluation contract needs "
            f"{', '.join(REQUIRED_COLUMNS)}. Re-run the evaluation with the current harness.")
    if df.empty:
        raise ReportInputError(f"{path}: the episodes table has no rows.")
    df = df.copy()
    for col in OPTIONAL_COLUMNS:
        if col not in df.columns:
            df[col] = "ou" if col == "weather" else (None if col == "station" else np.nan)
    for col in ("agent", "algo", "scenario_set", "scenario", "fidelity", "status", "weather"):
        df[col] = df[col].astype("str").str.strip()
    df["weather"] = df["weather"].replace({"nan": "ou", "None": "ou", "": "ou"})
    df["station"] = df["station"].astype("object").where(df["station"].notna(), None)
    df["error"] = df["error"].astype("object").where(df["error"].notna(), None)
    for col in NUMERIC_COLUMNS:
        try:
            df[col] = pd.to_numeric(df[col], errors="raise").astype(float)
        except (TypeError, ValueError) as exc:
            raise ReportInputError(f"{path}: column {col!r} is not numeric ({exc}).") from exc
    for col in ("train_seed", "eval_seed"):
        values = pd.to_numeric(df[col], errors="coerce")
        bad = df[col].notna() & (values.isna() | (values.fillna(0) % 1 != 0))
        if bad.any():
            raise ReportInputError(
                f"{path}: column {col!r} must hold integers (or be empty for untrained "
                f"baselines); got {df.loc[bad, col].iloc[0]!r}.")
        df[col] = values.astype("Int64")
    if df["eval_seed"].isna().any():
        raise ReportInputError(f"{path}: column 'eval_seed' has empty values.")
    for col, allowed in (("scenario_set", SCENARIO_SETS), ("fidelity", FIDELITIES),
                         ("status", STATUSES), ("weather", WEATHERS)):
        bad = sorted(set(df[col]) - set(allowed))
        if bad:
            raise ReportInputError(
                f"{path}: column {col!r} has value(s) {bad}; allowed: {list(allowed)}.")
    ok = df["status"] == "ok"
    bad_reward = ok & ~np.isfinite(df["reward_mean"])
    if bad_reward.any():
        row = df[bad_reward].iloc[0]
        raise ReportInputError(
            f"{path}: episode {row['agent']}/{row['scenario']}/{row['fidelity']}/seed "
            f"{row['eval_seed']} has status 'ok' but reward_mean {row['reward_mean']}.")
    per_agent = df.groupby("agent")["algo"].nunique()
    if (per_agent > 1).any():
        raise ReportInputError(
            f"{path}: agent {per_agent[per_agent > 1].index[0]!r} appears with several algos; "
            "each agent name must belong to one algorithm.")
    key = ["agent", "scenario", "fidelity", "eval_seed", "weather", "episode_days", "start_day"]
    dup = df.duplicated(key, keep=False)
    if dup.any():
        row = df[dup].iloc[0]
        raise ReportInputError(
            f"{path}: episode {row['agent']}/{row['scenario']}/{row['fidelity']}/seed "
            f"{row['eval_seed']} appears {int(dup.sum())} times in total for duplicated keys; "
            "compact the store again (each episode key must appear once).")
    return df.reset_index(drop=True)


def _manifest_agents(manifest: dict[str, Any]) -> list[dict[str, Any]]:
    """The manifest's agents as a list of dicts with a ``name`` (list or mapping accepted)."""
    agents = manifest.get("agents", [])
    if isinstance(agents, dict):
        return [{"name": k, **(v if isinstance(v, dict) else {"run_dir": v})}
                for k, v in agents.items()]
    out = []
    for item in agents:
        if isinstance(item, str):
            out.append({"name": Path(item).name, "run_dir": item})
        elif isinstance(item, dict):
            name = item.get("name") or item.get("agent")
            if name is None and item.get("run_dir"):
                name = Path(str(item["run_dir"])).name
            out.append({**item, "name": str(name)})
    return out


def manifest_agents(manifest: dict[str, Any]) -> list[dict[str, Any]]:
    """Agents listed in a manifest, each a dict with at least ``name``.

    Parameters
    ----------
    manifest : dict
        Parsed ``manifest.json``; ``agents`` may be a list of dicts/paths or a name -> dict map.

    Returns
    -------
    list of dict
    """
    return _manifest_agents(manifest)


def _resolve_run_dir(raw: str, results_dir: Path) -> Path | None:
    """Find a run folder named in the manifest: absolute, cwd-relative or results-relative."""
    p = Path(raw)
    candidates = [p] if p.is_absolute() else [
        Path.cwd() / p, results_dir / p, results_dir.parent / p, results_dir.parent.parent / p]
    for c in candidates:
        if c.is_dir():
            return c.resolve()
    return None


def load_run(agent: str, raw_dir: str | None, results_dir: Path) -> RunInfo:
    """Read one agent's run folder (``run.json`` and ``eval_curve.csv``).

    Parameters
    ----------
    agent : str
        Agent name as in the episodes table.
    raw_dir : str or None
        The run folder as written in the manifest.
    results_dir : Path
        The results folder (relative run folders are also looked up from here).

    Returns
    -------
    RunInfo
        With ``problem`` set (and no data) when the folder or a file cannot be read.
    """
    if not raw_dir:
        return RunInfo(agent, None, problem="no run folder in the manifest")
    run_dir = _resolve_run_dir(str(raw_dir), results_dir)
    if run_dir is None:
        return RunInfo(agent, None, problem=f"run folder {raw_dir} not found")
    info = RunInfo(agent, run_dir)
    problems = []
    rj = run_dir / "run.json"
    if rj.is_file():
        try:
            data = json.loads(rj.read_text())
            if not isinstance(data, dict):
                raise ValueError("top level is not an object")
            info.run_json = data
        except ValueError as exc:
            problems.append(f"{rj}: not valid JSON ({exc})")
    else:
        problems.append(f"{rj} missing")
    curve = run_dir / "eval_curve.csv"
    if curve.is_file():
        try:
            c = pd.read_csv(curve)
            need = {"timesteps", "scenario", "reward_mean"}
            if not need <= set(c.columns):
                raise ValueError(f"needs columns {sorted(need)}, has {list(c.columns)}")
            c["timesteps"] = pd.to_numeric(c["timesteps"], errors="raise").astype(float)
            c["reward_mean"] = pd.to_numeric(c["reward_mean"], errors="raise").astype(float)
            c["scenario"] = c["scenario"].astype("str")
            info.eval_curve = c
        except (ValueError, pd.errors.ParserError) as exc:
            problems.append(f"{curve}: unreadable ({exc})")
    else:
        problems.append(f"{curve} missing")
    info.problem = "; ".join(problems) or None
    return info


def load_results(path: str | Path) -> Results:
    """Load a results folder for a report.

    Parameters
    ----------
    path : str or Path
        ``results/NAME``: holds ``episodes.parquet`` and (optionally) ``manifest.json``.

    Returns
    -------
    Results
    """
    path = Path(path)
    if not path.is_dir():
        raise ReportInputError(f"{path}: results folder not found.")
    episodes = load_episodes(path / "episodes.parquet")
    manifest: dict[str, Any] = {}
    problem = None
    mpath = path / "manifest.json"
    if mpath.is_file():
        try:
            manifest = json.loads(mpath.read_text())
            if not isinstance(manifest, dict):
                raise ValueError("top level is not an object")
        except ValueError as exc:
            manifest, problem = {}, f"{mpath}: not valid JSON ({exc})"
    else:
        problem = f"{mpath} missing"
    runs: dict[str, RunInfo] = {}
    listed = {a["name"]: a for a in _manifest_agents(manifest)}
    trained = episodes.loc[episodes["train_seed"].notna(), "agent"].unique()
    for agent in sorted(set(trained) | {n for n, a in listed.items() if a.get("run_dir")}):
        raw = listed.get(agent, {}).get("run_dir")
        runs[agent] = load_run(agent, raw, path)
    return Results(path, episodes, manifest, problem, runs)
