"""Uncertainty for the report: intervals around ``evaluation.analysis``'s paired comparisons.

Pairing and the per-episode definitions come from :mod:`evaluation.analysis` (the one
implementation in the project): ``relative_improvement`` pairs an agent's episodes with the
baseline's on scenario, fidelity, evaluation seed and episode settings (common random numbers),
the baseline averaged over its training seeds; ``sim2real_drop`` pairs the 1 h and 15 min
episodes of the same agent; ``summarize`` gives mean ± SEM over training seeds.

This module adds what a claim needs on top: 95 % intervals (t intervals over training seeds,
bootstrap intervals for medians over configurations), ratio-of-totals reductions and Welch
comparisons. The *unit* of replication is the training seed; an untrained agent (RBC, random)
is one unit, so a statistic that rests on it alone has no interval.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats as sps

from evaluation.analysis import relative_improvement, sim2real_drop, summarize
from weatherfit.fidelities import SIM2REAL_FIDELITY, TRAINING_FIDELITY

CONFIDENCE: float = 0.95
N_BOOTSTRAP: int = 2000
IMPROVEMENT = "relative_improvement_pct"


@dataclass(frozen=True)
class Estimate:
    """A measured quantity with its uncertainty.

    ``value`` is the point estimate, ``sem`` its standard error over ``n_units`` units (NaN with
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


def has(df: pd.DataFrame, who: str) -> bool:
    """Whether ``who`` (an algorithm or an agent name) has rows in ``df``."""
    return bool(((df["algo"] == who) | (df["agent"] == who)).any())


def _with_units(p: pd.DataFrame) -> pd.DataFrame:
    """Add ``unit`` (the agent's training seed; -1 for an untrained agent) and ``unit_kind``."""
    p = p.copy()
    trained = p["train_seed"].notna()
    p["unit"] = p["train_seed"].astype("Float64").fillna(-1).astype("int64")
    p["unit_kind"] = np.where(trained, "training seed", "untrained agent")
    return p


def improvement_pairs(df: pd.DataFrame, agent: str, baseline: str,
                      metric: str = "reward_mean") -> pd.DataFrame:
    """``evaluation.analysis.relative_improvement`` with units; empty when nothing pairs.

    Parameters
    ----------
    df : DataFrame
        Episodes of the scope compared (e.g. phi0 at 1 h).
    agent, baseline : str
        Algorithms or agent names.
    metric : str
        Column compared.

    Returns
    -------
    DataFrame
        One row per (agent training seed, pair): ``value``, ``baseline_value``,
        ``relative_improvement_pct``, ``unit``, ``unit_kind`` and the pair columns.
    """
    if not (has(df, agent) and has(df, baseline)):
        return pd.DataFrame()
    try:
        p = relative_improvement(df, agent, baseline, metric)
    except ValueError:  # no paired episodes
        return pd.DataFrame()
    p = p[np.isfinite(p[IMPROVEMENT].astype(float))]
    return _with_units(p) if len(p) else pd.DataFrame()


def drop_pairs(df: pd.DataFrame, who: str, metric: str = "reward_mean") -> pd.DataFrame:
    """Per-pair Sim2Real drop of one algorithm or agent, with units.

    ``evaluation.analysis.sim2real_drop(per="pair")``; empty when it lacks a fidelity.

    Returns
    -------
    DataFrame
        ``value_1h``, ``value_15min``, ``drop_pct`` (positive = worse at 15 min), ``unit``,
        ``unit_kind`` and the pair columns.
    """
    rows = df[(df["algo"] == who) | (df["agent"] == who)]
    if rows.empty:
        return pd.DataFrame()
    try:
        d = sim2real_drop(rows, metric, per="pair")
    except ValueError:  # one fidelity only, or nothing at both
        return pd.DataFrame()
    d = d[np.isfinite(d["drop_pct"].astype(float))]
    return _with_units(d) if len(d) else pd.DataFrame()


def _t_interval(mean: float, sem: float, n: int) -> tuple[float, float]:
    if n < 2 or not np.isfinite(sem):
        return float("nan"), float("nan")
    half = float(sps.t.ppf(0.5 + CONFIDENCE / 2, n - 1)) * sem
    return mean - half, mean + half


def unit_means(table: pd.DataFrame, value: str) -> pd.Series:
    """Mean of ``value`` within each unit (over scenarios and evaluation seeds)."""
    return table.groupby("unit")[value].mean()


def _kind(table: pd.DataFrame) -> str:
    kinds = set(table["unit_kind"])
    return next(iter(kinds)) if len(kinds) == 1 else "unit"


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
    if table.empty:
        return None
    table = table[np.isfinite(table[value].astype(float))]
    if table.empty:
        return None
    u = unit_means(table, value)
    n = len(u)
    mean = float(u.mean())
    sem = float(u.std(ddof=1) / np.sqrt(n)) if n >= 2 else float("nan")
    lo, hi = _t_interval(mean, sem, n)
    kind = _kind(table)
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
    if table.empty:
        return None
    table = table[np.isfinite(table[value].astype(float))]
    if table.empty:
        return None
    m = table.pivot_table(index="unit", columns="scenario", values=value, aggfunc="mean")
    mat = m.to_numpy(dtype=float)
    point = float(np.median(np.nanmean(mat, axis=0)))
    n_u, n_s = mat.shape
    if n_s * n_u < 2:
        lo = hi = sem = float("nan")
    else:
        rng = np.random.default_rng(seed)
        iu = rng.integers(0, n_u, size=(n_boot, n_u))
        js = rng.integers(0, n_s, size=(n_boot, n_s))
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN resampled columns
            sub = mat[iu[:, :, None], js[:, None, :]]  # (n_boot, n_units, n_scenarios)
            boots = np.nanmedian(np.nanmean(sub, axis=1), axis=1)
        lo, hi = np.nanpercentile(boots, [50 * (1 - CONFIDENCE), 50 * (1 + CONFIDENCE)])
        sem = float(np.nanstd(boots, ddof=1))
    kind = _kind(table)
    return Estimate(point, sem, float(lo), float(hi), n_u, kind, len(table),
                    f"median over {n_s} configurations; 95 % bootstrap interval "
                    f"({n_boot} resamples of {n_u} {kind}s × {n_s} configurations)")


def reduction_estimate(df: pd.DataFrame, agent: str, baseline: str,
                       metric: str = "comfort_violation_days") -> Estimate | None:
    """Relative reduction of a total, ``100 (sum_B - sum_A) / sum_B`` per unit, mean ± SEM.

    Used for "fewer comfort-violation days than vanilla over the six environments": the sums
    run over the paired scenarios and evaluation seeds of each unit, so that environments with
    zero violation days do not divide by zero.

    Parameters
    ----------
    df : DataFrame
        Episodes of the scope.
    agent, baseline : str
        Algorithms or agent names (lower ``metric`` is better).
    metric : str
        The column summed.

    Returns
    -------
    Estimate or None
    """
    # All pairs, also those where the baseline's value is 0 (their relative improvement is not
    # finite, so improvement_pairs drops them, but their days belong in the totals).
    if not (has(df, agent) and has(df, baseline)):
        return None
    try:
        p = relative_improvement(df, agent, baseline, metric)
    except ValueError:  # no paired episodes
        return None
    if p.empty:
        return None
    p = _with_units(p)
    sums = p.groupby("unit")[["value", "baseline_value"]].sum()
    sums = sums[sums["baseline_value"] > 0]
    if sums.empty:
        return None
    per_unit = pd.DataFrame({
        "unit": sums.index.to_numpy(),
        "reduction_pct": (100.0 * (sums["baseline_value"] - sums["value"])
                          / sums["baseline_value"]).to_numpy(float),
        "unit_kind": _kind(p)})
    est = mean_estimate(per_unit, "reduction_pct")
    return Estimate(est.value, est.sem, est.ci_low, est.ci_high, est.n_units, est.unit_kind,
                    len(p), est.method + " (ratio of totals per unit)")


def difference_estimate(a_units: pd.Series, b_units: pd.Series,
                        unit_kind: str = "training seed") -> Estimate | None:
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
                        unit_kind, len(a) + len(b), "difference of means (too few units for "
                        "an interval)")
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
    """Mean ± SEM over training seeds per group (``evaluation.analysis.summarize``).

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
        ``by`` + ``mean``, ``sem`` (NaN with one training seed or an untrained agent),
        ``n_train_seeds``.
    """
    cols = [*by, "mean", "sem", "n_train_seeds"]
    if rows.empty:
        return pd.DataFrame(columns=cols)
    s = summarize(rows, by=by, metric=metric)
    s["n_train_seeds"] = s["n_train_seeds"].astype(int)
    return s[cols].reset_index(drop=True)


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
    dof = (va + vb) ** 2 / (va ** 2 / (n1 - 1) + vb ** 2 / (n2 - 1))
    return bool(abs(m1 - m2) > float(sps.t.ppf(0.5 + CONFIDENCE / 2, dof)) * se)


