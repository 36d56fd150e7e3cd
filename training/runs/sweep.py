"""A training sweep: one run per (algorithm, seed), in parallel, resumable.

Each run is ``python -m training train ... --out OUT/<algo>-s<seed>`` in its own
process (its envs stepped in turn on one CPU: one core per run), on a local pool of workers or
as Ray tasks on a cluster. A run folder that already holds a ``run.json`` is resumed
(``--resume``: from its latest checkpoint, bit-for-bit); a complete one is skipped, so
rerunning the same sweep command continues where it stopped, across sessions.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from collections.abc import Sequence

import pandas as pd

from weatherfit.plumbing.cli_args import day_of_year, int_range, positive_float, positive_int, seed_int
from training.runs.run_folder import RUN_JSON, SWEEP_LOG, RunFileError, RunFolder, read_run

LOG_NAME = SWEEP_LOG
#: An upper estimate of a training run's wall time: start-up (base episode, first
#: evaluation) plus seconds per environment step. The zoo measured 0.009-0.02 s per step
#: (20,160 steps in 188-402 s, 2 cores); the estimate allows a few times that.
RUN_STARTUP_S = 120.0
RUN_S_PER_STEP = 0.05
#: The default wall-clock limit of one run's process is this many times the estimate.
RUN_TIMEOUT_FACTOR = 10.0


def default_run_timeout(timesteps: int) -> float:
    """Default wall-clock limit of one ``python -m training train`` process, in seconds.

    E.g. 11,280 s = 3.1 h for the zoo's 20,160 steps, which took 3-7 minutes.
    """
    return RUN_TIMEOUT_FACTOR * (RUN_STARTUP_S + RUN_S_PER_STEP * timesteps)


@dataclass
class SweepRun:
    """One (algorithm, seed) run of a sweep."""

    algo: str
    seed: int
    out: Path

    @property
    def name(self) -> str:
        """The run folder's name (``<algo>-s<seed>``)."""
        return self.out.name

    def status(self) -> str:
        """``new``, or the ``status`` of its run.json (running / stopped / complete / failed)."""
        if not RunFolder(self.out).has_record():
            return "new"
        try:
            return str(read_run(self.out).status or "unknown")
        except ValueError:
            return "unreadable"

    def needs_work(self, timesteps: int) -> bool:
        """True unless the run is complete with at least ``timesteps`` steps."""
        if self.status() != "complete":
            return True
        try:
            done = int(read_run(self.out).timesteps or 0)
        except (OSError, ValueError, TypeError):
            return True
        return done < timesteps

    def command(self, timesteps: int, train_args: Sequence[str]) -> list[str]:
        """The ``python -m training train`` command line that runs or resumes this run."""
        cmd = [sys.executable, "-m", "training", "train", "--algo", self.algo, "--seed", str(self.seed),
               "--timesteps", str(timesteps), "--out", str(self.out), "--quiet", *train_args]
        if self.status() != "new":
            cmd.append("--resume")
        return cmd


def plan(algos: Sequence[str], seeds: Sequence[int], out: str | Path, label: str = "") -> list[SweepRun]:
    """The runs of a sweep, ``OUT/<algo>-s<seed>`` (``OUT/<algo>-<label>-s<seed>`` for a variant)."""
    from training.learning.curricula import curriculum_names
    from training.runs.train_run import LABEL_PATTERN

    unknown = [a for a in algos if a not in curriculum_names()]
    if unknown:
        raise ValueError(f"unknown algorithms {unknown}; choose from {curriculum_names()}")
    if label and not LABEL_PATTERN.fullmatch(label):
        raise ValueError(f"--label must be letters, digits, '.' or '_', got {label!r}")
    stem = (lambda a: f"{a}-{label}") if label else (lambda a: a)
    return [SweepRun(a, int(s), Path(out) / f"{stem(a)}-s{s}") for a in algos for s in seeds]


