"""The learning proof: does a trained agent beat its own initial policy and the baselines.

``python -m reports learning results/learning --runs runs/learning/vanilla-s0 ... --out
runs/learning`` reads the evaluation results of the trained runs, their untrained policies
(``RUN/initial``, evaluated as agents ``<name>-initial``) and the RBC / random controllers on
the same episodes, and writes into ``--out``:

- ``learning_proof.csv``: one row per (action mode, comparison, training seed) — the run's
  reward per hour averaged over the paired episodes (scenario x fidelity x evaluation seed),
  the other agent's on the same episodes, and their difference — plus one ``mean`` row per
  comparison with the mean difference over training seeds, its SEM and the 95 % t interval
  (n - 1 degrees of freedom) and whether that interval excludes 0. Each action mode in which
  the untrained policies were evaluated gets its rows: ``deterministic`` (the policy mean: an
  untrained policy is then a fixed thermostat) and ``stochastic`` (sampled actions, as the
  original's untrained agent acted); the trained run is compared in the same mode, the RBC and
  random (which act the same in both) on the same episodes;
- ``learning_curve.csv`` / ``learning_curve.png``: the runs' own training curves
  (``eval_curve.csv``: reward per hour on the curve's scenarios against timesteps) with the
  baselines' evaluated rewards as horizontal lines;
- ``learning_proof.md``: the table and the figure, for the folder's README.

Only these four files are written (atomically); nothing else in ``--out`` is touched.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd

from evaluation.analysis import load_results
from evaluation.schema import PAIR_COLUMNS
from reports.figures import save
from reports.stats import _t_interval
from weatherfit.plumbing import atomic
from training.runs.run_folder import INITIAL_SUFFIX, RunFolder

#: Baselines every trained run is compared with, besides its own initial policy.
BASELINES: tuple[str, ...] = ("rbc", "random")
#: Action modes of the proof, in the order shown (evaluation.schema ``actions``).
PROOF_ACTION_MODES: tuple[str, ...] = ("deterministic", "stochastic")
PROOF_CSV = "learning_proof.csv"
CURVE_CSV = "learning_curve.csv"
CURVE_PNG = "learning_curve.png"
PROOF_MD = "learning_proof.md"


class LearningInputError(ValueError):
    """The results or run folders cannot support the comparison (one line, names what is missing)."""


def _run_name(run: Path) -> str:
    folder = RunFolder(run)
    if not folder.has_record():
        raise LearningInputError(f"{run}: no run.json (pass the run folders given to `training train --out`)")
    name = folder.record().name
    if not name:
        raise LearningInputError(f"{folder.run_json}: no 'name' (not a run.json written by `training train`)")
    return str(name)


def _episode_means(df: pd.DataFrame, agent: str, metric: str) -> pd.Series:
    rows = df[(df["agent"] == agent) & (df["status"] == "ok")]
    if rows.empty:
        raise LearningInputError(
            f"no successful episodes of agent {agent!r} in the results: evaluate it with "
            f"`python -m evaluation run --agents ... {agent} ...`")
    return rows.set_index(list(PAIR_COLUMNS))[metric]


def _actions(df: pd.DataFrame) -> pd.Series:
    """The episodes' action mode (results from before the column: deterministic)."""
    if "actions" not in df.columns:
        return pd.Series("deterministic", index=df.index)
    return df["actions"].fillna("deterministic").astype(str)


def in_action_mode(df: pd.DataFrame, actions: str) -> pd.DataFrame:
    """The episodes of one action mode: the policies' in ``actions``, the baselines' in any.

    The RBC and random controllers act the same in both modes, so their episodes (the mode's
    own where evaluated, else the other's) are relabelled ``actions`` to pair with the
    policies'.

    Parameters
    ----------
    df : DataFrame
        Evaluation results.
    actions : {"deterministic", "stochastic"}
        The mode.

    Returns
    -------
    DataFrame
        The selected episodes, ``actions`` set to the mode.
    """
    if actions not in PROOF_ACTION_MODES:
        raise ValueError(f"actions must be one of {PROOF_ACTION_MODES}, got {actions!r}")
    mode = _actions(df)
    baseline = df["agent"].isin(BASELINES)
    own = df[~baseline & (mode == actions)]
    base = df[baseline].assign(_other=(mode[baseline] != actions).astype(int))
    key = ["agent", *(c for c in PAIR_COLUMNS if c in df.columns and c != "actions")]
    base = base.sort_values("_other", kind="stable").drop_duplicates(key).drop(columns="_other")
    return pd.concat([own, base]).assign(actions=actions)