# -- The paper's way: ratios of means over the environments ---------------------------------
# The original's writeup (writeup/utils.py) averages each agent's reward per environment over
# its runs, then over the environments, and only then divides: a ratio of means. The
# functions below compute that point value and an interval by the delta method over training
# seeds (the unit of replication, as for the paired per-episode ratios above).


def _who(df: pd.DataFrame, who: str) -> pd.DataFrame:
    return df[(df["algo"] == who) | (df["agent"] == who)]


def unit_scenario_means(rows: pd.DataFrame, metric: str) -> pd.DataFrame:
    """Mean of ``metric`` per unit (training seed) and scenario, over evaluation seeds.

    Returns
    -------
    DataFrame
        Index: unit; columns: scenarios.
    """
    u = _with_units(rows)
    return u.pivot_table(index="unit", columns="scenario", values=metric, aggfunc="mean")


def _t_half(sem: float, dof: float) -> float:
    return float(sps.t.ppf(0.5 + CONFIDENCE / 2, dof)) * sem


def _ratio_estimate(value: float, sem: float, dof: float, n_units: int, kind: str, n_pairs: int,
                    method: str) -> Estimate:
    if not (np.isfinite(sem) and np.isfinite(dof) and dof >= 1):
        return Estimate(value, float("nan"), float("nan"), float("nan"), n_units, kind, n_pairs,
                        method + " (too few units for an interval)")
    half = _t_half(sem, dof)
    return Estimate(value, sem, value - half, value + half, n_units, kind, n_pairs, method)