def on_cpu(cmd: Sequence[str], cpu: int) -> list[str]:
    """``cmd`` run on one CPU: its process and all it starts inherit ``{cpu}`` (Linux).

    A Python stub sets the affinity and execs ``cmd`` (``cmd[0]`` an absolute path), so
    it holds before the command's first thread exists (``Popen(preexec_fn=...)`` is not
    safe in a threaded parent such as the sweep's pool).
    """
    stub = f"import os, sys; os.sched_setaffinity(0, {{{int(cpu)}}}); os.execv(sys.argv[1], sys.argv[1:])"
    return [sys.executable, "-c", stub, *cmd]


def _run_local(cmd: list[str], log: str, timeout: float | None = None,
               pin: bool = False) -> tuple[int, float, str]:
    """Run one training process; returns (return code, wall seconds, note).

    Past ``timeout`` seconds the process and everything it started (its own session:
    subprocess environments, EnergyPlus) are killed; the note then says so, and the
    run folder keeps its last checkpoint for a later ``--resume``. With ``pin`` the
    process runs on a CPU no other process has claimed (:mod:`weatherfit.plumbing.cpu_claims`;
    a run keeps its envs, their EnergyPlus threads and its update on one CPU, and two
    runs left to the scheduler could share one while another idles); the claim is
    held until it ends. With every CPU claimed, it runs unpinned.
    """
    from weatherfit.plumbing.cpu_claims import claim_cpu

    Path(log).parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    claim = claim_cpu() if pin else None
    try:
        with open(log, "a") as fh:
            fh.write(f"\n$ {' '.join(cmd)}\n" + ("" if claim is None else f"[sweep] on CPU {claim.cpu}\n"))
            fh.flush()
            rc, note = _wait_killing_on_timeout(cmd if claim is None else on_cpu(cmd, claim.cpu), fh, timeout)
    finally:
        if claim is not None:
            claim.release()
    return rc, time.perf_counter() - t0, note


def _wait_killing_on_timeout(cmd: list[str], fh: Any, timeout: float | None) -> tuple[int, str]:
    """Run ``cmd`` in its own session writing to ``fh``; past ``timeout`` kill the session."""
    proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        return proc.wait(timeout=timeout), ""
    except BaseException as exc:  # the limit, or Ctrl-C / an error in the sweep itself
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        rc = proc.wait()
        if not isinstance(exc, subprocess.TimeoutExpired):
            raise
        note = f"timeout: killed after {timeout:.0f} s (resume later with the same sweep command)"
        fh.write(f"\n[sweep] {note}\n")
        return rc, note


def _episodes(run: SweepRun) -> int | None:
    try:
        return int(read_run(run.out).episodes)
    except (OSError, ValueError, TypeError):
        return None