def proof_modes(df: pd.DataFrame, runs: list[str]) -> list[str]:
    """The action modes in which every run's untrained policy has an episode (proof order)."""
    mode = _actions(df)
    initial = {f"{r}{INITIAL_SUFFIX}" for r in runs}
    return [m for m in PROOF_ACTION_MODES
            if initial <= set(df.loc[(mode == m) & (df["status"] == "ok"), "agent"])]


def proof_table(df: pd.DataFrame, runs: list[str], metric: str = "reward_mean",
                actions: str | None = None) -> pd.DataFrame:
    """Paired differences of each trained run against its initial policy and the baselines.

    Parameters
    ----------
    df : DataFrame
        Evaluation results (:func:`evaluation.analysis.load_results`).
    runs : list of str
        Agent names of the trained runs (``run.json`` ``name``); their initial policies are
        the agents ``<name>-initial``.
    metric : str
        Column compared (higher is better), reward per hour by default.
    actions : {"deterministic", "stochastic"}, optional
        Compare in this action mode only (:func:`in_action_mode`); the rows then carry an
        ``actions`` column. None: the episodes as given (pairs never mix modes).

    Returns
    -------
    DataFrame
        Tidy rows: [actions,] comparison, run (or ``mean``), train_seed, n_episodes, value (the
        run's mean), other (the compared agent's mean over the same episodes), difference, and
        for the ``mean`` rows sem, ci_low, ci_high, excludes_zero, n_seeds.
    """
    if actions is not None:
        out = proof_table(in_action_mode(df, actions), runs, metric)
        out.insert(0, "actions", actions)
        return out
    rows = []
    seeds = df.drop_duplicates("agent").set_index("agent")["train_seed"]
    for comparison in ("initial", *BASELINES):
        per_run = []
        for run in runs:
            mine = _episode_means(df, run, metric)
            other_name = f"{run}{INITIAL_SUFFIX}" if comparison == "initial" else comparison
            other = _episode_means(df, other_name, metric)
            common = mine.index.intersection(other.index)
            if len(common) == 0:
                raise LearningInputError(
                    f"{run} and {other_name} share no episode (same scenario, fidelity, eval seed, "
                    "episode settings): evaluate both with the same flags")
            value, base = float(mine.loc[common].mean()), float(other.loc[common].mean())
            per_run.append({"comparison": f"vs {comparison}", "run": run, "train_seed": seeds.get(run),
                            "n_episodes": len(common), "value": value, "other": base,
                            "difference": value - base})
        table = pd.DataFrame(per_run)
        n, mean = len(table), float(table["difference"].mean())
        sem = float(table["difference"].std(ddof=1) / np.sqrt(n)) if n > 1 else float("nan")
        lo, hi = _t_interval(mean, sem, n)
        rows += per_run + [{"comparison": f"vs {comparison}", "run": "mean", "train_seed": None,
                            "n_episodes": None, "value": float(table["value"].mean()),
                            "other": float(table["other"].mean()), "difference": mean,
                            "sem": sem, "ci_low": lo, "ci_high": hi, "n_seeds": n,
                            "excludes_zero": bool(np.isfinite(lo) and (lo > 0 or hi < 0))}]
    return pd.DataFrame(rows)


def curve_table(run_dirs: list[Path]) -> pd.DataFrame:
    """The runs' training curves (tidy: run, timesteps, episode, scenario, reward_mean)."""
    frames = []
    for run in run_dirs:
        frame = RunFolder(run).eval_curve()
        if frame is None:
            raise LearningInputError(f"{RunFolder(run).eval_curve_csv}: missing (train with --eval-every > 0)")
        frame.insert(0, "run", _run_name(run))
        frames.append(frame)
    return pd.concat(frames, ignore_index=True)


