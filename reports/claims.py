"""The paper's headline claims, each measured on this run's results with a plain verdict.

Verdict rule for a claimed value v with a measured 95 % interval [lo, hi]:

* ``holds`` - the interval contains v and excludes 0 (the effect is real and of the claimed size);
* ``holds in direction only`` - the interval excludes 0 on v's side but not v (real, other size);
* ``inconclusive`` - the interval contains both 0 and v (too little data to decide);
* ``does not hold`` - the interval excludes v and does not show an effect of v's sign;
* ``not measurable`` - an agent, fidelity or scenario set the claim needs is absent.

Each claim is measured two ways (:data:`MEASURES`): the paper's, a ratio of means over the
environments as the original's ``writeup/utils.py`` computes it, which decides the verdict; and
today's mean of paired per-episode ratios, shown beside it with its own verdict.

Beside the paper's value the table shows the original code's own offline result for each
claim (:mod:`reports.original_claims`: the paper's measure on the original repository's
committed offline evaluation, ``data/reference/original_results.csv``) and a second verdict:
the same rule with the original's value in place of the paper's. The US-120 claims are also
computed the original's way on this run (one median run against one median run).

"Beats every baseline on all 120 configurations" is a count: it ``holds`` when all 120 were
measured against every baseline and won, ``does not hold`` after one loss (or tie), and is
``inconclusive`` when every measured configuration was won but fewer than 120 (or not all
baselines) were measured.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from reports import original_claims, scopes, stats
from reports.style import algo_label
from weatherfit.fidelities import SIM2REAL_FIDELITY, TRAINING_FIDELITY

HOLDS = "holds"
DIRECTION_ONLY = "holds in direction only"
INCONCLUSIVE = "inconclusive"
DOES_NOT_HOLD = "does not hold"
NOT_MEASURABLE = "not measurable"
VERDICTS = (HOLDS, DIRECTION_ONLY, INCONCLUSIVE, DOES_NOT_HOLD, NOT_MEASURABLE)
#: Number of US configurations in the paper's claims.
US120_SIZE = 120


@dataclass(frozen=True)
class Claim:
    """One quantitative claim of the paper.

    ``kind`` selects what is measured: ``improvement`` (relative reward improvement of
    ``a`` over ``b``), ``reduction`` (relative reduction of comfort-violation
    days of ``a`` against ``b``), ``drop`` (Sim2Real drop of ``a``), ``drop_gap`` (drop of ``b``
    minus drop of ``a``, percentage points), ``median_improvement`` (median over US
    configurations), ``wins_all`` (``a`` beats every baseline on every US configuration).
    ``scope`` is ``phi0``, ``handcrafted`` (phi0 + the five extremes) or ``us120``.
    """

    key: str
    text: str
    kind: str
    paper_value: float
    a: str
    b: str | None = None
    baselines: tuple[str, ...] = ()
    scope: str = "phi0"
    approx: bool = False
    unit: str = "%"


PAPER_CLAIMS: tuple[Claim, ...] = (
    Claim("plr_vs_vanilla_phi0", "ActivePLR gets 9 % more reward than vanilla RL on φ0",
          "improvement", 9.0, "activeplr", "vanilla"),
    Claim("plr_vs_rbc_phi0", "ActivePLR gets 24 % more reward than the RBC on φ0",
          "improvement", 24.0, "activeplr", "rbc"),
    Claim("plr_vs_vanilla_all6", "Over all 6 handcrafted environments ActivePLR gets 3 % more "
          "reward than vanilla RL", "improvement", 3.0, "activeplr", "vanilla",
          scope="handcrafted"),
    Claim("plr_days_vs_vanilla", "ActivePLR has 15 % fewer comfort-violation days than vanilla "
          "RL over the 6 environments", "reduction", 15.0, "activeplr", "vanilla",
          scope="handcrafted"),
    Claim("activerl_days_vs_vanilla", "ActiveRL has 15 % fewer comfort-violation days than "
          "vanilla RL over the 6 environments", "reduction", 15.0, "activerl", "vanilla",
          scope="handcrafted"),
    Claim("dr_vs_rbc_phi0", "DR gets 9 % more reward than the RBC on φ0",
          "improvement", 9.0, "dr", "rbc"),
    Claim("rplr_vs_rbc_phi0", "RPLR gets 9 % more reward than the RBC on φ0",
          "improvement", 9.0, "rplr", "rbc"),
    Claim("vanilla_vs_dr_phi0", "Vanilla RL gets 8 % more reward than DR on φ0",
          "improvement", 8.0, "vanilla", "dr"),
    Claim("vanilla_vs_rplr_phi0", "Vanilla RL gets 8 % more reward than RPLR on φ0",
          "improvement", 8.0, "vanilla", "rplr"),
    Claim("drop_vanilla", "Sim2Real: vanilla RL loses 8.5 % reward at 15 min (6 environments)",
          "drop", 8.5, "vanilla", scope="handcrafted"),
    Claim("drop_dr", "Sim2Real: DR loses about 7 % reward at 15 min", "drop", 7.0, "dr",
          scope="handcrafted", approx=True),
    Claim("drop_rplr", "Sim2Real: RPLR loses about 7 % reward at 15 min", "drop", 7.0, "rplr",
          scope="handcrafted", approx=True),
    Claim("drop_activerl", "Sim2Real: ActiveRL loses 6.1 % reward at 15 min", "drop", 6.1,
          "activerl", scope="handcrafted"),
    Claim("drop_activeplr", "Sim2Real: ActivePLR loses 3.1 % reward at 15 min", "drop", 3.1,
          "activeplr", scope="handcrafted"),
    Claim("drop_gap_plr_vanilla", "Sim2Real: ActivePLR's drop is 5.4 points smaller than "
          "vanilla RL's (3.1 % vs 8.5 %)", "drop_gap", 5.4, "activeplr", "vanilla",
          scope="handcrafted", unit="pp"),
    Claim("us120_activerl_vs_rbc", "US-120: median improvement of ActiveRL over the RBC is 24 %",
          "median_improvement", 24.0, "activerl", "rbc", scope="us120"),
    Claim("us120_activerl_vs_vanilla", "US-120: median improvement of ActiveRL over vanilla RL "
          "is 5 %", "median_improvement", 5.0, "activerl", "vanilla", scope="us120"),
    Claim("us120_activerl_wins_all", "US-120: ActiveRL beats every baseline on all 120 "
          "configurations", "wins_all", float(US120_SIZE), "activerl",
          baselines=("vanilla", "dr", "rplr", "rbc", "random"), scope="us120",
          unit="configurations"),
)


def _fmt(x: float, unit: str, signed: bool = True) -> str:
    if not np.isfinite(x):
        return "n/a"
    x = 0.0 if round(x, 1) == 0 else x  # no "−0.0"
    s = f"{x:+.1f}" if signed else f"{x:.1f}"
    return s.replace("-", "−") + (" %" if unit == "%" else f" {unit}")


def verdict(paper_value: float, est: stats.Estimate | None, unit: str = "%",
            signed: bool = True) -> tuple[str, str]:
    """Apply the module's verdict rule to a measured estimate.

    Parameters
    ----------
    paper_value : float
        The paper's value (same unit as the estimate).
    est : Estimate or None
        The measurement (None: not measurable).
    unit : str
        Unit for the explanation text.
    signed : bool
        Write values with an explicit + sign (improvements) or not (drops, reductions).

    Returns
    -------
    tuple of str
        The verdict (one of :data:`VERDICTS`) and a one-sentence explanation.
    """
    if est is None:
        return NOT_MEASURABLE, "No paired episodes to measure it on."
    pv = _fmt(paper_value, unit, signed)
    if not est.has_interval:
        return INCONCLUSIVE, (f"Measured {_fmt(est.value, unit, signed)} from a single "
                              f"{est.unit_kind}: no uncertainty interval, so no verdict.")
    ci = f"95 % interval {_fmt(est.ci_low, unit, signed)} to {_fmt(est.ci_high, unit, signed)}"
    contains = est.ci_low <= paper_value <= est.ci_high
    sign = np.sign(paper_value)
    same_side = (est.ci_low > 0) if sign > 0 else (est.ci_high < 0)
    if contains and est.excludes_zero():
        return HOLDS, f"The {ci} contains the paper's {pv} and excludes 0."
    if contains:
        return INCONCLUSIVE, (f"The {ci} contains both 0 and the paper's {pv}: the data cannot "
                              "decide.")
    if same_side:
        size = "smaller" if abs(est.value) < abs(paper_value) else "larger"
        return DIRECTION_ONLY, (f"The effect has the paper's sign ({ci}, excludes 0) but is "
                                f"{size} than the paper's {pv}.")
    if est.excludes_zero():
        return DOES_NOT_HOLD, f"The {ci} is on the opposite side of 0 from the paper's {pv}."
    return DOES_NOT_HOLD, (f"The {ci} excludes the paper's {pv} and includes 0: no effect of "
                           "the claimed size is seen.")


def _scope_rows(ok: pd.DataFrame, scope: str, fidelity: str | None = TRAINING_FIDELITY) -> pd.DataFrame:
    if scope == "phi0":
        return scopes.phi0(ok, fidelity or TRAINING_FIDELITY)
    if scope == "handcrafted":
        return scopes.handcrafted(ok, fidelity)
    return scopes.us120(ok)


def _missing(ok: pd.DataFrame, claim: Claim, rows: pd.DataFrame) -> str | None:
    """Why a claim cannot be measured, or None."""
    need = [claim.a] + ([claim.b] if claim.b else [])
    absent = [algo_label(x) for x in need if not stats.has(ok, x)]
    if absent:
        return f"No episodes of {', '.join(absent)} in this results table."
    if rows.empty:
        return f"No finished episodes in scope {claim.scope!r}."
    if claim.kind in ("drop", "drop_gap") and not {TRAINING_FIDELITY, SIM2REAL_FIDELITY} <= set(rows["fidelity"]):
        return f"Needs both the {TRAINING_FIDELITY} and the {SIM2REAL_FIDELITY} fidelity; this run has only " + \
            ", ".join(sorted(set(rows["fidelity"]))) + "."
    for x in need:
        if not stats.has(rows, x):
            return f"No finished {algo_label(x)} episodes in scope {claim.scope!r}."
    return None


def _coverage_note(rows: pd.DataFrame, claim: Claim) -> str:
    if claim.scope == "handcrafted":
        n = rows["scenario"].nunique()
        return "" if n == 6 else f" Measured over {n} of the 6 handcrafted environments."
    if claim.scope == "us120":
        n = rows["scenario"].nunique()
        return "" if n == US120_SIZE else f" Measured on {n} of the {US120_SIZE} configurations."
    return ""


def _measure(ok: pd.DataFrame, claim: Claim, rows: pd.DataFrame) -> stats.Estimate | None:
    """Today's measure: the mean over training seeds of paired per-episode ratios."""
    a, b = claim.a, claim.b
    if claim.kind == "improvement":
        return stats.mean_estimate(stats.improvement_pairs(rows, a, b), stats.IMPROVEMENT)
    if claim.kind == "reduction":
        return stats.reduction_estimate(rows, a, b, "comfort_violation_days")
    if claim.kind == "drop":
        return stats.mean_estimate(stats.drop_pairs(rows, a), "drop_pct")
    if claim.kind == "drop_gap":
        da, db = stats.drop_pairs(rows, a), stats.drop_pairs(rows, b)
        if da.empty or db.empty:
            return None
        return stats.difference_estimate(stats.unit_means(db, "drop_pct"),
                                         stats.unit_means(da, "drop_pct"))
    if claim.kind == "median_improvement":
        return stats.median_estimate(stats.improvement_pairs(rows, a, b), stats.IMPROVEMENT)
    raise ValueError(f"unknown claim kind {claim.kind!r}")


