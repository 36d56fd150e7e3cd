"""Load and validate an evaluation's results folder (episodes, manifest, run folders).

The episodes table follows the project's cross-package contract (one row per episode); the
manifest and run folders are optional: sections that need them say so when they are missing.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from evaluation.schema import FIDELITIES, SchemaError, validate_episodes
from weatherfit.plumbing.provenance import INITIAL_SUFFIX, RunFileError, RunRecord, read_run, run_json_path, sha256_file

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
    manifest: dict[str, Any]
    manifest_problem: str | None
    runs: dict[str, RunInfo]

    @property
    def ok(self) -> pd.DataFrame:
        """Episodes that finished (``status == "ok"``)."""
        return self.episodes[self.episodes["status"] == "ok"]

    @property
    def failed(self) -> pd.DataFrame:
        """Episodes recorded as failed."""
        return self.episodes[self.episodes["status"] != "ok"]


def load_episodes(results_dir: Path) -> pd.DataFrame:
    """Read a results folder's episodes with ``evaluation.load_results`` and validate them.

    Parameters
    ----------
    results_dir : Path
        ``results/NAME`` (``episodes.parquet``, compacted first if per-episode files are newer).

    Returns
    -------
    DataFrame
        The evaluation schema; metrics as float, ``weather`` defaulting to ``"ou"``.
    """
    from evaluation.analysis import load_results as evaluation_load_results

    path = Path(results_dir) / "episodes.parquet"
    try:
        df = evaluation_load_results(results_dir)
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
        Parsed ``manifest.json``; ``agents`` is a name -> {algo, train_seed, path,
        run_json_sha256} map (``evaluation.manifest``); a list of dicts is accepted too.

    Returns
    -------
    list of dict
    """
    return _manifest_agents(manifest)


def _resolve_run_dir(raw: str, results_dir: Path, sha256: str | None = None) -> Path | None:
    """Find a run folder named in the manifest: absolute, cwd-relative or results-relative.

    The evaluation records absolute paths. In another checkout (a fresh clone, another
    machine) an absolute path that does not exist is looked up by its trailing parts
    instead, longest first (``/old/repo/runs/zoo/vanilla-s0`` -> ``runs/zoo/vanilla-s0``,
    then ``zoo/vanilla-s0``, ...), under the same bases as a relative path. With the
    run.json sha256 the manifest recorded (``sha256``), the folder must have that run.json,
    a copy under the bases (this checkout) is preferred to the absolute path, and a folder
    that has moved since (``runs/zoo-v2/x`` committed as ``runs/zoo/x``) is found as
    ``runs/NAME`` or ``runs/*/NAME``; failing all that, the one such folder whatever its
    run.json (:func:`load_run` then notes that it is not the run.json evaluated).
    """
    p = Path(raw)
    bases = [Path.cwd(), results_dir, results_dir.parent, results_dir.parent.parent]
    if p.is_absolute():
        parts = p.parts[1:]
        tails = [Path(*parts[k:]) for k in range(len(parts))]
    else:
        tails = [p]
    named = _runs_named(p.name, bases) if sha256 else []
    if sha256:
        for c in [*(base / tail for tail in tails for base in bases), *named, p]:
            if _run_json_sha256(c) == sha256:
                return c.resolve()
    if p.is_absolute() and p.is_dir():
        return p.resolve()
    for tail in tails:
        for base in bases:
            c = base / tail
            if c.is_dir() and (tail is p or run_json_path(c).is_file()):
                return c.resolve()
    # Moved and changed since (trained on): the one folder of that name, if there is one.
    unique = {c.resolve() for c in named}
    return unique.pop() if len(unique) == 1 else None


def _runs_named(name: str, bases: list[Path]) -> list[Path]:
    """Run folders ``BASE/runs/NAME`` and ``BASE/runs/*/NAME`` (with a run.json), in order."""
    return [rj.parent for base in bases for pattern in (f"runs/{name}", f"runs/*/{name}")
            for rj in sorted(base.glob(f"{pattern}/run.json"))]


def _run_json_sha256(folder: Path) -> str | None:
    """sha256 of a folder's run.json bytes (None when it has none or it cannot be read)."""
    rj = run_json_path(folder)
    try:
        return sha256_file(rj) if rj.is_file() else None
    except OSError:
        return None


def load_run(agent: str, raw_dir: str | None, results_dir: Path, sha256: str | None = None) -> RunInfo:
    """Read one agent's run folder (``run.json`` and ``eval_curve.csv``).

    Parameters
    ----------
    agent : str
        Agent name as in the episodes table.
    raw_dir : str or None
        The run folder as written in the manifest (``path``).
    results_dir : Path
        The results folder (relative run folders are also looked up from here).
    sha256 : str, optional
        The run.json sha256 the manifest recorded: finds the run folder after it moved.

    Returns
    -------
    RunInfo
        With ``problem`` set (and no data) when the folder or a file cannot be read.
    """
    if not raw_dir:
        return RunInfo(agent, None, problem="no run folder in the manifest")
    run_dir = _resolve_run_dir(str(raw_dir), results_dir, sha256)
    if run_dir is None:
        return RunInfo(agent, None, problem=f"run folder {raw_dir} not found")
    info = RunInfo(agent, run_dir)
    problems = []
    rj = run_json_path(run_dir)
    if rj.is_file():
        try:
            info.record = read_run(rj)
            info.run_json = info.record.data
            if sha256 and info.record.sha256 != sha256:
                problems.append(f"{rj}: not the run.json evaluated (sha256 {sha256[:12]} in the manifest, "
                                f"{info.record.sha256[:12]} now): the run changed after its evaluation")
        except RunFileError as exc:
            problems.append(str(exc))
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
    levels = run_dir / "levels.csv"
    if levels.is_file():  # optional: runs made before the ascent diagnostics have none
        try:
            lv = pd.read_csv(levels)
            if "timesteps" not in lv.columns:
                raise ValueError(f"needs a timesteps column, has {list(lv.columns)}")
            info.levels = lv
        except (ValueError, pd.errors.ParserError) as exc:
            problems.append(f"{levels}: unreadable ({exc})")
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
    episodes = load_episodes(path)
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
    with_dirs = {n for n, a in listed.items() if a.get("path") or a.get("run_dir")}
    for agent in sorted(set(trained) | with_dirs):
        entry = listed.get(agent, {})
        raw = entry.get("path") or entry.get("run_dir")
        runs[agent] = load_run(agent, raw, path, entry.get("run_json_sha256"))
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