def curve_figure(curves: pd.DataFrame, baselines: dict[str, float], metric_label: str):
    """Training curves (mean over the curve's scenarios per evaluation) with baseline lines."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.2), dpi=110)
    per_eval = curves.groupby(["run", "timesteps"], sort=True)["reward_mean"].mean().reset_index()
    for run, g in per_eval.groupby("run", sort=True):
        ax.plot(g["timesteps"], g["reward_mean"], marker="o", ms=3, lw=1.2, label=run)
    styles = {"rbc": ("tab:red", "--"), "random": ("tab:gray", ":")}
    for name, value in baselines.items():
        colour, ls = styles.get(name, ("black", "-."))
        ax.axhline(value, color=colour, ls=ls, lw=1.2, label=f"{name} (evaluated)")
    ax.set_xlabel("environment steps")
    ax.set_ylabel(metric_label)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="center right")
    fig.tight_layout()
    return fig


def proof_tables(df: pd.DataFrame, runs: list[str], metric: str = "reward_mean") -> pd.DataFrame:
    """:func:`proof_table` in every action mode the untrained policies were evaluated in.

    Parameters
    ----------
    df : DataFrame
        Evaluation results.
    runs : list of str
        Agent names of the trained runs.
    metric : str
        Column compared (higher is better).

    Returns
    -------
    DataFrame
        The modes' tables one after the other (``actions`` first: deterministic, stochastic).
    """
    modes = proof_modes(df, runs)
    if not modes:
        raise LearningInputError(
            f"the untrained policies ({', '.join(f'{r}{INITIAL_SUFFIX}' for r in runs)}) have no "
            "successful episodes in one action mode for all runs: evaluate RUN/initial with "
            "`python -m evaluation run --agents RUN/initial ...` (and `--actions stochastic`)")
    return pd.concat([proof_table(df, runs, metric, actions=m) for m in modes], ignore_index=True)


def _markdown(table: pd.DataFrame, curves: pd.DataFrame) -> str:
    means = table[table["run"] == "mean"]
    lines = ["Actions: deterministic = the policy mean (an untrained policy is a fixed thermostat); "
             "stochastic = sampled, as the original's untrained agent acted.", "",
             "| actions | comparison | trained (mean) | other (mean) | difference ± SEM | 95 % interval | excludes 0 |",
             "| --- | --- | ---: | ---: | ---: | --- | --- |"]
    for _, r in means.iterrows():
        lines.append(f"| {r['actions']} | {r['comparison']} | {r['value']:.4f} | {r['other']:.4f} | "
                     f"{r['difference']:+.4f} ± {r['sem']:.4f} | [{r['ci_low']:+.4f}, {r['ci_high']:+.4f}] | "
                     f"{'yes' if r['excludes_zero'] else 'no'} |")
    per = table[table["run"] != "mean"]
    lines += ["", "Per training seed (reward per hour; difference = trained − other):", "",
              "| actions | comparison | run | episodes | trained | other | difference |",
              "| --- | --- | --- | ---: | ---: | ---: | ---: |"]
    for _, r in per.iterrows():
        lines.append(f"| {r['actions']} | {r['comparison']} | {r['run']} | {int(r['n_episodes'])} | "
                     f"{r['value']:.4f} | {r['other']:.4f} | {r['difference']:+.4f} |")
    last = curves.sort_values("timesteps").groupby("run").tail(1)
    first = curves.sort_values("timesteps").groupby("run").head(1)
    lines += ["", "Training curve (`eval_curve.csv`, reward per hour, eval seed of the run):", "",
              "| run | first point | last point | timesteps |", "| --- | ---: | ---: | ---: |"]
    for (_, f), (_, la) in zip(first.iterrows(), last.iterrows(), strict=True):
        lines.append(f"| {f['run']} | {f['reward_mean']:.4f} | {la['reward_mean']:.4f} | {int(la['timesteps'])} |")
    lines += ["", f"![training curves]({CURVE_PNG})", ""]
    return "\n".join(lines)


def write_learning_proof(results: str | os.PathLike, run_dirs: list[str | os.PathLike],
                         out: str | os.PathLike, metric: str = "reward_mean") -> pd.DataFrame:
    """Compute the learning proof and write its four files into ``out``.

    Parameters
    ----------
    results : path
        Evaluation results folder or parquet file holding the runs, ``RUN/initial`` agents,
        ``rbc`` and ``random`` on the same episodes.
    run_dirs : list of path
        The trained run folders.
    out : path
        Folder for ``learning_proof.csv``, ``learning_curve.csv/png`` and ``learning_proof.md``
        (created if missing; other files in it are left alone).
    metric : str
        Results column compared (higher is better).

    Returns
    -------
    DataFrame
        The proof table (:func:`proof_table`).
    """
    dirs = [Path(r) for r in run_dirs]
    names = [_run_name(d) for d in dirs]
    df = load_results(results)
    table = proof_tables(df, names, metric)
    curves = curve_table(dirs)
    baselines = {b: float(_episode_means(df, b, metric).mean()) for b in BASELINES}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic.write_bytes(out / PROOF_CSV, table.to_csv(index=False).encode())
    atomic.write_bytes(out / CURVE_CSV, curves.to_csv(index=False).encode())
    save(curve_figure(curves, baselines, "reward per hour (φ0, full year)"), out / CURVE_PNG)
    atomic.write_bytes(out / PROOF_MD, _markdown(table, curves).encode())
    return table