def _measure_paper(claim: Claim, rows: pd.DataFrame) -> stats.Estimate | None:
    """The paper's measure: ratios of means over the environments (the original's writeup)."""
    a, b = claim.a, claim.b
    if claim.kind == "improvement":
        return stats.ratio_of_means_improvement(rows, a, b)
    if claim.kind == "reduction":
        return stats.ratio_of_means_reduction(rows, a, b, "comfort_violation_days")
    if claim.kind == "drop":
        return stats.ratio_of_means_drop(rows, a)
    if claim.kind == "drop_gap":
        return stats.drop_gap_estimate(stats.ratio_of_means_drop(rows, a),
                                       stats.ratio_of_means_drop(rows, b))
    if claim.kind == "median_improvement":
        return stats.ratio_median_estimate(rows, a, b)
    raise ValueError(f"unknown claim kind {claim.kind!r}")


#: How each claim is measured: the paper's ratio of means (decides the verdict) or today's
#: paired per-episode ratio (shown beside it).
MEASURES = ("paper", "paired")


def _wins_all(ok: pd.DataFrame, claim: Claim, rows: pd.DataFrame) -> dict:
    """Count the configurations on which ``a`` beats every present baseline (mean reward)."""
    present = [b for b in claim.baselines if stats.has(rows, b)]
    absent = [algo_label(b) for b in claim.baselines if b not in present]
    if not present:
        return {"verdict": NOT_MEASURABLE, "explanation": "None of the baselines were evaluated "
                "on the US configurations.", "value": np.nan}
    means = rows.groupby(["algo", "scenario"])["reward_mean"].mean().unstack("scenario")
    if claim.a not in means.index:
        return {"verdict": NOT_MEASURABLE, "explanation": f"No {algo_label(claim.a)} episodes "
                "on the US configurations.", "value": np.nan}
    cols = means.columns[means.loc[[claim.a] + present].notna().all()]
    best_other = means.loc[present, cols].max()
    wins = int((means.loc[claim.a, cols] > best_other).sum())
    n = len(cols)
    note = _coverage_note(rows[rows["scenario"].isin(cols)], claim)
    if absent:
        note += f" Baselines absent from this run: {', '.join(absent)}."
    text = (f"{algo_label(claim.a)} has a higher mean reward than every baseline on {wins} of "
            f"{n} configurations ({100 * wins / n:.0f} %).")
    # One loss refutes "on all"; all wins show it only on all 120 configurations against every
    # baseline (fewer measured: the rest could hold a loss).
    if wins < n:
        v = DOES_NOT_HOLD
    elif n == US120_SIZE and not absent:
        v = HOLDS
    else:
        v = INCONCLUSIVE
        note += " Winning on every measured configuration does not show all 120."
    return {"verdict": v, "explanation": text + note, "value": float(wins), "n": n}


