"""The paper's claims measured on the original code's own offline results, and US-120 its way.

Two things the claims table shows beside the paper's value:

* :func:`measure_on_reference` — each claim computed from the original's committed offline
  evaluation (``data/reference/original_results.csv``, :mod:`reports.reference`) with the same
  measure as the paper's way on this run (ratio of means over environments, its delta-method
  interval over the original's training runs; the US-120 median over configurations);
* :func:`median_run_estimate` — the US-120 statistic as the original's
  ``writeup/run_queries.py`` and ``graph_boxplot.py`` computed it on this run's episodes: one
  median run of each algorithm against one median run of the baseline, per configuration
  ``100 (R_A − R_B) / |R_B|``, the median over configurations.

:data:`PRIMARY_FILES` is the one place naming which of the original's files each claim is
computed from.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from reports import scopes, stats
from reports.style import UNTRAINED, algo_label
from weatherfit.fidelities import TRAINING_FIDELITY

#: Which of the original's results files each scope is computed from. Handcrafted: the
#: complete design (all seven agents, 5 runs × 3 repeats, the same runs at 1 h and 15 min).
#: US-120, per baseline: the latest evaluation that holds rewards (a name with
#: ``_experiment`` comes from the final ``evaluate_model.py``; the DR ``_actrepeat`` file holds
#: None rewards). ``1_117_active_vs_robustplr_experiment.pkl`` holds only ActiveRL's rows, so
#: RPLR is the run tagged ``median_plr`` (see :data:`reports.reference.AGENT_MAP`).
PRIMARY_FILES: dict[str, str] = {
    "handcrafted/1h": "extreme_1_117_results.pkl",
    "handcrafted/15min": "extreme_4_117_results.pkl",
    "us120/vanilla": "1_117_active_vs_vanilla_actrepeat_experiment.pkl",
    "us120/dr": "1_117_active_vs_random_reset_experiment.pkl",
    "us120/rplr": "1_117_active_vs_plr_actrepeat_experiment.pkl",
    "us120/activeplr": "1_117_active_vs_activeplr_actrepeat_experiment.pkl",
    "us120/rbc": "1_117_active_vs_rbc_actrepeat_experiment.pkl",
    "us120/random": "1_117_active_vs_random_actrepeat_experiment.pkl",
}
#: The same 1 h design re-evaluated later (``_actrepeat_experiment``): identical rows for every
#: agent but DR and RPLR, whose runs are others. Claims on DR or RPLR show its value too.
ALTERNATE_1H = "extreme_1_117_results_actrepeat_experiment.pkl"
#: Agents whose runs differ between :data:`PRIMARY_FILES` and :data:`ALTERNATE_1H`.
ALTERNATE_AGENTS = frozenset({"dr", "rplr"})
#: Why a claim kind cannot be computed from the original's offline results.
NOT_IN_REFERENCE: dict[str, str] = {
    "reduction": "The original's offline pickles hold the mean reward only (columns rew, x, y, "
                 "idx); comfort-violation days were not saved.",
}


def as_episodes(ref: pd.DataFrame, files: list[str]) -> pd.DataFrame:
    """Reference rows of ``files`` in the shape of the results' episodes (for :mod:`reports.stats`).

    Parameters
    ----------
    ref : DataFrame
        The reference table (:func:`reports.reference.load_reference`).
    files : list of str
        Source files to take.

    Returns
    -------
    DataFrame
        ``algo``, ``agent``, ``train_seed`` (the run's ordinal; NaN for the RBC and random, one
        unit as in this project), ``eval_seed`` (the repeat), ``scenario_set``, ``scenario``,
        ``fidelity``, ``weather`` ("ou"), ``reward_mean``, ``status`` ("ok"), ``source_file``.
    """
    r = ref[ref["source_file"].isin(files) & ref["reward"].notna()].copy()
    trained = ~r["agent"].isin(UNTRAINED)
    seed = pd.to_numeric(r["seed"], errors="coerce").astype("Float64")
    out = pd.DataFrame({
        "algo": r["agent"].to_numpy(),
        "agent": (r["agent"] + "-s" + seed.astype(str)).where(trained, r["agent"]).to_numpy(),
        "train_seed": seed.where(trained).to_numpy(),
        "eval_seed": pd.to_numeric(r["repeat"], errors="coerce").to_numpy(),
        "scenario_set": np.where(r["scenario"] == "phi0", "phi0", r["scenario_set"]),
        "scenario": r["scenario"].to_numpy(), "fidelity": r["fidelity"].to_numpy(),
        "weather": "ou", "reward_mean": r["reward"].to_numpy(float), "status": "ok",
        "source_file": r["source_file"].to_numpy()})
    return out


def _files_for(claim) -> list[str]:
    if claim.scope == "us120":
        keys = [f"us120/{b}" for b in (claim.baselines or (claim.b,))]
        return [PRIMARY_FILES[k] for k in keys if k in PRIMARY_FILES]
    if claim.kind in ("drop", "drop_gap"):
        return [PRIMARY_FILES["handcrafted/1h"], PRIMARY_FILES["handcrafted/15min"]]
    return [PRIMARY_FILES["handcrafted/1h"]]


def _scope(rows: pd.DataFrame, claim) -> pd.DataFrame:
    if claim.scope == "phi0":
        return rows[(rows["scenario"] == "phi0") & (rows["fidelity"] == TRAINING_FIDELITY)]
    if claim.scope == "handcrafted" and claim.kind not in ("drop", "drop_gap"):
        return rows[rows["fidelity"] == TRAINING_FIDELITY]
    return rows


def _wins_all(ref: pd.DataFrame, claim) -> dict:
    """Configurations where the median ActiveRL run beats every baseline's median run."""
    wins, missing, n_cfg = None, [], 0
    for b in claim.baselines:
        f = PRIMARY_FILES.get(f"us120/{b}")
        rows = as_episodes(ref, [f]) if f else pd.DataFrame()
        if rows.empty or not stats.has(rows, b):
            missing.append(algo_label(b))
            continue
        piv = rows.pivot_table(index="scenario", columns="algo", values="reward_mean")
        beat = piv[claim.a] > piv[b]
        wins = beat if wins is None else wins & beat.reindex(wins.index, fill_value=False)
        n_cfg = max(n_cfg, len(piv))
    if wins is None:
        return {"value": np.nan, "text": "n/a", "why": "No US-120 file of the original holds "
                "a baseline's rewards.", "source": ""}
    k = int(wins.sum())
    note = f"; without {', '.join(missing)} (no rewards in the original's files)" if missing else ""
    return {"value": float(k), "text": f"{k} of {n_cfg}",
            "why": f"The median ActiveRL run beats the median run of every baseline on {k} of "
                   f"{n_cfg} configurations in the original's offline evaluation{note}.",
            "source": ", ".join(sorted({PRIMARY_FILES[f'us120/{b}'] for b in claim.baselines
                                        if f'us120/{b}' in PRIMARY_FILES}))}


