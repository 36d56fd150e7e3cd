"""The evaluation from Python: :func:`evaluate`, what ``python -m evaluation run`` does, as a DataFrame.

It is safe from a plain script without an ``if __name__ == "__main__":`` guard. The local
executor's workers are spawned processes, and a spawned process normally re-runs the
parent's main script to rebuild its ``__main__`` (which, unguarded, would start the
evaluation again in every worker). The workers need nothing from the script (agents are
specs: a baseline, a run folder, a zip, an importable ``module:factory``), so while
:func:`evaluate` runs the main module reports itself as ``__main__``-named, the case in
which :mod:`multiprocessing` leaves a worker's ``__main__`` alone (as for ``python -m
pkg``, whose ``pkg.__main__`` is never re-run).
"""
from __future__ import annotations

import contextlib
import importlib.machinery
import multiprocessing as mp
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from weatherfit.fidelities import TRAINING_FIDELITY


@contextlib.contextmanager
def _workers_keep_their_main() -> Iterator[None]:
    """While inside, spawned workers do not re-run the parent's main script or module."""
    main = sys.modules.get("__main__")
    if main is None:
        yield
        return
    had = "__spec__" in vars(main)
    old = getattr(main, "__spec__", None)
    # multiprocessing.spawn.get_preparation_data: a main whose spec is named "__main__" is
    # not re-imported in the child (spawn._fixup_main_from_name returns at once).
    main.__spec__ = importlib.machinery.ModuleSpec("__main__", None)
    try:
        yield
    finally:
        if had:
            main.__spec__ = old
        else:
            del main.__spec__


def _agent_spec(agent: str | Callable[..., Any]) -> str:
    """A command-line agent spec for ``agent``: a string as is, a function as ``module:qualname``."""
    if isinstance(agent, str):
        return agent
    if callable(agent) and hasattr(agent, "__module__") and hasattr(agent, "__qualname__"):
        if agent.__module__ == "__main__" or "<locals>" in agent.__qualname__:
            raise ValueError(f"agent {agent.__qualname__!r} is defined in the script itself (or inside a function), "
                             "where the worker processes cannot import it; move it into a module (a .py file "
                             "beside the script) and pass it from there")
        return f"{agent.__module__}:{agent.__qualname__}"
    raise ValueError(f"agent {agent!r}: give a spec string (rbc, random, a run folder, a model .zip, "
                     "'package.module:factory') or an importable factory function")


def evaluate(
    agents: Sequence[str | Callable[..., Any]],
    *,
    out: str | Path,
    scenarios: Sequence[str] = ("phi0",),
    fidelity: Sequence[str] = (TRAINING_FIDELITY,),
    seeds: Sequence[int] = (0,),
    episode_days: int | None = None,
    start_day: int | None = None,
    weather: str = "ou",
    reward_aggregation: str = "mean",
    actions: str = "deterministic",
    building: str | None = None,
    executor: str = "local",
    workers: int | None = None,
    address: str | None = None,
    retry_failed: bool = False,
    quiet: bool = True,
) -> pd.DataFrame:
    """Evaluate agents on scenarios into the results folder ``out`` and return its rows.

    The same evaluation as ``python -m evaluation run`` (resumable: a rerun skips the
    finished episodes; ``out`` gets the same files and manifest).

    Parameters
    ----------
    agents : sequence
        Agent specs as on the command line (``rbc``, ``random``, a run folder, an SB3 model
        zip, ``package.module:factory``, ``NAME=`` + a zip or factory), or factory functions
        of an importable module (not of the script itself: the workers import them).
    out : path
        Results folder, e.g. ``results/mine``.
    scenarios : sequence of str
        Scenario sets (``phi0``, ``extreme``, ``us120``) and/or scenario names.
    fidelity : sequence of str
        Names of :data:`weatherfit.fidelities.FIDELITIES` (default: the training fidelity, 1 h).
    seeds : sequence of int
        Evaluation (reset) seeds: the OU noise realisations, common to all agents.
    episode_days : int, optional
        Days per episode (None: the full year).
    start_day : int, optional
        First day of year of short episodes (None: drawn from the seed).
    weather : {"ou", "real"}
    reward_aggregation : {"mean", "last"}
    actions : {"deterministic", "stochastic"}
    building : str, optional
        ``training.env.building.BUILDINGS`` key (None: as the command line chooses it, the
        run folders' building, else ``out``'s, else the default; a zip or a factory records
        none).
    executor : {"local", "ray"}
    workers : int, optional
        Worker processes (default: one per core).
    address : str, optional
        Ray cluster address.
    retry_failed : bool
        Rerun episodes recorded as failed.
    quiet : bool
        No progress bar (the default here).

    Returns
    -------
    pandas.DataFrame
        One row per planned episode (``evaluation.schema`` columns), ``status`` ``ok`` or
        ``failed`` with its error.

    Raises
    ------
    ValueError
        A bad agent, scenario or setting (one line naming it), before any episode runs.
    RuntimeError
        Called from a worker process that is still starting.
    weatherfit.plumbing.locks.FolderBusy
        Another evaluation writes to ``out`` (a ``RuntimeError``); nothing was done.
    """
    from evaluation.agents import resolve_agents
    from evaluation.cli import default_building, select_scenarios
    from evaluation.episode import EpisodeSettings
    from evaluation.executors import make_executor
    from evaluation.runner import run_evaluation

    if getattr(mp.current_process(), "_inheriting", False):
        raise RuntimeError("evaluation.evaluate() was called while a worker process was starting (the script runs "
                           "it at import); put the call under `if __name__ == '__main__':`")
    if isinstance(agents, str):
        agents = [agents]
    if isinstance(scenarios, str):
        scenarios = [scenarios]
    if isinstance(fidelity, str):
        fidelity = [fidelity]
    if start_day is not None and episode_days is None:
        raise ValueError("start_day needs episode_days (a full-year episode starts on 1 January)")
    specs = resolve_agents([_agent_spec(a) for a in agents])
    chosen = select_scenarios(list(scenarios), weather=weather)
    settings = EpisodeSettings(episode_days=episode_days, start_day=start_day, weather=weather,
                               reward_aggregation=reward_aggregation, actions=actions,
                               building=building or default_building(specs, out))
    runner = make_executor(executor, workers=workers, address=address)
    argv = ["evaluation.evaluate", *[s if isinstance(s, str) else _agent_spec(s) for s in agents]]
    with _workers_keep_their_main():
        summary = run_evaluation(out, specs, chosen, list(fidelity), [int(s) for s in seeds], settings=settings,
                                 retry_failed=retry_failed, executor=runner, quiet=quiet, argv=argv)
    return summary.results