def _one_decimal(x: float) -> str:
    return f"{0.0 if round(x, 1) == 0 else x:.1f}"


def _measured_text(c: Claim, est: stats.Estimate) -> str:
    signed = c.kind in ("improvement", "median_improvement", "drop_gap")
    if c.kind == "median_improvement":
        return (f"{_fmt(est.value, c.unit)} [{est.ci_low:.1f}, {est.ci_high:.1f}] "
                f"(median, bootstrap 95 %)")
    sem = "" if not np.isfinite(est.sem) else f" ± {est.sem:.1f}"
    ci = "" if not est.has_interval else f" [{_one_decimal(est.ci_low)}, {_one_decimal(est.ci_high)}]"
    return (f"{_fmt(est.value, c.unit, signed)}{sem}{ci} ({est.n_units} "
            f"{est.unit_kind}{'s' if est.n_units != 1 else ''})")


def _one(ok: pd.DataFrame, c: Claim, measure: str) -> dict:
    """One claim measured one way on one set of episodes: value, interval, text, verdict."""
    fid = None if c.kind in ("drop", "drop_gap") else TRAINING_FIDELITY
    rows = _scope_rows(ok, c.scope, fid)
    out = {"value": np.nan, "sem": np.nan, "ci_low": np.nan, "ci_high": np.nan, "n_units": 0,
           "unit_kind": "", "n_pairs": 0, "method": "", "measured": "n/a"}
    why = _missing(ok, c, rows)
    if why:
        return {**out, "verdict": NOT_MEASURABLE, "explanation": why}
    if c.kind == "wins_all":
        w = _wins_all(ok, c, rows)
        measured = "n/a" if not np.isfinite(w["value"]) else f"{w['value']:.0f} of {w['n']}"
        return {**out, "value": w["value"], "measured": measured, "verdict": w["verdict"],
                "explanation": w["explanation"],
                "method": "count of configurations where the mean reward (over seeds) beats "
                          "every baseline's"}
    est = _measure_paper(c, rows) if measure == "paper" else _measure(ok, c, rows)
    signed = c.kind in ("improvement", "median_improvement", "drop_gap")
    v, why = verdict(c.paper_value, est, c.unit, signed)
    if est is None:
        return {**out, "verdict": v, "explanation": why}
    return {**out, "value": est.value, "sem": est.sem, "ci_low": est.ci_low, "ci_high": est.ci_high,
            "n_units": est.n_units, "unit_kind": est.unit_kind, "n_pairs": est.n_pairs,
            "method": est.method, "measured": _measured_text(c, est), "verdict": v,
            "explanation": why + _coverage_note(rows, c), "_est": est}