def measure_on_reference(ref: pd.DataFrame | None, claims, measure_paper) -> dict[str, dict]:
    """Each claim computed from the original's offline results.

    Parameters
    ----------
    ref : DataFrame or None
        The reference table; None when ``data/reference/original_results.csv`` is absent.
    claims : iterable of Claim
        The claims (:data:`reports.claims.PAPER_CLAIMS`).
    measure_paper : callable
        ``(claim, rows) -> Estimate or None``: the paper's measure (the one this run's
        verdict uses), applied to the reference rows.

    Returns
    -------
    dict
        Claim key → ``estimate`` (Estimate or None), ``value`` (the count for ``wins_all``),
        ``text`` (a count's text), ``why`` (why it is missing, or a note), ``source``, and
        ``alternate`` (the estimate on :data:`ALTERNATE_1H` for DR / RPLR claims, or None).
    """
    out: dict[str, dict] = {}
    for c in claims:
        if ref is None:
            out[c.key] = {"estimate": None, "value": np.nan, "why": "Not available: "
                          "data/reference/original_results.csv is absent (python -m reports "
                          "reference --from MIRROR writes it).", "source": ""}
            continue
        if c.kind in NOT_IN_REFERENCE:
            out[c.key] = {"estimate": None, "value": np.nan, "why": NOT_IN_REFERENCE[c.kind],
                          "source": ""}
            continue
        if c.kind == "wins_all":
            out[c.key] = {"estimate": None, **_wins_all(ref, c)}
            continue
        files = _files_for(c)
        rows = _scope(as_episodes(ref, files), c)
        need = [c.a] + ([c.b] if c.b else [])
        absent = [algo_label(x) for x in need if not stats.has(rows, x)]
        if absent:
            out[c.key] = {"estimate": None, "value": np.nan, "source": ", ".join(files),
                          "why": f"No rewards of {', '.join(absent)} in {', '.join(files)}."}
            continue
        est = measure_paper(c, rows)
        out[c.key] = {"estimate": est, "value": est.value if est else np.nan,
                      "why": "" if est else "Nothing to compare in the original's files.",
                      "source": ", ".join(files), "alternate": _alternate(ref, c, measure_paper)}
    return out


