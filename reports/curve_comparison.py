"""Two groups of runs' learning, point by point: does one lie within the other's spread.

``python -m reports curves --reference runs/learning/vanilla-s{0,1,2} --candidate
runs/learning-lean/vanilla-s{0,1,2} --labels sb3 lean --out runs/learning-lean/curve_vs_sb3.csv``
compares two sets of runs trained on the same schedule by different code (the sb3 and the lean
arithmetic of :mod:`training.learning`): equivalence *in learning* means the candidate's curve
lies within the reference runs' spread and no difference of means is distinguishable from 0.

Two tables, both computed from what every run folder already holds:

- :func:`curve_comparison` — the evaluation curve (``eval_curve.csv``: reward per hour on the
  curve's scenario against environment steps) at every step count that both groups evaluated:
  each group's min / mean / max and number of runs, whether the candidate's mean and how many
  of its runs lie inside the reference's [min, max], and the difference of means (candidate −
  reference) with a 95 % two-sample t interval (pooled variance, ``n_a + n_b - 2`` degrees of
  freedom; NaN with fewer than two runs on a side);
- :func:`progress_comparison` — the training statistics SB3's logger records after each update
  (``progress.csv``: the rollout's mean episode reward, the approximate KL, the clip fraction,
  the policy's standard deviation), tidy long: one row per statistic, step count and group.

The unit of replication is the training seed; a run's curve point is one value.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats as sps

from reports.stats import CONFIDENCE
from training.runs.run_folder import RunFolder

#: progress.csv columns compared by :func:`progress_comparison`, in the order shown.
PROGRESS_STATISTICS: tuple[str, ...] = ("rollout/ep_rew_mean", "train/approx_kl",
                                        "train/clip_fraction", "train/std")


class CurveInputError(ValueError):
    """A run folder cannot support the comparison (one line, names the file and what to do)."""


def _curve(run: Path, scenario: str) -> pd.Series:
    folder = RunFolder(run)
    frame = folder.eval_curve()
    if frame is None:
        raise CurveInputError(f"{folder.eval_curve_csv}: missing (train the run with --eval-every > 0)")
    frame = frame[frame["scenario"] == scenario]
    if frame.empty:
        raise CurveInputError(f"{folder.eval_curve_csv}: no points on scenario {scenario!r} "
                              "(pass --scenario with one the curve has)")
    # One value per step count: a resumed run may have evaluated a point twice (the same model).
    return frame.groupby("timesteps")["reward_mean"].last()


def _group(runs: list[Path], scenario: str, max_timesteps: int | None) -> pd.DataFrame:
    if not runs:
        raise CurveInputError("no run folders given for a group (pass at least one)")
    table = pd.DataFrame({str(r): _curve(r, scenario) for r in runs})
    if max_timesteps is not None:
        table = table[table.index <= max_timesteps]
    return table


def _pooled_t(a: np.ndarray, b: np.ndarray) -> tuple[float, float, float]:
    """Difference of means ``mean(b) - mean(a)`` with a pooled-variance 95 % t interval."""
    diff = float(b.mean() - a.mean())
    dof = len(a) + len(b) - 2
    if len(a) < 2 or len(b) < 2:
        return diff, float("nan"), float("nan")
    pooled = ((len(a) - 1) * a.var(ddof=1) + (len(b) - 1) * b.var(ddof=1)) / dof
    half = float(sps.t.ppf(0.5 + CONFIDENCE / 2, dof)) * float(np.sqrt(pooled * (1 / len(a) + 1 / len(b))))
    return diff, diff - half, diff + half


def curve_comparison(reference: list[str | os.PathLike], candidate: list[str | os.PathLike],
                     labels: tuple[str, str] = ("reference", "candidate"), scenario: str = "phi0",
                     max_timesteps: int | None = None) -> pd.DataFrame:
    """The candidate runs' evaluation curve against the reference runs', point by point.

    Parameters
    ----------
    reference, candidate : list of path
        Run folders (``training train --out``) of each group, trained on the same schedule.
    labels : (str, str)
        Names of the two groups, used as column prefixes (e.g. ``("sb3", "lean")``).
    scenario : str
        Curve scenario compared (``eval_curve.csv`` column ``scenario``).
    max_timesteps : int, optional
        Last environment step count compared (e.g. the shorter group's budget).

    Returns
    -------
    DataFrame
        One row per step count evaluated by at least one run of each group, ascending:
        ``timesteps``; ``{ref}_min``, ``{ref}_mean``, ``{ref}_max``, ``n_{ref}``; the same for the
        candidate; ``{cand}_mean_in_{ref}_range`` (bool), ``{cand}_seeds_in_{ref}_range``
        (count); ``diff`` = candidate mean − reference mean (reward per hour) and its 95 %
        interval ``diff_lo``, ``diff_hi`` (NaN with fewer than two runs on a side).
    """
    ref, cand = labels
    if ref == cand:
        raise CurveInputError(f"labels: both groups are called {ref!r} (pass two different names)")
    a = _group([Path(r) for r in reference], scenario, max_timesteps)
    b = _group([Path(r) for r in candidate], scenario, max_timesteps)
    rows = []
    for t in sorted(set(a.index) & set(b.index)):
        av, bv = a.loc[t].dropna().to_numpy(float), b.loc[t].dropna().to_numpy(float)
        lo, hi = av.min(), av.max()
        diff, dlo, dhi = _pooled_t(av, bv)
        rows.append({"timesteps": int(t),
                     f"{ref}_min": lo, f"{ref}_mean": av.mean(), f"{ref}_max": hi, f"n_{ref}": len(av),
                     f"{cand}_min": bv.min(), f"{cand}_mean": bv.mean(), f"{cand}_max": bv.max(),
                     f"n_{cand}": len(bv),
                     f"{cand}_mean_in_{ref}_range": bool(lo <= bv.mean() <= hi),
                     f"{cand}_seeds_in_{ref}_range": int(((bv >= lo) & (bv <= hi)).sum()),
                     "diff": diff, "diff_lo": dlo, "diff_hi": dhi})
    if not rows:
        raise CurveInputError(f"the two groups' curves on {scenario!r} share no step count "
                              "(evaluate both at the same --eval-every, or lower --max-timesteps)")
    return pd.DataFrame(rows)


def progress_comparison(groups: dict[str, list[str | os.PathLike]],
                        statistics: tuple[str, ...] = PROGRESS_STATISTICS,
                        max_timesteps: int | None = None) -> pd.DataFrame:
    """The groups' per-update training statistics (``progress.csv``), tidy long.

    Parameters
    ----------
    groups : dict of str to list of path
        Group label to its run folders.
    statistics : tuple of str
        ``progress.csv`` columns compared (a statistic a run never logged is left out for it).
    max_timesteps : int, optional
        Last ``time/total_timesteps`` kept.

    Returns
    -------
    DataFrame
        Columns ``statistic``, ``timesteps``, ``group``, ``n_runs``, ``min``, ``mean``, ``max``:
        one row per statistic, step count and group, over the group's runs that logged it.
    """
    frames = []
    for label, runs in groups.items():
        for run in runs:
            folder = RunFolder(Path(run))
            progress = folder.progress()
            if progress is None or "time/total_timesteps" not in progress:
                raise CurveInputError(f"{folder.progress_csv}: missing or without time/total_timesteps "
                                      "(pass run folders written by `training train`)")
            if max_timesteps is not None:
                progress = progress[progress["time/total_timesteps"] <= max_timesteps]
            cols = [c for c in statistics if c in progress]
            long = progress.melt(id_vars="time/total_timesteps", value_vars=cols,
                                 var_name="statistic", value_name="value").dropna(subset=["value"])
            long["group"], long["run"] = label, str(run)
            frames.append(long.rename(columns={"time/total_timesteps": "timesteps"}))
    if not frames:
        raise CurveInputError("no groups given (pass at least one group of run folders)")
    tidy = pd.concat(frames, ignore_index=True)
    out = (tidy.groupby(["statistic", "timesteps", "group"], sort=False)["value"]
           .agg(n_runs="count", min="min", mean="mean", max="max").reset_index())
    order = {s: i for i, s in enumerate(statistics)}
    out["_s"] = out["statistic"].map(order)
    out = out.sort_values(["_s", "timesteps"], kind="stable").drop(columns="_s")
    out["timesteps"] = out["timesteps"].astype(int)
    return out.reset_index(drop=True)


def comparison_markdown(table: pd.DataFrame, labels: tuple[str, str]) -> str:
    """:func:`curve_comparison`'s table as a Markdown table (reward per hour, 4 decimals)."""
    ref, cand = labels
    lines = [f"| timesteps | {ref} min | {ref} mean | {ref} max | {cand} min | {cand} mean | {cand} max "
             f"| {cand} mean in {ref} range | {cand} seeds in {ref} range | {cand} − {ref} (95 % t interval) |",
             "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- | ---: | --- |"]
    for _, r in table.iterrows():
        interval = ("" if not np.isfinite(r["diff_lo"])
                    else f" [{r['diff_lo']:+.4f}, {r['diff_hi']:+.4f}]")
        lines.append(f"| {int(r['timesteps'])} | {r[f'{ref}_min']:.4f} | {r[f'{ref}_mean']:.4f} | "
                     f"{r[f'{ref}_max']:.4f} | {r[f'{cand}_min']:.4f} | {r[f'{cand}_mean']:.4f} | "
                     f"{r[f'{cand}_max']:.4f} | {'yes' if r[f'{cand}_mean_in_{ref}_range'] else 'no'} | "
                     f"{int(r[f'{cand}_seeds_in_{ref}_range'])}/{int(r[f'n_{cand}'])} | "
                     f"{r['diff']:+.4f}{interval} |")
    return "\n".join(lines) + "\n"