#: Numeric columns of each measurement in the claims table.
_NUMBERS = ("value", "sem", "ci_low", "ci_high")


def _signed(c: Claim) -> bool:
    return c.kind in ("improvement", "median_improvement", "drop_gap")


def _original_columns(c: Claim, main: dict, orig: dict | None) -> dict:
    """The original's offline result for one claim and this run's verdict against it."""
    if orig is None:
        return {"original": "", "original_verdict": "", "original_explanation": "",
                "original_value": np.nan, "original_ci_low": np.nan, "original_ci_high": np.nan,
                "original_source": ""}
    est = orig.get("estimate")
    src = orig.get("source", "")
    base = {"original_value": orig.get("value", np.nan), "original_ci_low": np.nan,
            "original_ci_high": np.nan, "original_source": src}
    if c.kind == "wins_all":
        if not np.isfinite(orig.get("value", np.nan)):
            return {**base, "original": "n/a: " + orig["why"], "original_verdict": NOT_MEASURABLE,
                    "original_explanation": orig["why"]}
        # The claim is a count of all 120: against the original's count, this run's verdict is
        # the count's own rule; the explanation says what the original measured.
        n_files = len([f for f in src.split(", ") if f])
        return {**base, "original": f"{orig['text']} (1_117_active_vs_*.pkl, {n_files} baselines' "
                                    "median runs)",
                "original_verdict": main["verdict"],
                "original_explanation": orig["why"] + " This run: " + main["explanation"]}
    if est is None:
        return {**base, "original": "n/a: " + orig["why"], "original_verdict": NOT_MEASURABLE,
                "original_explanation": orig["why"]}
    base.update(original_ci_low=est.ci_low, original_ci_high=est.ci_high)
    text = f"{_measured_text(c, est).replace('training seed', 'original training run')} ({src})"
    alt = orig.get("alternate")
    if alt is not None:
        text += (f"; with the later DR and RPLR runs ({original_claims.ALTERNATE_1H}): "
                 f"{_fmt(alt.value, c.unit, _signed(c))}")
    ours = main.get("_est")
    v, why = verdict(est.value, ours, c.unit, _signed(c))
    why = why.replace("the paper's", "the original's")
    return {**base, "original": text, "original_verdict": v, "original_explanation": why}