def ratio_of_means_improvement(rows: pd.DataFrame, agent: str, baseline: str,
                               metric: str = "reward_mean") -> Estimate | None:
    """The paper's relative improvement ``100 (R_A - R_B) / |R_B|`` of means over environments.

    ``R_X`` is the mean over the environments both agents were evaluated on of X's mean there
    (over its training seeds and evaluation seeds). The interval is the delta method's:
    ``SE = 100 / |R_B| * sqrt(SE_A^2 + (R_A / R_B)^2 SE_B^2)`` with ``SE_X`` the standard error
    over X's training seeds of their means over the environments (0 for an untrained
    baseline: one unit, whose variation over evaluation seeds is the weather's, shared with
    the agent), and a t quantile with Welch-Satterthwaite degrees of freedom.

    Parameters
    ----------
    rows : DataFrame
        Episodes of the scope (one action mode, one fidelity convention).
    agent, baseline : str
        Algorithms or agent names.
    metric : str
        Column compared (higher is better: rewards).

    Returns
    -------
    Estimate or None
        None when the two share no environment.
    """
    a_rows, b_rows = _who(rows, agent), _who(rows, baseline)
    if a_rows.empty or b_rows.empty:
        return None
    ma, mb = unit_scenario_means(a_rows, metric), unit_scenario_means(b_rows, metric)
    envs = [s for s in ma.columns if s in mb.columns and ma[s].notna().any() and mb[s].notna().any()]
    if not envs:
        return None
    ua, ub = ma[envs].mean(axis=1).dropna(), mb[envs].mean(axis=1).dropna()
    a, b = float(ua.mean()), float(ub.mean())
    if b == 0:
        return None
    value = 100.0 * (a - b) / abs(b)
    na, nb = len(ua), len(ub)
    va = ua.var(ddof=1) / na if na >= 2 else float("nan")
    vb = ub.var(ddof=1) / nb if nb >= 2 else 0.0
    c1, c2 = va, (a / b) ** 2 * vb
    sem = 100.0 / abs(b) * float(np.sqrt(c1 + c2))
    if c2 > 0 and np.isfinite(c1) and c1 + c2 > 0:
        dof = (c1 + c2) ** 2 / (c1 ** 2 / (na - 1) + c2 ** 2 / (nb - 1))
    else:
        dof = na - 1
    kind = _kind(_with_units(a_rows))
    n_pairs = int(len(a_rows[a_rows["scenario"].isin(envs)]))
    return _ratio_estimate(value, sem, dof, na, kind, n_pairs,
                           f"ratio of means over {len(envs)} environment(s) (the paper's); delta-method "
                           f"95 % interval over {na} and {nb} units")


