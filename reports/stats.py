"""Paired statistics over evaluation episodes: relative improvement, Sim2Real drop, summaries.

Agents are selected by algorithm (grouping every training seed) or by agent name. Uncertainty is
taken over *units*: the training seed for trained agents (the paper's "mean ± SEM over trials"),
or the evaluation seed for untrained baselines (RBC, random). Comparisons are paired by scenario
and evaluation seed (common random numbers) and by training seed where both sides have one.

TODO(lead): unify with ``evaluation.analysis`` (``relative_improvement``, ``sim2real_drop``) once
that module lands on the evaluation branch; the definitions here follow issue 6.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats as sps

#: Columns that identify one evaluation condition (everything but the agent).
PAIR_KEYS: tuple[str, ...] = (
    "scenario_set", "scenario", "fidelity", "weather", "eval_seed", "episode_days", "start_day")
CONFIDENCE: float = 0.95
N_BOOTSTRAP: int = 2000


@dataclass(frozen=True)
class Estimate:
    """A measured quantity with its uncertainty.

    ``value`` is the point estimate, ``sem`` the standard error over ``n_units`` units (NaN with
    fewer than 2), ``ci_low``/``ci_high`` the 95 % interval, ``method`` how it was obtained.
    """

    value: float
    sem: float
    ci_low: float
    ci_high: float
    n_units: int
    unit_kind: str
    n_pairs: int
    method: str

    @property
    def has_interval(self) -> bool:
        """True when the interval is finite (at least two units)."""
        return bool(np.isfinite(self.ci_low) and np.isfinite(self.ci_high))

    def excludes_zero(self) -> bool:
        """True when the interval lies entirely on one side of zero."""
        return self.has_interval and (self.ci_low > 0 or self.ci_high < 0)


def rows_for(df: pd.DataFrame, who: str) -> pd.DataFrame:
    """Rows of one algorithm (all its training seeds) or, failing that, one agent name.

    Parameters
    ----------
    df : DataFrame
        Episodes.
    who : str
        An ``algo`` value (e.g. ``"activeplr"``) or an ``agent`` value (e.g. ``"activeplr_s0"``).

    Returns
    -------
    DataFrame
        Possibly empty.
    """
    by_algo = df[df["algo"] == who]
    return by_algo if len(by_algo) else df[df["agent"] == who]


def _keyed(rows: pd.DataFrame) -> pd.DataFrame:
    """Copy with NaN pairing keys filled so that merges match them."""
    out = rows.copy()
    for k in ("episode_days", "start_day"):
        out[k] = out[k].fillna(-1.0)
    return out


def unit_of(rows: pd.DataFrame) -> tuple[pd.Series, str]:
    """The uncertainty unit of each row: training seed if the agent has one, else eval seed."""
    if rows["train_seed"].notna().all():
        return rows["train_seed"].astype("int64"), "training seed"
    return rows["eval_seed"].astype("int64"), "evaluation seed"


def paired(a_rows: pd.DataFrame, b_rows: pd.DataFrame, metric: str) -> pd.DataFrame:
    """Pair two agents' episodes by condition (and training seed where both have one).

    Parameters
    ----------
    a_rows, b_rows : DataFrame
        Finished episodes of the two sides.
    metric : str
        Column compared.

    Returns
    -------
    DataFrame
        One row per pair: the pairing keys, ``train_seed_a``, ``train_seed_b``, ``value_a``,
        ``value_b``, ``unit`` (training seed of A, else of B, else eval seed) and ``unit_kind``.
        If the two sides' training seeds do not overlap, every seed of A is paired with every
        seed of B.
    """
    keys = list(PAIR_KEYS)
    cols = keys + ["train_seed", metric]
    a = _keyed(a_rows)[cols + ["station", "latitude", "longitude"]].rename(
        columns={"train_seed": "train_seed_a", metric: "value_a"})
    b = _keyed(b_rows)[cols].rename(columns={"train_seed": "train_seed_b", metric: "value_b"})
    seeds_a = set(a["train_seed_a"].dropna())
    seeds_b = set(b["train_seed_b"].dropna())
    both_trained = a["train_seed_a"].notna().all() and b["train_seed_b"].notna().all()
    if both_trained and seeds_a & seeds_b:
        a, b = a.assign(_seed=a["train_seed_a"]), b.assign(_seed=b["train_seed_b"])
        out = a.merge(b, on=keys + ["_seed"]).drop(columns="_seed")
    else:
        out = a.merge(b, on=keys)
    if out.empty:
        return out.assign(unit=pd.Series(dtype="int64"), unit_kind=pd.Series(dtype="str"))
    if out["train_seed_a"].notna().all():
        out["unit"], kind = out["train_seed_a"].astype("int64"), "training seed"
    elif out["train_seed_b"].notna().all():
        out["unit"], kind = out["train_seed_b"].astype("int64"), "training seed"
    else:
        out["unit"], kind = out["eval_seed"].astype("int64"), "evaluation seed"
    out["unit_kind"] = kind
    return out.reset_index(drop=True)


def relative_improvement(a_rows: pd.DataFrame, b_rows: pd.DataFrame,
                         metric: str = "reward_mean") -> pd.DataFrame:
    """Paired relative improvement of A over B, ``100 (R_A - R_B) / |R_B|`` in %.

    Parameters
    ----------
    a_rows, b_rows : DataFrame
        Finished episodes of A and B (select with :func:`rows_for`).
    metric : str
        Column compared (higher is better).

    Returns
    -------
    DataFrame
        :func:`paired` with ``improvement_pct``; pairs with ``R_B == 0`` are dropped.
    """
    p = paired(a_rows, b_rows, metric)
    denom = p["value_b"].abs()
    p = p[denom > 0].copy()
    p["improvement_pct"] = 100.0 * (p["value_a"] - p["value_b"]) / p["value_b"].abs()
    return p.reset_index(drop=True)


def sim2real_drop(rows: pd.DataFrame, metric: str = "reward_mean") -> pd.DataFrame:
    """Relative drop from the 1 h to the 15 min simulation, ``100 (R_1h - R_15min) / |R_1h|``.

    Parameters
    ----------
    rows : DataFrame
        Finished episodes of one algorithm or agent, both fidelities.
    metric : str
        Column compared.

    Returns
    -------
    DataFrame
        One row per (agent, scenario, eval seed, ...) present at both fidelities: ``value_1h``,
        ``value_15min``, ``drop_pct``, ``unit``, ``unit_kind``. Positive = worse at 15 min.
    """
    keys = ["agent", "train_seed"] + [k for k in PAIR_KEYS if k != "fidelity"]
    r = _keyed(rows)
    h = r[r["fidelity"] == "1h"][keys + [metric]].rename(columns={metric: "value_1h"})
    q = r[r["fidelity"] == "15min"][keys + [metric]].rename(columns={metric: "value_15min"})
    h = h.assign(_ts=h["train_seed"].fillna(-1)).drop(columns="train_seed")
    q = q.assign(_ts=q["train_seed"].fillna(-1)).drop(columns="train_seed")
    keys2 = [k for k in keys if k != "train_seed"] + ["_ts"]
    out = h.merge(q, on=keys2)
    out["train_seed"] = out["_ts"].where(out["_ts"] >= 0).astype("Int64")
    out = out.drop(columns="_ts")
    out = out[out["value_1h"].abs() > 0].copy()
    out["drop_pct"] = 100.0 * (out["value_1h"] - out["value_15min"]) / out["value_1h"].abs()
    if out.empty:
        return out.assign(unit=pd.Series(dtype="int64"), unit_kind=pd.Series(dtype="str"))
    out["unit"], kind = unit_of(out)
    out["unit_kind"] = kind
    return out.reset_index(drop=True)


def _t_interval(mean: float, sem: float, n: int) -> tuple[float, float]:
    if n < 2 or not np.isfinite(sem):
        return float("nan"), float("nan")
    half = float(sps.t.ppf(0.5 + CONFIDENCE / 2, n - 1)) * sem
    return mean - half, mean + half


def unit_means(table: pd.DataFrame, value: str) -> pd.Series:
    """Mean of ``value`` within each unit (over scenarios and evaluation seeds)."""
    return table.groupby("unit")[value].mean()


def mean_estimate(table: pd.DataFrame, value: str) -> Estimate | None:
    """Mean over units of the per-unit mean, ± SEM over units, with a 95 % t interval.

    Parameters
    ----------
    table : DataFrame
        Pairs with ``unit``, ``unit_kind`` and the ``value`` column.
    value : str
        Column to summarise.

    Returns
    -------
    Estimate or None
        None when the table is empty.
    """
    table = table[np.isfinite(table[value])]
    if table.empty:
        return None
    u = unit_means(table, value)
    n = len(u)
    mean = float(u.mean())
    sem = float(u.std(ddof=1) / np.sqrt(n)) if n >= 2 else float("nan")
    lo, hi = _t_interval(mean, sem, n)
    kind = str(table["unit_kind"].iloc[0])
    return Estimate(mean, sem, lo, hi, n, kind, len(table),
                    f"mean ± SEM over {n} {kind}s; 95 % t interval")


def median_estimate(table: pd.DataFrame, value: str, *, n_boot: int = N_BOOTSTRAP,
                    seed: int = 0) -> Estimate | None:
    """Median over scenarios of the per-scenario mean, with a two-way bootstrap 95 % interval.

    Each scenario's value is the mean over units and evaluation seeds; the bootstrap resamples
    units and scenarios independently (percentile interval).

    Parameters
    ----------
    table : DataFrame
        Pairs with ``unit``, ``unit_kind``, ``scenario`` and ``value``.
    value : str
        Column to summarise.
    n_boot : int
        Bootstrap resamples.
    seed : int
        Seed of the bootstrap generator (the report is reproducible).

    Returns
    -------
    Estimate or None
    """
    table = table[np.isfinite(table[value])]
    if table.empty:
        return None
    m = table.pivot_table(index="unit", columns="scenario", values=value, aggfunc="mean")
    mat = m.to_numpy(dtype=float)
    point = float(np.median(np.nanmean(mat, axis=0)))
    n_u, n_s = mat.shape
    rng = np.random.default_rng(seed)
    iu = rng.integers(0, n_u, size=(n_boot, n_u))
    js = rng.integers(0, n_s, size=(n_boot, n_s))
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN resampled columns
        sub = mat[iu[:, :, None], js[:, None, :]]  # (n_boot, n_units, n_scenarios)
        boots = np.nanmedian(np.nanmean(sub, axis=1), axis=1)
    if n_s * max(n_u, 1) < 2:
        lo = hi = sem = float("nan")
    else:
        lo, hi = np.nanpercentile(boots, [50 * (1 - CONFIDENCE), 50 * (1 + CONFIDENCE)])
        sem = float(np.nanstd(boots, ddof=1))
    kind = str(table["unit_kind"].iloc[0])
    return Estimate(point, sem, float(lo), float(hi), n_u, kind, len(table),
                    f"median over {n_s} configurations; 95 % bootstrap interval "
                    f"({n_boot} resamples of {n_u} {kind}s × {n_s} configurations)")


def scenario_means(table: pd.DataFrame, value: str) -> pd.DataFrame:
    """Per-scenario mean of ``value`` over units and evaluation seeds (station columns kept)."""
    keep = [c for c in ("station", "latitude", "longitude") if c in table.columns]
    agg = {value: "mean", **{c: "first" for c in keep}}
    return (table.groupby(["scenario"], sort=True).agg(agg).reset_index())


def reduction_estimate(a_rows: pd.DataFrame, b_rows: pd.DataFrame,
                       metric: str = "comfort_violation_days") -> Estimate | None:
    """Relative reduction of a total, ``100 (sum_B - sum_A) / sum_B`` per unit, mean ± SEM.

    Used for "fewer comfort-violation days than vanilla over the six environments": sums over
    the paired scenarios and evaluation seeds of each unit, so that environments with zero
    violation days do not divide by zero.

    Parameters
    ----------
    a_rows, b_rows : DataFrame
        Finished episodes of A and B.
    metric : str
        The column summed (lower is better).

    Returns
    -------
    Estimate or None
    """
    p = paired(a_rows, b_rows, metric)
    if p.empty:
        return None
    sums = p.groupby("unit")[["value_a", "value_b"]].sum()
    sums = sums[sums["value_b"] > 0]
    if sums.empty:
        return None
    per_unit = pd.DataFrame({
        "unit": sums.index.to_numpy(),
        "reduction_pct": (100.0 * (sums["value_b"] - sums["value_a"]) / sums["value_b"]).to_numpy(),
        "unit_kind": p["unit_kind"].iloc[0]})
    est = mean_estimate(per_unit, "reduction_pct")
    return None if est is None else Estimate(
        est.value, est.sem, est.ci_low, est.ci_high, est.n_units, est.unit_kind, len(p),
        est.method + " (ratio of totals per unit)")


def difference_estimate(a_units: pd.Series, b_units: pd.Series,
                        unit_kind: str = "unit") -> Estimate | None:
    """Unpaired difference of means ``mean(a) - mean(b)`` with a Welch 95 % interval.

    Parameters
    ----------
    a_units, b_units : Series
        Per-unit values of the two sides.
    unit_kind : str
        What a unit is (for the description).

    Returns
    -------
    Estimate or None
        None when either side is empty.
    """
    a, b = a_units.dropna().to_numpy(float), b_units.dropna().to_numpy(float)
    if len(a) == 0 or len(b) == 0:
        return None
    diff = float(a.mean() - b.mean())
    if len(a) < 2 or len(b) < 2:
        return Estimate(diff, float("nan"), float("nan"), float("nan"), min(len(a), len(b)),
                        unit_kind, len(a) + len(b), "difference of means (too few units for an "
                        "interval)")
    va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    se = float(np.sqrt(va + vb))
    if se == 0:
        lo = hi = diff
    else:
        dof = (va + vb) ** 2 / (va ** 2 / (len(a) - 1) + vb ** 2 / (len(b) - 1))
        half = float(sps.t.ppf(0.5 + CONFIDENCE / 2, dof)) * se
        lo, hi = diff - half, diff + half
    return Estimate(diff, se, lo, hi, min(len(a), len(b)), unit_kind, len(a) + len(b),
                    f"difference of means; Welch 95 % interval ({len(a)} and {len(b)} units)")


def group_summary(rows: pd.DataFrame, metric: str, by: list[str]) -> pd.DataFrame:
    """Mean ± SEM over units of ``metric`` for each group (e.g. algo × scenario × fidelity).

    Parameters
    ----------
    rows : DataFrame
        Finished episodes.
    metric : str
        Column summarised.
    by : list of str
        Grouping columns (``algo`` first).

    Returns
    -------
    DataFrame
        ``by`` + ``mean``, ``sem`` (NaN with one unit), ``n_units``, ``unit_kind``.
    """
    out = []
    for key, g in rows.groupby(by, sort=False):
        unit, kind = unit_of(g)
        u = g.assign(unit=unit.to_numpy()).groupby("unit")[metric].mean()
        n = len(u)
        key = key if isinstance(key, tuple) else (key,)
        out.append({**dict(zip(by, key)), "mean": float(u.mean()),
                    "sem": float(u.std(ddof=1) / np.sqrt(n)) if n >= 2 else float("nan"),
                    "n_units": n, "unit_kind": kind})
    return pd.DataFrame(out, columns=[*by, "mean", "sem", "n_units", "unit_kind"])


def unit_values(rows: pd.DataFrame, metric: str) -> pd.Series:
    """Per-unit mean of ``metric`` (over every scenario and evaluation seed in ``rows``)."""
    if rows.empty:
        return pd.Series(dtype=float)
    unit, _ = unit_of(rows)
    return rows.assign(unit=unit.to_numpy()).groupby("unit")[metric].mean()


def clearly_different(m1: float, s1: float, n1: int, m2: float, s2: float, n2: int) -> bool:
    """Welch test from summaries: True when the 95 % interval of ``m1 - m2`` excludes 0.

    Parameters
    ----------
    m1, s1, n1, m2, s2, n2 : float, float, int
        Means, standard errors and unit counts of the two groups.

    Returns
    -------
    bool
        False whenever either side has fewer than 2 units or an undefined SEM (no claim
        without uncertainty).
    """
    if n1 < 2 or n2 < 2 or not (np.isfinite(s1) and np.isfinite(s2)):
        return False
    va, vb = s1 ** 2, s2 ** 2
    se = np.sqrt(va + vb)
    if se == 0:
        return m1 != m2
    dof = (va + vb) ** 2 / (va ** 2 / (n1 - 1) + vb ** 2 / (n2 - 1)) if va + vb > 0 else 1
    return bool(abs(m1 - m2) > float(sps.t.ppf(0.5 + CONFIDENCE / 2, dof)) * se)
