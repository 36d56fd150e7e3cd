r"""``python -m evaluation``: run evaluations and summarise results folders.

Examples
--------
::

    python -m evaluation run --agents runs/A rbc random --scenarios phi0 extreme us120 \\
        --fidelity 1h 15min --seeds 0 1 2 --out results/NAME
    python -m evaluation summary results/NAME
    python -m evaluation summary results/NAME --check   # exit 1 while any episode failed
"""
from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from evaluation.schema import ACTION_MODES, REWARD_AGGREGATIONS
from weatherfit.fidelities import FIDELITIES
from weatherfit.plumbing.locks import FolderBusy
from training.env.building import BUILDINGS, DEFAULT_BUILDING, building_type
from weatherfit.plumbing.cli_args import (OneLineParser, day_of_year, int_range, positive_float, positive_int, refuse,
                                          seed_int)
from weatherfit.scenarios import SCENARIO_SETS, WEATHER_MODES


def select_scenarios(tokens: Sequence[str], weather: str = "ou") -> list:
    """Scenarios named on the command line: set names and/or single scenario names.

    Parameters
    ----------
    tokens : sequence of str
        ``phi0``, ``extreme``, ``us120`` (whole sets) or scenario names (``drought``, a
        us120 station stem, ...).
    weather : {"ou", "real"}

    Returns
    -------
    list of weatherfit.scenarios.Scenario
        In the order given, without duplicates.
    """
    from weatherfit.scenarios import load_scenarios

    sets = [t for t in tokens if t in SCENARIO_SETS]
    singles = [t for t in tokens if t not in SCENARIO_SETS]
    needed = list(SCENARIO_SETS) if singles else sets
    loaded = load_scenarios(tuple(dict.fromkeys(needed)), weather=weather)
    by_name = {s.name: s for s in loaded}
    unknown = [t for t in singles if t not in by_name]
    if unknown:
        examples = [s.name for s in loaded if s.scenario_set != "us120"]
        raise ValueError(f"unknown scenarios {unknown}; give a set ({', '.join(SCENARIO_SETS)}), "
                         f"one of {examples} or a us120 station stem")
    out: dict[str, object] = {}
    for t in tokens:
        for s in (loaded if t in SCENARIO_SETS else [by_name[t]]):
            if t in SCENARIO_SETS and s.scenario_set != t:
                continue
            out.setdefault(s.name, s)
    return list(out.values())


def build_parser() -> argparse.ArgumentParser:
    """The ``python -m evaluation`` parser (subcommands run, summary, ...)."""
    p = OneLineParser(prog="python -m evaluation", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="evaluate agents on scenarios (resumable)")
    r.add_argument("--agents", nargs="+", required=True,
                   help="the baselines rbc, random; run folders (with run.json); SB3 model zips (with "
                        "<stem>_vecnormalize.pkl beside them when trained under VecNormalize); factories "
                        "package.module:name returning a policy with act(observation); NAME=SPEC names a zip "
                        "or a factory (docs/own-agent.md)")
    r.add_argument("--scenarios", nargs="+", default=list(SCENARIO_SETS),
                   help="scenario sets (phi0 extreme us120) and/or scenario names; default all sets")
    r.add_argument("--fidelity", nargs="+", choices=list(FIDELITIES), default=list(FIDELITIES),
                   help="simulation timestep: 1h (training fidelity) and/or 15min (the Sim2Real proxy)")
    r.add_argument("--seeds", nargs="+", type=seed_int, default=[0], help="evaluation (reset) seeds")
    r.add_argument("--out", required=True, help="results folder, e.g. results/NAME")
    r.add_argument("--executor", choices=["local", "ray"], default="local")
    r.add_argument("--address", default=None, help="Ray cluster address (with --executor ray)")
    r.add_argument("--workers", type=int_range(1, 1024), default=None,
                   help="worker processes / CPUs (default: one per core)")
    r.add_argument("--tasks-per-worker", type=positive_int, default=None,
                   help="episodes before a worker process is replaced (EnergyPlus leaks memory)")
    r.add_argument("--episode-days", type=day_of_year, default=None, help="days per episode (default: the full year)")
    r.add_argument("--start-day", type=day_of_year, default=None,
                   help="first day of year of short episodes (default: drawn from the eval seed)")
    r.add_argument("--weather", choices=list(WEATHER_MODES), default="ou",
                   help="ou: base weather + the scenario's OU noise; real: us120 stations' own EPWs")
    r.add_argument("--reward-aggregation", choices=list(REWARD_AGGREGATIONS), default="mean",
                   help="15 min hourly reward: mean of the 4 sub-steps (default) or the last one (original code)")
    r.add_argument("--actions", choices=list(ACTION_MODES), default="deterministic",
                   help="trained agents act with the policy mean (default) or a sample from it "
                        "(stochastic: exploration on, as the original evaluated); baselines act the same")
    r.add_argument("--building", type=building_type, default=None, metavar="KEY|CONFIG.json",
                   help=f"building: one of {', '.join(sorted(BUILDINGS))} or an own building's config file "
                        "(default: the one the trained agents' run.json record, else the --out "
                        f"folder's, else {DEFAULT_BUILDING}, the paper's); one building per --out folder")
    r.add_argument("--episode-timeout", type=positive_float, default=None, metavar="SECONDS",
                   help="wall-clock limit of every episode; past it the episode is recorded as failed "
                        "(timeout) and its worker replaced (default: 10x an upper estimate of the "
                        "episode's time, e.g. about 20 min for a full year at 1 h)")
    r.add_argument("--traces", action="store_true", help="also write per-step traces to traces/*.parquet")
    r.add_argument("--retry-failed", action="store_true", help="rerun episodes recorded as failed")
    r.add_argument("--quiet", action="store_true", help="no progress bar or summary table")

    s = sub.add_parser("summary", help="print the summary table of a results folder")
    s.add_argument("results", help="results folder or parquet file")
    s.add_argument("--check", action="store_true",
                   help="exit 1 when any episode of the folder is recorded as failed (the end of a multi-step "
                        "evaluation such as `make evaluate-zoo`)")
    return p


