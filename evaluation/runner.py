"""Plan the episodes of an evaluation, run the missing ones and record everything.

:func:`run_evaluation` is what ``python -m evaluation run`` calls: it builds the
agents x scenarios x fidelities x seeds plan, skips the keys already in the
results folder, runs the rest on an executor, writes each result as it arrives,
compacts ``episodes.parquet`` and updates ``manifest.json``.
"""
from __future__ import annotations

import sys
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from evaluation.agents import AgentSpec
from evaluation.episode import (DEFAULT_SETTINGS, EpisodeResult, EpisodeSettings, EpisodeTask,
                                default_timeout, failed_result, run_episode)
from evaluation.executors import LocalExecutor, RayExecutor
from evaluation.manifest import check_compatible, now_iso, read_manifest, write_manifest
from evaluation.store import ResultStore
from weatherfit.fidelities import FIDELITIES, slowest_first
from weatherfit.plumbing.locks import exclusive

#: The results folder's lock file (held with weatherfit.plumbing.locks: one writer per folder).
LOCK_NAME = ".lock"


def plan_tasks(
    agents: Sequence[AgentSpec],
    scenarios: Sequence[Any],
    fidelities: Sequence[str],
    seeds: Sequence[int],
    settings: EpisodeSettings = DEFAULT_SETTINGS,
) -> list[EpisodeTask]:
    """Every (agent, scenario, fidelity, seed) episode, in execution order.

    Parameters
    ----------
    agents : AgentSpec list
    scenarios : weatherfit.scenarios.Scenario list (unique names)
    fidelities : names of :data:`weatherfit.fidelities.FIDELITIES`
    seeds : evaluation seeds
    settings : EpisodeSettings
        How every episode is played (:class:`evaluation.episode.EpisodeSettings`).

    Returns
    -------
    list of EpisodeTask
        The slowest fidelity first (15 min episodes take about 4x the 1 h ones, so they
        start first); within a fidelity the agents of one (scenario, seed) are
        adjacent so that partial results are already paired.
    """
    order = slowest_first(fidelities)  # one line naming an unknown fidelity
    from training.env.building import building_key

    building = building_key(settings.building)  # a key or a config path; one line if neither
    for a in agents:
        if a.building is not None and a.building != building:
            raise ValueError(f"agent {a.name!r} ({a.path}) was trained on the {a.building} building; evaluate it "
                             f"with --building {a.building} (into its own --out folder), not {building}")
    names = [s.name for s in scenarios]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise ValueError(f"scenario names must be unique, repeated: {dupes}")
    tasks = [
        EpisodeTask(agent=a, scenario=s, fidelity=f, eval_seed=int(seed), **asdict(settings))
        for f in order
        for s in scenarios
        for seed in dict.fromkeys(seeds)
        for a in agents
    ]
    return tasks


@dataclass
class RunSummary:
    """What an invocation did and the state of its planned episodes."""

    planned: int
    skipped: int
    ran: int
    ok: int
    failed: int
    wall_time_s: float
    results: pd.DataFrame = field(repr=False)
    manifest: dict = field(repr=False, default_factory=dict)

    @property
    def any_failed(self) -> bool:
        """Whether any planned episode is recorded as failed (now or in an earlier run)."""
        return bool((self.results["status"] == "failed").any()) if len(self.results) else False


def todo_tasks(store: ResultStore, tasks: Sequence[EpisodeTask], retry_failed: bool = False) -> list[EpisodeTask]:
    """The tasks still to run: not recorded, failed (with ``retry_failed``), or missing traces."""
    status = store.status_by_key()
    out = []
    for t in tasks:
        s = status.get(t.key)
        if s is None or (s == "failed" and retry_failed):
            out.append(t)
        elif s == "ok" and t.traces and not store.has_traces(t.key_fields()):
            out.append(t)  # asked for traces this time: rerun to get them
    return out


def summary_table(df: pd.DataFrame) -> pd.DataFrame:
    """Episode counts and mean metrics per agent, scenario set, fidelity, weather, 15 min convention and action mode.

    The settings are kept apart, never averaged together.
    """
    if df.empty:
        return pd.DataFrame()
    keys = ["agent", "scenario_set", "fidelity", "weather", "reward_aggregation", "actions"]
    g = df.groupby([k for k in keys if k in df.columns], sort=True, dropna=False)
    out = g.agg(
        ok=("status", lambda s: int((s == "ok").sum())),
        failed=("status", lambda s: int((s == "failed").sum())),
        reward_mean=("reward_mean", "mean"),
        energy_kwh=("energy_kwh", "mean"),
        comfort_violation_pct=("comfort_violation_pct", "mean"),
        comfort_violation_days=("comfort_violation_days", "mean"),
    )
    return out.reset_index()