def _alternate(ref: pd.DataFrame, claim, measure_paper):
    """The claim on :data:`ALTERNATE_1H` when it involves DR or RPLR at 1 h, else None."""
    if claim.scope == "us120" or claim.kind in ("drop", "drop_gap"):
        return None
    if not ({claim.a, claim.b} & ALTERNATE_AGENTS):
        return None
    rows = _scope(as_episodes(ref, [ALTERNATE_1H]), claim)
    need = [claim.a] + ([claim.b] if claim.b else [])
    if any(not stats.has(rows, x) for x in need):
        return None
    return measure_paper(claim, rows)


# -- US-120 the original's way on this run -----------------------------------------------

def median_runs(rows: pd.DataFrame, algo: str) -> pd.DataFrame:
    """The episodes of ``algo``'s median run: the training run whose mean reward is the median.

    With an even number of runs the lower of the two middle runs is taken (the original
    tagged one run per algorithm ``median_*``). An untrained controller is its one agent.

    Parameters
    ----------
    rows : DataFrame
        US-120 episodes of one action mode and fidelity.
    algo : str
        Algorithm or agent name.

    Returns
    -------
    DataFrame
        That run's episodes (empty when ``algo`` has none).
    """
    mine = rows[(rows["algo"] == algo) | (rows["agent"] == algo)]
    if mine.empty:
        return mine
    per_run = mine.groupby("agent")["reward_mean"].mean().sort_values(kind="stable")
    pick = per_run.index[(len(per_run) - 1) // 2]
    return mine[mine["agent"] == pick]


def median_run_estimate(ok: pd.DataFrame, agent: str, baseline: str) -> stats.Estimate | None:
    """US-120 as the original computed it: median run against median run, median over configs.

    Per configuration ``100 (R_A − R_B) / |R_B|`` of the two median runs' rewards (the mean
    over their evaluation seeds there), the median over configurations; the interval
    bootstraps the configurations (the runs are fixed, as in the original).

    Returns
    -------
    Estimate or None
        None when either has no US-120 episodes.
    """
    rows = scopes.us120(ok)
    a, b = median_runs(rows, agent), median_runs(rows, baseline)
    if a.empty or b.empty:
        return None
    est = stats.ratio_median_estimate(pd.concat([a, b], ignore_index=True), agent, baseline)
    if est is None:
        return None
    run_a, run_b = a["agent"].iloc[0], b["agent"].iloc[0]
    return stats.Estimate(est.value, est.sem, est.ci_low, est.ci_high, est.n_units, "run",
                          est.n_pairs, f"median run {run_a} against median run {run_b}; "
                          + est.method)


def median_run_wins(ok: pd.DataFrame, agent: str, baselines: tuple[str, ...]) -> dict:
    """Configurations where ``agent``'s median run beats every baseline's median run."""
    rows = scopes.us120(ok)
    a = median_runs(rows, agent)
    present = [b for b in baselines if not median_runs(rows, b).empty]
    if a.empty or not present:
        return {"value": np.nan, "text": "n/a", "n": 0}
    mine = a.groupby("scenario")["reward_mean"].mean()
    best = pd.concat([median_runs(rows, b).groupby("scenario")["reward_mean"].mean()
                      for b in present], axis=1).max(axis=1)
    common = mine.index.intersection(best.index)
    k = int((mine[common] > best[common]).sum())
    return {"value": float(k), "text": f"{k} of {len(common)}", "n": len(common),
            "absent": [algo_label(b) for b in baselines if b not in present]}


__all__ = ["PRIMARY_FILES", "as_episodes", "measure_on_reference", "median_run_estimate",
           "median_run_wins", "median_runs"]