def _print_table(df: pd.DataFrame) -> None:
    from evaluation.runner import summary_table

    table = summary_table(df)
    if table.empty:
        print("no episodes")
        return
    with pd.option_context("display.width", 200, "display.max_rows", 500, "display.float_format", "{:.4g}".format):
        print(table.to_string(index=False))


def default_building(agents: Sequence, out: str | os.PathLike) -> str:
    """The building of an evaluation without ``--building``.

    The trained agents' (their run.json: an old run of ``5zone`` without a model hash is the
    Sinergym 3.5.1 model), else the results folder's (its manifest), else the default.

    Raises
    ------
    ValueError
        The trained agents were trained on different buildings.
    """
    trained = sorted({a.building for a in agents if a.building is not None})
    if len(trained) > 1:
        raise ValueError(f"the agents were trained on different buildings ({', '.join(trained)}); evaluate each "
                         "building's agents into their own --out folder with --building")
    if trained:
        return trained[0]
    from evaluation.manifest import manifest_building, read_manifest
    from evaluation.store import ResultStore

    manifest = read_manifest(ResultStore(out)) if Path(out).is_dir() else None
    return manifest_building(manifest) if manifest else DEFAULT_BUILDING


def cmd_run(args: argparse.Namespace, argv: Sequence[str]) -> int:
    """Run ``python -m evaluation run`` from the parsed flags; returns the exit code."""
    from evaluation.agents import resolve_agents
    from evaluation.executors import DEFAULT_TASKS_PER_WORKER, make_executor
    from evaluation.episode import EpisodeSettings
    from evaluation.runner import run_evaluation

    from weatherfit.plumbing.output_paths import check_output_dir

    args.out = str(check_output_dir(args.out, "--out"))  # before agents or scenarios are read
    if args.start_day is not None and args.episode_days is None:
        raise ValueError("--start-day needs --episode-days (a full-year episode starts on 1 January)")
    agents = resolve_agents(args.agents)
    building = args.building or default_building(agents, args.out)
    scenarios = select_scenarios(args.scenarios, weather=args.weather)
    executor = make_executor(args.executor, workers=args.workers, address=args.address,
                             tasks_per_worker=args.tasks_per_worker or DEFAULT_TASKS_PER_WORKER)
    summary = run_evaluation(
        args.out, agents, scenarios, args.fidelity, args.seeds,
        settings=EpisodeSettings(episode_days=args.episode_days, start_day=args.start_day, weather=args.weather,
                                 reward_aggregation=args.reward_aggregation, actions=args.actions,
                                 traces=args.traces, building=building),
        retry_failed=args.retry_failed, executor=executor, quiet=args.quiet, argv=argv,
        episode_timeout=args.episode_timeout,
    )
    n_failed = int((summary.results["status"] == "failed").sum()) if len(summary.results) else 0
    if not args.quiet:
        _print_table(summary.results)
        print(f"{summary.planned} episodes planned, {summary.skipped} already done, {summary.ran} run "
              f"({summary.ok} ok, {summary.failed} failed) in {summary.wall_time_s:.1f} s -> {args.out}")
    if n_failed:
        print(f"{n_failed} episode(s) failed: see {args.out}/errors/ and rerun with --retry-failed",
              file=sys.stderr)
        return 1
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (1 when any episode failed, 2 on bad input)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    try:
        if args.command == "run":
            return cmd_run(args, argv)
        from evaluation.analysis import load_results

        df = load_results(args.results)
        _print_table(df)
        n_failed = int((df["status"] == "failed").sum())
        if args.check and n_failed:
            print(f"{n_failed} episode(s) of {args.results} failed: see its errors/ and rerun the evaluation "
                  "with --retry-failed", file=sys.stderr)
            return 1
        return 0
    except (ValueError, FileNotFoundError, FolderBusy) as exc:
        return refuse(f"python -m evaluation {args.command}", exc)
    except KeyboardInterrupt:
        print(f"python -m evaluation {args.command}: interrupted; finished episodes are kept, rerun "
              "the same command to resume", file=sys.stderr)
        return 130