def sweep(algos: Sequence[str], seeds: Sequence[int], timesteps: int, out: str | Path, *,
          train_args: Sequence[str] = (), executor: str = "local", workers: int | None = None,
          address: str | None = None, quiet: bool = False,
          run_timeout: float | None = None, label: str = "") -> pd.DataFrame:
    """Run (or continue) a sweep.

    Returns one row per run (algo, seed, run, status, episodes, rc, wall_s, note).

    Parameters
    ----------
    algos, seeds : the grid.
    timesteps : environment steps per run (a larger value than before extends finished runs).
    out : sweep folder.
    train_args : extra arguments for ``python -m training train`` (``--episode-days D``,
        ``--stop-after-episodes N`` ...); they must be the same on every continuation.
    executor : ``local`` (a pool of ``workers`` processes, default one per core) or ``ray``.
    address : Ray cluster address (default: start or join a local instance).
    run_timeout : wall-clock limit of each run's process in seconds (default
        :func:`default_run_timeout`); past it the process group is killed, ``note`` says
        ``timeout`` and the run stays resumable.
    label : a variant of the algorithms (``TrainConfig.label``): runs are named
        ``<algo>-<label>-s<seed>`` and trained with ``--label``.

    Notes
    -----
    A run whose folder is locked by another process (a training run in progress) is
    skipped with a message; its ``note`` says so.
    """
    import os

    from tqdm import tqdm

    from training.runs.run_lock import lock_path, run_is_locked

    runs = plan(algos, seeds, out, label)
    if label:
        train_args = [*train_args, "--label", label]
    limit = run_timeout if run_timeout is not None else default_run_timeout(timesteps)
    busy = {r.name for r in runs if run_is_locked(r.out)}
    for r in runs:
        if r.name in busy:
            print(f"training sweep: skipping {r.name}: another process is training it (it holds "
                  f"{lock_path(r.out)}); rerun the sweep once it has finished", file=sys.stderr)
    todo = [r for r in runs if r.name not in busy and r.needs_work(timesteps)]
    rows: dict[str, dict] = {r.name: {"algo": r.algo, "seed": r.seed, "run": str(r.out), "rc": 0,
                                     "wall_s": 0.0, "note": "skipped: locked by another process"
                                     if r.name in busy else ""} for r in runs}
    cmds = {r.name: r.command(timesteps, train_args) for r in todo}
    logs = {r.name: str(r.out / LOG_NAME) for r in todo}
    bar = tqdm(total=len(todo), desc="training runs", unit="run", disable=quiet)
    if executor == "local":
        n = workers or os.cpu_count() or 1
        with ThreadPoolExecutor(max_workers=n) as pool:
            futures = {pool.submit(_run_local, cmds[r.name], logs[r.name], limit, True): r for r in todo}
            for fut in as_completed(futures):
                r = futures[fut]
                rows[r.name]["rc"], rows[r.name]["wall_s"], rows[r.name]["note"] = fut.result()
                bar.update()
    elif executor == "ray":
        import ray

        if not ray.is_initialized():
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        remote = ray.remote(num_cpus=1, max_retries=0)(_run_local)
        # The limit is enforced inside the task (it kills its own process group).
        refs = {remote.remote(cmds[r.name], logs[r.name], limit): r for r in todo}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            r = refs[done[0]]
            rows[r.name]["rc"], rows[r.name]["wall_s"], rows[r.name]["note"] = ray.get(done[0])
            bar.update()
    else:
        raise ValueError(f"executor must be 'local' or 'ray', got {executor!r}")
    bar.close()
    for r in runs:
        rows[r.name]["status"] = r.status()
        rows[r.name]["episodes"] = _episodes(r)
    return pd.DataFrame(list(rows.values()),
                        columns=["algo", "seed", "run", "status", "episodes", "rc", "wall_s", "note"])


STATUS_COLUMNS = ("run", "algo", "label", "seed", "building", "status", "episodes", "timesteps",
                  "target_timesteps", "wall_time_s", "phi0_first", "phi0_last", "phi0_last_episode")