def _median_run_columns(ok: pd.DataFrame, c: Claim) -> dict:
    """US-120 the original's way on this run: median run against median run."""
    empty = {"median_runs": "", "median_runs_verdict": "", "median_runs_value": np.nan}
    if c.scope != "us120":
        return empty
    us = scopes.us120(ok)
    modes = ", ".join(sorted(set(us["actions"]))) if "actions" in us else ""
    note = "" if modes in ("", scopes.ORIGINAL_ACTIONS) else \
        f" ({modes} actions; the original sampled them)"
    if c.kind == "wins_all":
        w = original_claims.median_run_wins(ok, c.a, c.baselines)
        if not np.isfinite(w["value"]):
            return {**empty, "median_runs": "n/a", "median_runs_verdict": NOT_MEASURABLE}
        n = w["n"]
        v = DOES_NOT_HOLD if w["value"] < n else (
            HOLDS if n == US120_SIZE and not w["absent"] else INCONCLUSIVE)
        return {"median_runs": f"{w['text']}{note}", "median_runs_verdict": v,
                "median_runs_value": w["value"]}
    est = original_claims.median_run_estimate(ok, c.a, c.b)
    if est is None:
        return {**empty, "median_runs": "n/a", "median_runs_verdict": NOT_MEASURABLE}
    v, _ = verdict(c.paper_value, est, c.unit, _signed(c))
    return {"median_runs": f"{_fmt(est.value, c.unit)} [{est.ci_low:.1f}, {est.ci_high:.1f}] "
                           f"({est.method.split(';')[0]}{note})",
            "median_runs_verdict": v, "median_runs_value": est.value}