def ratio_of_means_reduction(rows: pd.DataFrame, agent: str, baseline: str,
                             metric: str = "comfort_violation_days") -> Estimate | None:
    """The paper's relative reduction ``100 (R_B - R_A) / R_B`` of a lower-is-better mean.

    The negative of :func:`ratio_of_means_improvement` on ``metric`` (R_B > 0).
    """
    est = ratio_of_means_improvement(rows, agent, baseline, metric)
    if est is None:
        return None
    b_mean = float(unit_scenario_means(_who(rows, baseline), metric).mean(axis=1).mean())
    if not b_mean > 0:
        return None
    return Estimate(-est.value, est.sem, -est.ci_high, -est.ci_low, est.n_units, est.unit_kind,
                    est.n_pairs, est.method.replace("ratio of means", "reduction, ratio of means"))


def ratio_of_means_drop(rows: pd.DataFrame, who: str,
                        metric: str = "reward_mean") -> Estimate | None:
    """The paper's Sim2Real drop ``100 (R_1h - R_15min) / |R_1h|`` of means over environments.

    Per training seed u, ``x_u`` and ``y_u`` are its means at 1 h and 15 min over the
    environments evaluated at both; ``R`` are their means over seeds. Delta-method interval:
    ``SE = 100 sd(y_u - r x_u) / (sqrt(n) |mean x|)`` with ``r = mean y / mean x``, t with
    n - 1 degrees of freedom.

    Returns
    -------
    Estimate or None
        None without episodes at both fidelities.
    """
    mine = _who(rows, who)
    lo_rows, hi_rows = mine[mine["fidelity"] == TRAINING_FIDELITY], mine[mine["fidelity"] == SIM2REAL_FIDELITY]
    if lo_rows.empty or hi_rows.empty:
        return None
    mx, my = unit_scenario_means(lo_rows, metric), unit_scenario_means(hi_rows, metric)
    envs = [s for s in mx.columns if s in my.columns]
    units = [u for u in mx.index if u in my.index]
    if not envs or not units:
        return None
    x = mx.loc[units, envs].mean(axis=1)
    y = my.loc[units, envs].mean(axis=1)
    ok_units = x.notna() & y.notna()
    x, y = x[ok_units].to_numpy(float), y[ok_units].to_numpy(float)
    if len(x) == 0 or x.mean() == 0:
        return None
    xm, ym = float(x.mean()), float(y.mean())
    value = 100.0 * (xm - ym) / abs(xm)
    n = len(x)
    r = ym / xm
    sem = 100.0 * float(np.std(y - r * x, ddof=1)) / (np.sqrt(n) * abs(xm)) if n >= 2 else float("nan")
    kind = _kind(_with_units(mine))
    n_pairs = int(hi_rows["scenario"].isin(envs).sum())  # 15 min episodes with 1 h partners' envs
    return _ratio_estimate(value, sem, n - 1, n, kind, n_pairs,
                           f"ratio of means over {len(envs)} environment(s) (the paper's); delta-method "
                           f"95 % interval over {n} units")