def sweep_status(out: str | Path) -> pd.DataFrame:
    """Where every run of a sweep folder stands (from run.json and eval_curve.csv).

    Parameters
    ----------
    out : a sweep folder (``OUT/<run>/run.json``).

    Returns
    -------
    One row per run folder, :data:`STATUS_COLUMNS`: the building it trains on (as its
    run.json records it: ``training.env.building.building_of_record``), training status, episodes and
    environment steps done (of a run not complete: its latest checkpoint's, where it resumes),
    the target, the summed wall time of its processes (s), and
    the training curve's φ0 reward per hour at its first and latest evaluation (with the
    episode of the latest; NaN before any).
    """
    from training.env.building import building_of_record

    rows = []
    for run in (RunFolder(p.parent) for p in sorted(Path(out).glob(f"*/{RUN_JSON}"))):
        try:
            rec = run.record()
        except RunFileError as exc:  # one bad run.json is one row saying so; the others are read
            rows.append({"run": run.name, "status": f"unreadable: {exc}"})
            continue
        cfg = rec.config
        first = last = last_ep = float("nan")
        c = run.eval_curve()
        if c is not None:
            c = c[c["scenario"] == "phi0"].sort_values("episode")
            if len(c):
                first, last, last_ep = (float(c["reward_mean"].iloc[0]), float(c["reward_mean"].iloc[-1]),
                                        float(c["episode"].iloc[-1]))
        try:
            building = building_of_record(cfg.get("building"), cfg.get("model_sha256"))
        except ValueError:
            building = f"{cfg.get('building')} (unknown model)"
        episodes, steps = rec.data.get("episodes", 0), rec.data.get("num_timesteps", 0)
        if rec.status != "complete":  # its record holds its last process' start; its checkpoint, the truth
            try:
                ckpt = run.checkpoint_progress()
            except RunFileError as exc:
                rows.append({"run": run.name, "status": f"unreadable: {exc}"})
                continue
            if ckpt is not None and ckpt.num_timesteps >= (steps or 0):
                episodes, steps = ckpt.episodes, ckpt.num_timesteps
        rows.append({"run": run.name, "algo": rec.algo, "label": cfg.get("label", ""),
                     "seed": rec.seed, "building": building, "status": rec.status,
                     "episodes": episodes, "timesteps": steps,
                     "target_timesteps": rec.timesteps, "wall_time_s": rec.data.get("wall_time_s", 0.0),
                     "phi0_first": first, "phi0_last": last, "phi0_last_episode": last_ep})
    return pd.DataFrame(rows, columns=list(STATUS_COLUMNS))


def add_status_parser(sub) -> None:
    """``python -m training status OUT``: the argparse subcommand."""
    p = sub.add_parser("status", help="where every run of a sweep folder stands",
                       description="One line per run of a sweep folder: status, episodes, steps, wall "
                                   "time, the φ0 training-curve reward at its first and latest evaluation.")
    p.add_argument("out", type=Path, help="sweep folder (holds <run>/run.json)")
    p.add_argument("--csv", type=Path, default=None, help="also write the table to this CSV")
    p.add_argument("--require-timesteps", type=positive_int, default=None, metavar="N",
                   help="exit 2 unless every run has at least N environment steps (a milestone's gate)")
    p.set_defaults(func=_cmd_status)


def _cmd_status(args) -> int:
    from weatherfit.plumbing.atomic import write_text
    from weatherfit.plumbing.cli_args import refuse

    if not args.out.is_dir():
        return refuse("python -m training status", f"{args.out}: no such sweep folder")
    table = sweep_status(args.out)
    if table.empty:
        return refuse("python -m training status", f"{args.out}: holds no run folders (<run>/run.json)")
    bad = table["status"].astype(str).str.startswith("unreadable: ")
    for status in table.loc[bad, "status"]:
        print(f"python -m training status: {' '.join(status.split())[:400]}", file=sys.stderr)
    table.loc[bad, "status"] = "unreadable"
    for col in ("episodes", "timesteps", "wall_time_s"):
        table[col] = table[col].fillna(0)
    table[["episodes", "timesteps"]] = table[["episodes", "timesteps"]].astype(int)
    if args.csv is not None:
        write_text(args.csv, table.to_csv(index=False))
    print(table.to_string(index=False, float_format=lambda x: f"{x:.4f}"))
    total = table["timesteps"].sum()
    print(f"{len(table)} runs, {total:,} environment steps, {table['wall_time_s'].sum() / 3600:.2f} h of run "
          "processes")
    if args.require_timesteps is not None:
        short = table[table["timesteps"] < args.require_timesteps]
        if len(short):
            names = ", ".join(f"{r.run} ({r.timesteps:,})" for r in short.itertuples())
            return refuse("python -m training status",
                          f"{args.out}: {len(short)} of {len(table)} runs have fewer than "
                          f"{args.require_timesteps:,} steps: {names}; train them further first")
    return 1 if bad.any() else 0


