"""Load and validate an evaluation's results folder (episodes, manifest, run folders).

Everything is read through :class:`evaluation.results_folder.ResultsFolder` (the episodes,
the typed manifest, each agent's :class:`training.runs.run_folder.RunFolder`). The episodes
table follows the project's cross-package contract (one row per episode); the manifest and
run folders are optional: sections that need them say so when they are missing.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from evaluation.manifest import Manifest, ManifestAgent
from evaluation.results_folder import ManifestError, ResultsFolder
from evaluation.schema import FIDELITIES, SchemaError, validate_episodes
from training.runs.run_folder import INITIAL_SUFFIX, RunFileError, RunFolder, RunRecord

__all__ = ["FIDELITIES", "ReportInputError", "Results", "RunInfo", "load_episodes", "load_results",
           "load_run", "manifest_agents", "split_initial_policies"]

class ReportInputError(ValueError):
    """A results folder or file that cannot be turned into a report (the message says why)."""


@dataclass
class RunInfo:
    """One trained agent's run folder: ``run.json`` and its ``eval_curve.csv`` (if present)."""

    agent: str
    run_dir: Path | None
    run_json: dict[str, Any] = field(default_factory=dict)
    record: RunRecord | None = None  # run.json read (its typed view; run_json is its data)
    eval_curve: pd.DataFrame | None = None
    levels: pd.DataFrame | None = None  # levels.csv: the curriculum's levels and ascent diagnostics
    problem: str | None = None  # why run.json / eval_curve.csv could not be read


@dataclass
class Results:
    """Everything a report is built from."""

    path: Path
    episodes: pd.DataFrame
    manifest: Manifest
    manifest_problem: str | None
    runs: dict[str, RunInfo]

    def __post_init__(self) -> None:
        if not isinstance(self.manifest, Manifest):  # a parsed manifest (or {}) given as a dict
            self.manifest = Manifest.from_dict(self.manifest or {})

    @property
    def ok(self) -> pd.DataFrame:
        """Episodes that finished (``status == "ok"``)."""
        return self.episodes[self.episodes["status"] == "ok"]

    @property
    def failed(self) -> pd.DataFrame:
        """Episodes recorded as failed."""
        return self.episodes[self.episodes["status"] != "ok"]


def load_episodes(results_dir: Path) -> pd.DataFrame:
    """Read a results folder's episodes (:meth:`ResultsFolder.episodes`) and validate them.

    Parameters
    ----------
    results_dir : Path
        ``results/NAME`` (``episodes.parquet``, compacted first if per-episode files are newer).

    Returns
    -------
    DataFrame
        The evaluation schema; metrics as float, ``weather`` defaulting to ``"ou"``.
    """
    folder = ResultsFolder(results_dir)
    path = folder.episodes_path
    try:
        df = folder.episodes()
    except FileNotFoundError as exc:
        raise ReportInputError(f"{path}: no episodes table ({exc}).") from exc
    except (OSError, ValueError) as exc:  # pyarrow's ArrowInvalid is a ValueError
        raise ReportInputError(f"{path}: cannot be read as evaluation results ({exc}).") from exc
    if df.empty:
        raise ReportInputError(f"{path}: the episodes table has no rows.")
    try:
        return validate_episodes(df, path)
    except SchemaError as exc:
        raise ReportInputError(str(exc)) from exc


def manifest_agents(manifest: Manifest) -> dict[str, ManifestAgent]:
    """Agents listed in a manifest, by name.

    Parameters
    ----------
    manifest : Manifest
        The results folder's (``Results.manifest``).

    Returns
    -------
    dict of str to ManifestAgent
    """
    return dict(manifest.agents)


def load_run(agent: str, folder: RunFolder | None, entry: ManifestAgent | None = None) -> RunInfo:
    """Read one agent's run folder (``run.json``, ``eval_curve.csv``, ``levels.csv``).

    Parameters
    ----------
    agent : str
        Agent name as in the episodes table.
    folder : RunFolder or None
        Its run folder (:meth:`ResultsFolder.run_folder`); None when not found.
    entry : ManifestAgent, optional
        The manifest's entry: its path names a folder not found, its run.json sha256 tells
        a run changed since its evaluation.

    Returns
    -------
    RunInfo
        With ``problem`` set (and no data) when the folder or a file cannot be read.
    """
    raw = entry.path if entry is not None else None
    if folder is None:
        return RunInfo(agent, None, problem=f"run folder {raw} not found" if raw else
                       "no run folder in the manifest")
    sha256 = entry.run_json_sha256 if entry is not None else None
    info = RunInfo(agent, folder.path)
    problems = []
    rj = folder.run_json
    if rj.is_file():
        try:
            info.record = folder.record()
            info.run_json = dict(info.record.data)
            if sha256 and info.record.sha256 != sha256:
                problems.append(f"{rj}: not the run.json evaluated (sha256 {sha256[:12]} in the manifest, "
                                f"{info.record.sha256[:12]} now): the run changed after its evaluation")
        except RunFileError as exc:
            problems.append(str(exc))
    else:
        problems.append(f"{rj} missing")
    try:
        curve = folder.eval_curve()
        if curve is None:
            problems.append(f"{folder.eval_curve_csv} missing")
        else:
            info.eval_curve = curve.assign(timesteps=curve["timesteps"].astype(float))
    except RunFileError as exc:
        problems.append(str(exc))
    try:  # optional: runs made before the ascent diagnostics have none
        info.levels = folder.levels()
    except RunFileError as exc:
        problems.append(str(exc))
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
    folder = ResultsFolder(path)
    episodes = load_episodes(path)
    problem = None
    try:
        manifest = folder.manifest()
    except ManifestError as exc:
        manifest, problem = None, str(exc)
    else:
        if manifest is None:
            problem = f"{folder.manifest_path} missing"
    manifest = manifest or Manifest.from_dict({})
    runs: dict[str, RunInfo] = {}
    listed = manifest.agents
    trained = episodes.loc[episodes["train_seed"].notna(), "agent"].unique()
    with_dirs = {n for n, a in listed.items() if a.path}
    for agent in sorted(set(trained) | with_dirs):
        entry = listed.get(agent)
        runs[agent] = load_run(agent, folder.run_folder(entry) if entry is not None else None, entry)
    return Results(path, episodes, manifest, problem, runs)


def split_initial_policies(res: Results) -> tuple[Results, pd.DataFrame]:
    """Set the runs' untrained policies (``RUN/initial``, algo ``<algo>-initial``) apart.

    They are evaluated only for the learning proof; every other section compares the
    trained agents and the baselines.

    Parameters
    ----------
    res : Results
        As loaded (:func:`load_results`).

    Returns
    -------
    (Results, DataFrame)
        The results without the untrained policies' episodes and run folders, and those
        episodes (every status).
    """
    # By name as well: a labelled run's untrained policy was once reported as algo
    # ``<algo>-initial-<label>`` (activerl-initial-gamma0.005); its name always ends so.
    initial = (res.episodes["algo"].astype(str).str.endswith(INITIAL_SUFFIX)
               | res.episodes["agent"].astype(str).str.endswith(INITIAL_SUFFIX))
    rest = res.episodes[~initial]
    initial_agents = set(res.episodes.loc[initial, "agent"])
    runs = {a: r for a, r in res.runs.items() if a not in initial_agents
            and not str(r.run_json.get("algo", "")).endswith(INITIAL_SUFFIX)}
    return Results(res.path, rest, res.manifest, res.manifest_problem, runs), res.episodes[initial]