def drop_gap_estimate(a: Estimate | None, b: Estimate | None) -> Estimate | None:
    """``b.value - a.value`` (percentage points) of two independent drops, Welch interval."""
    if a is None or b is None:
        return None
    diff = b.value - a.value
    if not (np.isfinite(a.sem) and np.isfinite(b.sem)):
        return Estimate(diff, float("nan"), float("nan"), float("nan"), min(a.n_units, b.n_units),
                        a.unit_kind, a.n_pairs + b.n_pairs, "difference of two drops (too few units "
                        "for an interval)")
    va, vb = a.sem ** 2, b.sem ** 2
    se = float(np.sqrt(va + vb))
    if se == 0:
        return Estimate(diff, 0.0, diff, diff, min(a.n_units, b.n_units), a.unit_kind,
                        a.n_pairs + b.n_pairs, "difference of two drops")
    dof = (va + vb) ** 2 / (va ** 2 / max(a.n_units - 1, 1) + vb ** 2 / max(b.n_units - 1, 1))
    half = _t_half(se, dof)
    return Estimate(diff, se, diff - half, diff + half, min(a.n_units, b.n_units), a.unit_kind,
                    a.n_pairs + b.n_pairs, "difference of two ratio-of-means drops; Welch 95 % "
                                           "interval")


def ratio_median_estimate(rows: pd.DataFrame, agent: str, baseline: str,
                          metric: str = "reward_mean", *, n_boot: int = N_BOOTSTRAP,
                          seed: int = 0) -> Estimate | None:
    """Median over configurations of ``100 (m_A - m_B) / |m_B|``, m the means over seeds there.

    The paper's US-120 figure: each configuration's improvement is a ratio of the agents' means
    on it. The bootstrap resamples the agent's units, the baseline's units and the
    configurations independently (percentile interval).

    Returns
    -------
    Estimate or None
    """
    a_rows, b_rows = _who(rows, agent), _who(rows, baseline)
    if a_rows.empty or b_rows.empty:
        return None
    ma, mb = unit_scenario_means(a_rows, metric), unit_scenario_means(b_rows, metric)
    envs = [s for s in ma.columns if s in mb.columns]
    if not envs:
        return None
    A, B = ma[envs].to_numpy(float), mb[envs].to_numpy(float)

    def med(a_mat, b_mat):
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            am, bm = np.nanmean(a_mat, axis=-2), np.nanmean(b_mat, axis=-2)
            return np.nanmedian(100.0 * (am - bm) / np.abs(bm), axis=-1)

    point = float(med(A, B))
    n_a, n_b, n_s = A.shape[0], B.shape[0], len(envs)
    if n_s * n_a < 2:
        lo = hi = sem = float("nan")
    else:
        rng = np.random.default_rng(seed)
        ia = rng.integers(0, n_a, size=(n_boot, n_a))
        ib = rng.integers(0, n_b, size=(n_boot, n_b))
        js = rng.integers(0, n_s, size=(n_boot, n_s))
        boots = med(A[ia[:, :, None], js[:, None, :]], B[ib[:, :, None], js[:, None, :]])
        lo, hi = np.nanpercentile(boots, [50 * (1 - CONFIDENCE), 50 * (1 + CONFIDENCE)])
        sem = float(np.nanstd(boots, ddof=1))
    kind = _kind(_with_units(a_rows))
    return Estimate(point, sem, float(lo), float(hi), n_a, kind, int(len(a_rows)),
                    f"median over {n_s} configurations of the ratio of means there (the paper's); "
                    f"95 % bootstrap interval ({n_boot} resamples)")