def evaluate_claims(ok: pd.DataFrame, claims: tuple[Claim, ...] = PAPER_CLAIMS,
                    mean_convention: pd.DataFrame | None = None,
                    reference: pd.DataFrame | None | bool = False) -> pd.DataFrame:
    """Measure each claim on the finished episodes, the paper's way and today's.

    Parameters
    ----------
    ok : DataFrame
        Finished episodes (``status == "ok"``) of one protocol view
        (:func:`reports.scopes.protocol_view`: one action mode per scenario set and, at
        15 min, the original's last-sub-step convention).
    claims : tuple of Claim
        Claims to check (default: the paper's).
    mean_convention : DataFrame, optional
        The same episodes under the 15 min mean convention; the Sim2Real claims are measured
        on it too (the paper's way) and shown beside.
    reference : DataFrame, None or False
        The original code's offline results (:func:`reports.reference.load_reference`): each
        claim is computed on them too and this run is judged against that value. None: the
        reference file is absent (the columns say so); False (default): no such columns' content.

    Returns
    -------
    DataFrame
        One row per claim: ``key``, ``claim``, ``paper``, ``original`` (the original code's
        offline result, text, or why it cannot be computed), ``measured`` (the paper's ratio of
        means, text), ``verdict`` (decided by it), ``original_verdict`` (the same measurement
        against the original's value) and ``original_explanation``, ``explanation``,
        ``paired`` and ``paired_verdict`` (today's mean of paired per-episode ratios),
        ``median_runs`` and ``median_runs_verdict`` (US-120 claims: the original's statistic,
        one median run against one median run, on this run), ``mean_convention`` and
        ``mean_convention_verdict`` (Sim2Real claims under the 15 min mean convention, else
        empty), and the numbers ``paper_value``, ``original_value``, ``original_ci_low``,
        ``original_ci_high``, ``original_source``, ``value``, ``sem``, ``ci_low``, ``ci_high``,
        ``n_units``, ``unit_kind``, ``n_pairs``, ``method``, ``paired_value``, ``paired_sem``,
        ``paired_ci_low``, ``paired_ci_high``, ``paired_method``, ``median_runs_value``,
        ``mean_convention_value``, ``mean_convention_ci_low``, ``mean_convention_ci_high``.
    """
    orig = (original_claims.measure_on_reference(reference, claims, _measure_paper)
            if reference is not False else {})
    out = []
    for c in claims:
        paper = ("≈ " if c.approx else "") + (
            f"{c.paper_value:.0f} of {US120_SIZE}" if c.kind == "wins_all"
            else _fmt(c.paper_value, c.unit, signed=_signed(c)))
        main = _one(ok, c, "paper")
        paired = _one(ok, c, "paired")
        row = {"key": c.key, "claim": c.text, "paper": paper, "paper_value": c.paper_value,
               **_original_columns(c, main, orig.get(c.key) if orig else None),
               **{k: v for k, v in main.items() if k != "_est"},
               "paired": paired["measured"], "paired_verdict": paired["verdict"],
               **{f"paired_{k}": paired[k] for k in (*_NUMBERS, "method")},
               **_median_run_columns(ok, c)}
        if c.kind in ("drop", "drop_gap") and mean_convention is not None:
            alt = _one(mean_convention, c, "paper")
            row.update(mean_convention=alt["measured"], mean_convention_verdict=alt["verdict"],
                       mean_convention_value=alt["value"], mean_convention_ci_low=alt["ci_low"],
                       mean_convention_ci_high=alt["ci_high"])
        else:
            row.update(mean_convention="", mean_convention_verdict="",
                       mean_convention_value=np.nan, mean_convention_ci_low=np.nan,
                       mean_convention_ci_high=np.nan)
        out.append(row)
    cols = ["key", "claim", "paper", "original", "measured", "verdict", "original_verdict",
            "explanation", "original_explanation", "paired", "paired_verdict", "median_runs",
            "median_runs_verdict", "mean_convention", "mean_convention_verdict", "paper_value",
            "original_value", "original_ci_low", "original_ci_high", "original_source",
            "value", "sem", "ci_low", "ci_high", "n_units", "unit_kind", "n_pairs", "method",
            "paired_value", "paired_sem", "paired_ci_low", "paired_ci_high", "paired_method",
            "median_runs_value", "mean_convention_value", "mean_convention_ci_low",
            "mean_convention_ci_high"]
    return pd.DataFrame(out, columns=cols)