def run_evaluation(
    out: str | Path,
    agents: Sequence[AgentSpec],
    scenarios: Sequence[Any],
    fidelities: Sequence[str] = tuple(FIDELITIES),
    seeds: Sequence[int] = (0,),
    *,
    settings: EpisodeSettings = DEFAULT_SETTINGS,
    retry_failed: bool = False,
    executor: LocalExecutor | RayExecutor | None = None,
    quiet: bool = False,
    episode_fn: Callable[[EpisodeTask], EpisodeResult] = run_episode,
    argv: Sequence[str] | None = None,
    episode_timeout: float | None = None,
) -> RunSummary:
    """Run (or resume) an evaluation into the results folder ``out``.

    Parameters
    ----------
    out : path
        ``results/NAME``.
    agents, scenarios, fidelities, seeds
        The plan (see :func:`plan_tasks`).
    settings : EpisodeSettings
        How every episode is played (:class:`evaluation.episode.EpisodeSettings`).
    retry_failed : bool
        Also rerun the episodes recorded as failed.
    executor : LocalExecutor or RayExecutor, optional
        Default: a local pool with one worker per core.
    quiet : bool
        No progress bar.
    episode_fn : callable
        Runs one task in a worker (picklable); tests inject a fake here.
    argv : sequence of str, optional
        Command line, recorded in the manifest.
    episode_timeout : float, optional
        Wall-clock limit of every episode in seconds; default
        :func:`evaluation.episode.default_timeout` (10x an upper estimate of its time).
        An episode past it is recorded as failed with the error ``timeout: ...`` and its
        worker is killed and replaced.

    Returns
    -------
    RunSummary

    Raises
    ------
    weatherfit.plumbing.locks.FolderBusy
        Another evaluation writes to ``out`` (or its lock file's name holds something not ours:
        ``LockRefused``); nothing was done.
    """
    from evaluation.manifest import MANIFEST_VERSION

    t0 = time.perf_counter()
    store = ResultStore(out)
    store.check_owned(MANIFEST_VERSION)  # a folder not ours is neither merged into nor cleaned
    store.root.mkdir(parents=True, exist_ok=True)
    with exclusive(store.root / LOCK_NAME, "another evaluation", advice="wait for it or use another --out"):
        return _run_locked(t0, store, agents, scenarios, fidelities, seeds, settings, retry_failed, executor,
                           quiet, episode_fn, argv, episode_timeout)


def _building_record(building: str) -> dict[str, Any]:
    """The manifest's building settings: key and model hash, and a user building's config."""
    from training.env.building import get_building

    b = get_building(building)
    out: dict[str, Any] = {"building": building, "model_sha256": b.model_sha256()}
    if b.config is not None:
        out["building_config"] = b.config_dict
    return out


def _run_locked(t0, store, agents, scenarios, fidelities, seeds, settings, retry_failed, executor, quiet,
                episode_fn, argv, episode_timeout=None) -> RunSummary:
    from tqdm.auto import tqdm

    store.remove_partial_files()
    store.restore_from_compacted()  # a fresh clone of a landed evaluation has its rows, not its files
    tasks = plan_tasks(agents, scenarios, fidelities, seeds, settings)
    existing = read_manifest(store)
    check_compatible(existing, agents, scenarios, settings.building)
    todo = todo_tasks(store, tasks, retry_failed=retry_failed)
    executor = executor or LocalExecutor()
    # The manifest's settings, in the order it has always recorded them.
    recorded = {"fidelities": list(fidelities), "seeds": [int(x) for x in seeds],
                "episode_days": settings.episode_days, "start_day": settings.start_day,
                "weather": settings.weather, "reward_aggregation": settings.reward_aggregation,
                "actions": settings.actions, "traces": settings.traces, "retry_failed": retry_failed,
                **_building_record(settings.building)}
    invocation = {"id": uuid.uuid4().hex, "start_time": now_iso(), "end_time": None, "wall_time_s": None,
                  "argv": list(argv) if argv is not None else None, "executor": executor.name,
                  "address": getattr(executor, "address", None),
                  "workers": getattr(executor, "workers", None), "planned": len(tasks),
                  "to_run": len(todo)}
    manifest = write_manifest(store, existing, agents, scenarios, recorded, invocation)

    n_ok = n_failed = 0
    if todo:
        bar = tqdm(total=len(todo), desc=f"evaluate {store.root.name}", unit="ep", disable=quiet,
                   file=sys.stderr, dynamic_ncols=True, smoothing=0.1)
        try:
            limit = episode_timeout if episode_timeout is not None else default_timeout
            for outcome in executor.map_unordered(episode_fn, todo, timeout=limit):
                result = outcome.result
                if outcome.exception is not None or result is None:
                    result = failed_result(outcome.task, outcome.exception or RuntimeError("no result"))
                store.write_episode(result.row, result.traces, result.error_text)
                if result.row["status"] == "ok":
                    n_ok += 1
                else:
                    n_failed += 1
                    if not quiet:
                        bar.write(f"FAILED {outcome.task.agent.name} {outcome.task.scenario.name} "
                                  f"{outcome.task.fidelity} seed {outcome.task.eval_seed}: {result.row['error']}")
                bar.set_postfix(ok=n_ok, failed=n_failed, refresh=False)
                bar.update(1)
        finally:
            bar.close()

    store.compact()
    from evaluation.analysis import load_results

    df = load_results(store.compacted_path)
    planned_keys = {t.key for t in tasks}
    df = df[df["key"].isin(planned_keys)].reset_index(drop=True)
    wall = time.perf_counter() - t0
    invocation.update(end_time=now_iso(), wall_time_s=wall, ran=n_ok + n_failed, ok=n_ok, failed=n_failed,
                      episodes_ok=int((df["status"] == "ok").sum()),
                      episodes_failed=int((df["status"] == "failed").sum()))
    manifest = write_manifest(store, manifest, agents, scenarios, recorded, invocation)
    return RunSummary(planned=len(tasks), skipped=len(tasks) - len(todo), ran=n_ok + n_failed, ok=n_ok,
                      failed=n_failed, wall_time_s=wall, results=df, manifest=manifest)