def add_sweep_parser(sub) -> None:
    """``python -m training sweep``: the argparse subcommand."""
    p = sub.add_parser("sweep", help="train one run per (algorithm, seed), in parallel, resumable",
                       description="Train one run per (algorithm, seed) into OUT/<algo>-s<seed>; rerun "
                                   "the same command to resume. Arguments after `--` go to every "
                                   "`python -m training train` (e.g. -- --eval-every 5).")
    from training.learning.curricula import ALGORITHMS, curriculum_names

    p.add_argument("--algos", nargs="+", default=list(ALGORITHMS), choices=curriculum_names())
    p.add_argument("--seeds", nargs="+", type=seed_int, default=[0, 1, 2])
    p.add_argument("--timesteps", type=positive_int, required=True, help="environment steps per run")
    p.add_argument("--episode-days", type=day_of_year, default=None,
                   help="episode windows of D days (default: full years)")
    p.add_argument("--stop-after-episodes", type=positive_int, default=None,
                   help="checkpoint and stop each run after this many episodes (continue later)")
    p.add_argument("--executor", choices=("local", "ray"), default="local")
    p.add_argument("--address", default=None, help="Ray cluster address")
    p.add_argument("--workers", type=int_range(1, 256), default=None, help="local workers (default: one per core)")
    p.add_argument("--run-timeout", type=positive_float, default=None, metavar="SECONDS",
                   help="wall-clock limit of each run's process; past it the run is killed and left "
                        "resumable (default: 10x an upper estimate, about 3 h for 20,160 steps)")
    p.add_argument("--label", default="",
                   help="a variant (e.g. gamma0.005 with -- --ascent-gamma 0.005): runs OUT/<algo>-<label>-s<seed>, "
                        "reported as algorithm <algo>-<label>")
    from training.runs.train_run import ANCHORS  # train's own choices (train_command imports it too)

    p.add_argument("--anchor", choices=ANCHORS, default="base",
                   help="where the ascent starts (`training train --anchor`); first-observation, the "
                        "original code's, is an ablation: without --label the runs are labelled firstobs")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--quiet", action="store_true")
    p.add_argument("train_args", nargs="*", help="extra arguments for `python -m training train` (after --)")
    p.set_defaults(func=_cmd_sweep)


def _cmd_sweep(args) -> int:
    extra = list(args.train_args)
    if args.episode_days:
        extra += ["--episode-days", str(args.episode_days)]
    if args.stop_after_episodes:
        extra += ["--stop-after-episodes", str(args.stop_after_episodes)]
    label = args.label
    if args.anchor != "base":
        from training.learning.curricula import ascent_curricula
        from training.runs.train_run import ANCHOR_LABEL
        from weatherfit.plumbing.cli_args import refuse

        other = [a for a in args.algos if a not in ascent_curricula()]
        if other:
            return refuse("python -m training sweep", f"--anchor {args.anchor} changes only where the "
                          f"uncertainty ascent starts ({', '.join(ascent_curricula())}); drop {', '.join(other)} "
                          "from --algos")
        extra += ["--anchor", args.anchor]
        label = label or ANCHOR_LABEL  # the run folders carry the label the runs get
    t0 = time.perf_counter()
    table = sweep(args.algos, args.seeds, args.timesteps, args.out, train_args=extra, executor=args.executor,
                  workers=args.workers, address=args.address, quiet=args.quiet,
                  run_timeout=args.run_timeout, label=label)
    print(table.to_string(index=False, float_format=lambda x: f"{x:.0f}"))
    print(f"sweep wall time {time.perf_counter() - t0:.0f} s; logs in {args.out}/<run>/{LOG_NAME}")
    failed = table[(table["rc"] != 0) | (table["status"] == "failed") | table["note"].str.startswith("timeout")]
    return 1 if len(failed) else 0
