"""The report's result sections (contents 2-9 of issue 7).

Each computes its table(s), draws its figure, writes both and returns the blocks that
show them.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from reports import claims, figures, scopes, tables, titles
from reports.document import Figure, Heading, Paragraph, Table
from reports.inputs import RunInfo
from reports.style import UNTRAINED, algo_label, algo_order, scenario_label
from weatherfit.fidelities import TRAINING_FIDELITY


@dataclass
class Context:
    """What every section needs besides the episodes."""

    reference: str
    baselines: list[str]
    runs: dict[str, RunInfo]
    agent_algo: dict[str, str]
    energy_unit: str
    protocol: dict | None = None
    mean_view: pd.DataFrame | None = None
    all_ok: pd.DataFrame | None = None
    #: The original code's offline results (reports.reference); None: the file is absent;
    #: False: not asked for.
    original_results: pd.DataFrame | None | bool = False


def _fmt_table(df: pd.DataFrame, digits: int = 3) -> pd.DataFrame:
    """Display copy: floats rounded, algorithm and scenario names readable."""
    out = df.copy()
    for c in out.columns:
        if c in ("algo", "baseline"):
            out[c] = out[c].map(algo_label)
        elif c == "scenario":
            out[c] = out[c].map(scenario_label)
        elif pd.api.types.is_float_dtype(out[c]):
            out[c] = out[c].map(lambda v: "" if not np.isfinite(v) else f"{v:.{digits}g}")
    return out


def protocol_text(protocol: dict | None) -> str:
    """One sentence naming the action mode per scenario set and the 15 min convention used."""
    if not protocol:
        return ""
    alike = set(protocol.get("baselines_only", ()))
    same = "no agent with a training seed (the others act the same in both modes)"
    modes = "; ".join(f"{k}: {same if k in alike else v}" for k, v in protocol.get("actions", {}).items())
    agg = protocol.get("aggregation")
    conv = {"last": "the original's last sub-step (Sinergym 2.x: the hour's reward and "
                    "observation are the fourth sub-step's)",
            "mean": "the mean of the four sub-steps"}.get(agg, "none evaluated")
    return (f"Episodes used: actions per scenario set — {modes or 'none'} (stochastic = the "
            "original's sampled actions, exploration on; deterministic = the policy mean; the RBC "
            f"and random controllers act the same in both); 15 min convention: {conv}.")


#: What the claims table's columns about the original code's own results mean.
ORIGINAL_TEXT = (
    "The original code's offline result is each claim computed from the original repository's "
    "committed offline evaluation (Demosthen/ActiveRL checkpoints/comparisons/*.pkl, read into "
    "data/reference/original_results.csv by python -m reports reference; "
    "docs/reference-results.md names each file) with the paper's measure: φ0 and the "
    "extremes from extreme_1_117_results.pkl (1 h) and extreme_4_117_results.pkl (15 min), "
    "5 training runs per agent × 3 repeats, interval over those runs; US-120 from the "
    "1_117_active_vs_*.pkl files, one median ActiveRL run against one median run of each "
    "baseline, the interval bootstrapping the configurations. The paper's φ0 percentages "
    "come from the RLlib evaluation during training instead. 'Verdict against the original's "
    "offline result' applies the verdict rule to this run's measurement (the paper's way) with "
    "the original's value in place of the paper's. 'US-120 the original's way' computes the "
    "original's statistic on this run: the median training run of each algorithm (by its "
    "mean US-120 reward) against the baseline's median run, per configuration "
    "100 (R_A − R_B) / |R_B|, the median over configurations.")


def headline(ok: pd.DataFrame, w, ctx: Context | None = None) -> list:
    """Section 8 (shown first): the paper's claims against this run's measurements."""
    mean_view = ctx.mean_view if ctx is not None else None
    original = ctx.original_results if ctx is not None else False
    t = claims.evaluate_claims(ok, mean_convention=mean_view, reference=original)
    path = w.table("claims", t)
    counts = t["verdict"].value_counts()
    summary = ", ".join(f"{counts[v]} {v}" for v in claims.VERDICTS if v in counts)
    with_original = original is not False
    cols = {"claim": "paper's claim", "paper": "paper value"}
    if with_original:
        cols["original"] = "the original code's offline result"
    cols.update({"measured": "this run, the paper's way (ratio of means)",
                 "verdict": "verdict (against the paper's value)"})
    if with_original:
        cols["original_verdict"] = "verdict against the original's offline result"
    cols.update(paired="this run, paired per-episode ratio", paired_verdict="paired verdict")
    if (t["median_runs"] != "").any():
        cols.update(median_runs="US-120 the original's way: median run vs median run (this run)",
                    median_runs_verdict="verdict (median runs)")
    if mean_view is not None and (t["mean_convention"] != "").any():
        cols.update(mean_convention="15 min mean convention (paper's way)",
                    mean_convention_verdict="verdict (mean convention)")
    cols["explanation"] = "explanation (paper's way)"
    if with_original:
        cols["original_explanation"] = "explanation (against the original's result)"
    shown = t[list(cols)].rename(columns=cols)
    verdict_cols = tuple(cols[k] for k in ("verdict", "original_verdict", "paired_verdict",
                                           "median_runs_verdict", "mean_convention_verdict")
                         if k in cols)
    return [Heading("Headline: the paper's claims"),
            Paragraph(f"Each quantitative claim of the paper beside the value measured in this "
                      f"run, with its uncertainty. Verdicts: {summary}. A claim holds when the "
                      "95 % interval contains the paper's value and excludes 0; 'holds in "
                      "direction only' means the effect is real but of a different size; "
                      "'inconclusive' means the interval contains both 0 and the paper's value. "
                      "Rewards are compared at the training fidelity (1 h) unless the claim is "
                      "about Sim2Real."),
            Paragraph("Two ways of computing a relative change are shown side by side. The "
                      "paper's (the original's writeup/utils.py), which decides the verdict: "
                      "each agent's reward is averaged per environment over its runs, then over "
                      "the environments, and only then compared — 100 (R_A − R_B) / |R_B| of "
                      "those means (a ratio of means; Sim2Real drops 100 (R_1h − R_15min) / "
                      "|R_1h| likewise; US-120 medians take the ratio of the means on each "
                      "configuration); its 95 % interval is the delta method's over training "
                      "seeds. Today's paired per-episode ratio: 100 (R_A − R_B) / |R_B| for every "
                      "pair of episodes with the same scenario, fidelity, evaluation seed and "
                      "settings (the same weather noise), the baseline averaged over its "
                      "training seeds, then the mean over the agent's training seeds (t "
                      "interval)."),
            Paragraph(protocol_text(ctx.protocol if ctx is not None else None)
                      + (" The Sim2Real claims are also measured under the 15 min mean "
                         "convention, beside." if mean_view is not None else "")),
            *([Paragraph(ORIGINAL_TEXT)] if with_original else []),
            Table(shown, "", path, verdict_column=verdict_cols)]


def training(ok: pd.DataFrame, ctx: Context, w) -> list:
    """Section 2: training curves from the runs' eval_curve.csv (paper Fig. A, B)."""
    blocks: list = [Heading("Training curves")]
    hand = tables.handcrafted_names(ok) or None
    df, common = tables.training_curves(ctx.runs, ctx.agent_algo, hand)
    if df.empty:
        reasons = sorted({r.problem for r in ctx.runs.values() if r.problem})
        blocks.append(Paragraph("Not available: no run folder with an eval_curve.csv was found"
                                + (f" ({'; '.join(reasons[:3])})" if reasons else "")
                                + ". Untrained baselines have no training curve."))
        return blocks
    csv = w.table("training_curves", df)
    per_run = tables.training_curves_per_run(ctx.runs, ctx.agent_algo, hand)
    csv_runs = w.table("training_curves_per_run", per_run)
    milestones = tables.milestones_for(df["timesteps"].max())
    png = w.figure("training_curves",
                   figures.training_curves(df, titles.training_curves(df), common,
                                           milestones, per_run))
    reached = [m for m in milestones if len(df) and df["timesteps"].max() >= m]
    last = int(df["timesteps"].max()) if len(df) else 0
    marks = (f"Dotted lines mark the milestones reached ({', '.join(f'{m:,}' for m in reached)} "
             "steps)." if reached else "No milestone (" + ", ".join(f"{m:,}" for m in milestones)
             + " steps) is reached yet.")
    blocks.append(Figure(png, "Reward against training timesteps per agent",
                         "Mean reward per hour during training (each run's eval_curve.csv, "
                         "deterministic policy, the run's evaluation seed), mean ± SEM across "
                         f"training seeds (n in the legend), up to {last:,} steps, where every "
                         "seed has been evaluated (seeds evaluated at other steps are interpolated "
                         "onto one grid); thin lines: each seed's own curve, to its last evaluation"
                         f". A: on φ0; B: averaged over {', '.join(scenario_label(s) for s in common)}. "
                         + marks, [csv, csv_runs]))
    ms = tables.milestone_rewards(df, milestones)
    csv_m = w.table("training_milestones", ms)
    shown = ms.copy()
    shown["milestone"] = shown["milestone"].map(lambda m: f"{m:,}")
    shown["reached"] = shown["reached"].map({True: "yes", False: "not yet"})
    blocks.append(Table(_fmt_table(shown), "Reward at each milestone: the last evaluation at or "
                        "before it on the seeds' common curve (mean ± SEM over seeds); 'not yet' "
                        "when the curves stop short of it.", csv_m))
    return blocks


#: The learning proof's episodes: the training curve's own setting (the base weather, the
#: training fidelity), so the untrained policy is compared like for like; in each action mode
#: the untrained policies were evaluated in (``reports.learning.PROOF_ACTION_MODES``: the
#: policy mean, and sampled actions as the original's untrained agent acted).
PROOF_SCOPE = {"scenario": "phi0", "fidelity": TRAINING_FIDELITY, "weather": "ou"}


def _proof_scope(df: pd.DataFrame) -> pd.DataFrame:
    keep = df["status"] == "ok"
    for col, value in PROOF_SCOPE.items():
        keep &= df[col].astype(str) == value
    return df[keep & df["episode_days"].isna()]


def _initial_found(initial: pd.DataFrame) -> str:
    """What the untrained policies' finished episodes are instead, when they are outside the proof's scope."""
    done = initial[initial["status"] == "ok"] if len(initial) else initial
    if done.empty:
        return ""
    days = done["episode_days"]
    parts = []
    if days.notna().any():
        lengths = ", ".join(str(int(d)) for d in sorted(days.dropna().unique()))
        parts.append(f"{int(days.notna().sum())} of {len(done)} are {lengths}-day episodes")
    for col, value in PROOF_SCOPE.items():
        other = sorted(set(done[col].astype(str)) - {value})
        if other:
            parts.append(f"{col} {', '.join(other)}")
    return f" (their {len(done)} finished episodes are outside it: {'; '.join(parts)})" if parts else ""


def _learned_sentence(means: pd.DataFrame, missing: list[str]) -> str:
    """The proof's verdict, one sentence per action mode (in the table's order)."""
    heads = {"deterministic": "Learned (beats its untrained policy, the RBC and random, each 95 % "
                              "interval above 0)",
             "stochastic": "With sampled actions (as the original's untrained agent acted), learned"}
    sentences = []
    for actions, g in means.groupby("actions", sort=False):
        learned = [algo for algo, a in g.groupby("algo", sort=False)
                   if bool((a["excludes_zero"] & (a["difference"] > 0)).all())]
        rest = [algo_label(a) for a in algo_order(g["algo"].unique()) if a not in learned]
        sentences.append(f"{heads.get(str(actions), f'With {actions} actions, learned')}: "
                         f"{', '.join(algo_label(a) for a in learned) or 'none'}"
                         + (f"; not: {', '.join(rest)}" if rest else "")
                         + (f"; untrained policy not evaluated: {', '.join(missing)}"
                            if missing and not sentences else "") + ".")
    return " ".join(sentences)


def learning_proof(episodes: pd.DataFrame, initial: pd.DataFrame, w) -> list:
    """Each algorithm's final policies against their untrained ones, the RBC and random.

    ``episodes``: the trained agents' and baselines' episodes (every action mode);
    ``initial``: the untrained policies' (``RUN/initial``). Per algorithm and per action mode
    its untrained policies were evaluated in, :func:`reports.learning.proof_table` over its
    training seeds on full-year φ0 episodes at 1 h (deterministic: the policy mean; stochastic:
    sampled actions, the trained run's sampled episodes against the untrained policy's).
    """
    from reports.learning import LearningInputError, proof_modes, proof_table
    from training.runs.run_folder import INITIAL_SUFFIX

    blocks: list = [Heading("Learning proof")]
    init = _proof_scope(initial)
    if init.empty:
        return blocks + [Paragraph(
            "Not available: no full-year episodes of the runs' untrained policies (RUN/initial, "
            f"agents <run>{INITIAL_SUFFIX}) on φ0 at 1 h under the OU weather{_initial_found(initial)}; "
            "evaluate them with `python -m evaluation run --agents RUN/initial ... --scenarios phi0 "
            "--fidelity 1h` (no --episode-days) and again with `--actions stochastic` (steps of "
            "`make evaluate-zoo`).")]
    df = pd.concat([_proof_scope(episodes), init], ignore_index=True)
    have = set(init["agent"])
    trained = df[df["train_seed"].notna() & ~df["agent"].isin(have)]
    tables_, missing = [], []
    for algo in algo_order(trained["algo"].unique()):
        runs = sorted(a for a in trained.loc[trained["algo"] == algo, "agent"].unique()
                      if f"{a}{INITIAL_SUFFIX}" in have)
        if not runs:
            missing.append(algo_label(algo))
            continue
        modes = proof_modes(df, runs)
        if not modes:  # the runs' untrained policies share no action mode
            missing.append(algo_label(algo))
            continue
        try:
            t = pd.concat([proof_table(df, runs, actions=m) for m in modes])
        except LearningInputError as exc:
            return blocks + [Paragraph(f"Not available: {exc}.")]
        t.insert(0, "algo", algo)
        tables_.append(t)
    if not tables_:
        return blocks + [Paragraph("Not available: no trained agent's untrained policy was evaluated.")]
    table = pd.concat(tables_, ignore_index=True)
    # One action mode after the other (deterministic first), algorithms in their order.
    table = table.sort_values("actions", key=lambda a: a.map({"deterministic": 0}).fillna(1),
                              kind="stable").reset_index(drop=True)
    csv = w.table("learning_proof", table)
    means = table[table["run"] == "mean"].copy()
    shown = pd.DataFrame({
        "actions": means["actions"], "algo": means["algo"], "comparison": means["comparison"],
        "trained": means["value"], "other": means["other"], "difference": means["difference"],
        "95 % interval": [f"[{lo:.3g}, {hi:.3g}]" for lo, hi in zip(means["ci_low"], means["ci_high"],
                                                                   strict=True)],
        "excludes 0": means["excludes_zero"].map({True: "yes", False: "no"}),
        "seeds": means["n_seeds"].astype(int)})
    blocks.append(Paragraph(_learned_sentence(means, missing)))
    blocks.append(Table(_fmt_table(shown), "Final policy against its own untrained policy (saved "
                        "before the first update), the RBC and the random controller: reward per "
                        "hour on full-year φ0 episodes at 1 h, the same episodes (evaluation seeds) "
                        "for both, in each action mode the untrained policies were evaluated in "
                        "(deterministic: the policy mean, so the untrained policy is a fixed "
                        "thermostat; stochastic: sampled actions, as the original's untrained agent "
                        "acted; the RBC and random act the same in both); difference averaged per "
                        "training seed, 95 % t interval over training seeds.", csv))
    return blocks


def ascent(ok: pd.DataFrame, ctx: Context, w) -> list:
    """The gradient ascent's diagnostics over training (levels.csv of ActiveRL / ActivePLR)."""
    blocks: list = [Heading("Ascent diagnostics over training")]
    df = tables.ascent_diagnostics(ctx.runs, ctx.agent_algo)
    if df.empty:
        return blocks + [Paragraph("Not available: no run folder has a levels.csv with ascent "
                                   "diagnostics (only ActiveRL and ActivePLR propose levels by "
                                   "gradient ascent).")]
    csv = w.table("ascent_diagnostics", df)
    png = w.figure("ascent_diagnostics", figures.ascent_diagnostics(
        df, "How far the uncertainty ascent moves the levels during training"))
    dist = df[df["diagnostic"] == "ascent_distance"].sort_values("timesteps")
    text = ""
    if len(dist):
        last = dist.groupby("algo").tail(1)
        text = " Distance from φ0 at the last round: " + "; ".join(
            f"{algo_label(r['algo'])} {r['mean']:.3g} at {int(r['timesteps']):,} steps"
            for _, r in last.iterrows()) + "."
    blocks.append(Figure(png, "Ascent diagnostics against training timesteps",
                         "Per round (the levels proposed at that training timestep), mean over "
                         "the proposed levels of each run, then mean ± SEM over seeds: the "
                         "critic's MC-dropout uncertainty at the start level and at the proposed "
                         "one, the gradient norm at the start, the regulariser and the proposed "
                         "level's distance from φ0 (levels.csv)." + text, [csv]))
    return blocks


def per_scenario(ok: pd.DataFrame, ctx: Context, w) -> list:
    """Section 3: mean reward per agent on phi0 and each extreme (paper appendix figure)."""
    blocks: list = [Heading("Rewards per environment")]
    df = tables.per_scenario_rewards(ok)
    if df.empty:
        return blocks + [Paragraph("Not available: no finished episodes on φ0 or the extreme "
                                   "environments.")]
    csv = w.table("per_scenario_rewards", df)
    png = w.figure("per_scenario_rewards",
                   figures.per_scenario_rewards(df, titles.per_scenario(df, ctx.reference)))
    blocks.append(Figure(png, "Mean reward per agent and environment",
                         "Mean reward per hour (higher is better), ± SEM over training seeds "
                         "(each seed first averaged over its evaluation seeds; the untrained RBC "
                         "and random controllers have no error bar). " + protocol_text(ctx.protocol),
                         [csv]))
    return blocks


def variants(ok: pd.DataFrame, ctx: Context, w) -> list:
    """The labelled variants (ablations) against their main runs and against vanilla."""
    blocks: list = [Heading("Variants against their main runs")]
    df = tables.variant_comparison(ok)
    if df.empty:
        return blocks + [Paragraph("No labelled variant of an evaluated algorithm in these results (runs "
                                   "trained with --label, e.g. the anchoring ablation's "
                                   "--anchor first-observation runs, with their main algorithm).")]
    csv = w.table("variants", df)
    shown = pd.DataFrame({
        "variant": df["variant"].map(algo_label),
        "agent vs baseline": [f"{algo_label(a)} vs {algo_label(b)}" for a, b in zip(df["agent"], df["baseline"],
                                                                                    strict=True)],
        "scope": df["scope"].map({"phi0": "φ0", "handcrafted": "φ0 + 5 extremes"}),
        "improvement %": df["improvement_pct"].map(lambda x: f"{x:+.2f}"),
        "95 % interval": [f"[{lo:+.2f}, {hi:+.2f}]" if np.isfinite(lo) and np.isfinite(hi) else "n/a"
                          for lo, hi in zip(df["ci_low"], df["ci_high"], strict=True)],
        "interval excludes 0": df["interval_excludes_0"].map({True: "yes", False: "no"}),
        "training seeds": df["n_units"],
    })
    blocks.append(Table(shown, "Each variant against the algorithm it varies and, beside it, both "
                        "against vanilla: the paper's relative improvement of mean rewards (as the "
                        f"claims), at {TRAINING_FIDELITY}, with its 95 % interval over training seeds. "
                        + protocol_text(ctx.protocol), csv))
    return blocks


def sim2real(ok: pd.DataFrame, ctx: Context, w) -> list:
    """Section 4: relative reward drop from 1 h to 15 min per agent (paper Fig. C)."""
    blocks: list = [Heading("Sim2Real: 1 h to 15 min")]
    df = tables.sim2real(ok)
    if df.empty:
        return blocks + [Paragraph("Not measurable: needs the handcrafted environments at both "
                                   "the 1h and the 15min fidelity for the same agents.")]
    csv = w.table("sim2real_drop", df)
    png = w.figure("sim2real_drop", figures.sim2real(df, titles.sim2real(df)))
    blocks.append(Figure(png, "Relative reward drop from the 1 h to the 15 min simulation",
                         "Drop = 100 (R_1h − R_15min) / |R_1h| per episode pair (same agent, "
                         "environment and evaluation seed), averaged over the handcrafted "
                         "environments; mean ± SEM over seeds. Actions are held for the four "
                         "15-min timesteps. " + protocol_text(ctx.protocol), [csv]))
    return blocks


def us120(ok: pd.DataFrame, ctx: Context, w) -> list:
    """Section 5: distribution of the reference's improvement over each baseline, and a map."""
    blocks: list = [Heading("US-120 configurations")]
    rows = scopes.us120(ok)
    if rows.empty:
        return blocks + [Paragraph("Not available: no finished us120 episodes (OU weather, 1h) "
                                   "in this run.")]
    per, summ = tables.us120_improvement(ok, ctx.reference, ctx.baselines)
    if per.empty:
        return blocks + [Paragraph(f"Not available: {algo_label(ctx.reference)} has no us120 "
                                   "episodes paired with a baseline.")]
    csv = w.table("us120_improvement", per)
    csv_s = w.table("us120_summary", summ)
    png = w.figure("us120_improvement", figures.us120_improvement(
        per, summ, ctx.reference, titles.us120(summ, ctx.reference)))
    n = per["scenario"].nunique()
    blocks.append(Figure(png, f"Improvement of {algo_label(ctx.reference)} over each baseline "
                         "on the US configurations",
                         f"Relative improvement 100 (R_ref − R_base) / |R_base| of "
                         f"{algo_label(ctx.reference)} on each of {n} configurations (mean over "
                         "paired seeds; one point per configuration), with violin, box and the "
                         "share of configurations it wins (improvement > 0). Medians with "
                         "bootstrap 95 % intervals in the summary table.", [csv, csv_s]))
    shown = _fmt_table(summ).rename(columns={
        "median": "median (%)", "ci_low": "95 % low", "ci_high": "95 % high",
        "wins": "configurations won", "n_configs": "configurations",
        "win_share_pct": "won (%)", "mean": "mean (%)"})
    blocks.append(Table(shown, "Median improvement over configurations with a 95 % bootstrap "
                        "interval (seeds and configurations resampled).", csv_s))
    if per[["latitude", "longitude"]].notna().all(axis=None):
        png = w.figure("us120_map", figures.us120_map(per, ctx.reference,
                                                      titles.us120_map(ctx.reference)))
        blocks.append(Figure(png, "Station map coloured by improvement",
                             "Each station at its latitude and longitude (no base map), coloured "
                             f"by the improvement of {algo_label(ctx.reference)} over the "
                             "baseline (blue: better, red: worse).", [csv]))
    else:
        blocks.append(Paragraph("Station map not drawn: some us120 rows lack latitude/longitude."))
    return blocks


def energy_comfort(ok: pd.DataFrame, ctx: Context, w) -> list:
    """Section 6: HVAC energy against comfort-violation days per agent and scenario."""
    blocks: list = [Heading("Energy and comfort")]
    df = tables.energy_comfort(ok)
    if df.empty:
        return blocks + [Paragraph("Not available: no finished 1h episodes.")]
    csv = w.table("energy_comfort", df)
    png = w.figure("energy_comfort", figures.energy_comfort(
        df, titles.energy_comfort(scopes.handcrafted(ok)), ctx.energy_unit))
    blocks.append(Figure(png, "HVAC energy against comfort-violation days",
                         "HVAC electricity against days with at least one occupied hour of "
                         "PPD > 20 % (lower-left is better), 1 h simulation. Mean ± SEM over "
                         "seeds per agent and environment.", [csv]))
    return blocks


def _mean_of(df: pd.DataFrame) -> str:
    """The label of the bar averaging the environments: 'Mean of N', N counted in ``df``."""
    return f"'Mean of {df.loc[df['scenario'] != tables.MEAN_OF_SIX, 'scenario'].nunique()}'"


def violation_time(ok: pd.DataFrame, ctx: Context, w) -> list:
    """The paper's comfort violation time: % of occupied hours with PPD > 20 %."""
    blocks: list = [Heading("Comfort violation time")]
    df = tables.violation_days(ok, "comfort_violation_pct")
    if df.empty:
        return blocks + [Paragraph("Not available: no finished handcrafted 1h episodes.")]
    csv = w.table("violation_time", df)
    png = w.figure("violation_time", figures.violation_days(
        df, "Comfort violation time per agent and environment",
        ylabel="Comfort violation time (% of occupied hours)", figure="violation_time"))
    blocks.append(Figure(png, "Comfort violation time per agent and environment",
                         "Share of occupied hours with PPD > 20 % (the paper's comfort "
                         f"violation time), 1 h simulation, mean ± SEM over seeds; {_mean_of(df)} "
                         "averages the environments.", [csv]))
    return blocks


def violation_days(ok: pd.DataFrame, ctx: Context, w) -> list:
    """Section 7: comfort-violation days per agent and environment."""
    blocks: list = [Heading("Comfort-violation days")]
    df = tables.violation_days(ok)
    if df.empty:
        return blocks + [Paragraph("Not available: no finished handcrafted 1h episodes.")]
    csv = w.table("violation_days", df)
    png = w.figure("violation_days", figures.violation_days(df, titles.violation_days(df)))
    blocks.append(Figure(png, "Comfort-violation days per agent and environment",
                         "Days with ASHRAE thermal-comfort violations (occupied and PPD > 20 %),"
                         f" mean ± SEM over seeds; {_mean_of(df)} averages the environments. The "
                         "paper's '15 % fewer violation days than vanilla RL' claim is checked "
                         "in the headline table.", [csv]))
    return blocks


def ou_vs_real(ok: pd.DataFrame, ctx: Context, w) -> list:
    """Section 9 (beyond the paper): OU surrogate against each station's real weather."""
    both, agree = tables.ou_vs_real(ok)
    if both.empty:
        return [Heading("OU surrogate against real weather"),
                Paragraph("Not available: needs US-120 episodes at 1 h under both the OU surrogate "
                          "and --weather real for the same agents.")]
    summ = tables.ou_vs_real_summary(both)
    csv = w.table("ou_vs_real", both)
    csv_a = w.table("ou_vs_real_agreement", agree)
    csv_s = w.table("ou_vs_real_summary", summ)
    png = w.figure("ou_vs_real", figures.ou_vs_real(
        both, titles.ou_vs_real(summ, both["scenario"].nunique())))

    def stat(name: str, algo: str = "all") -> float:
        v = summ[(summ["statistic"] == name) & (summ["algo"] == algo)]["value"]
        return float(v.iloc[0]) if len(v) else float("nan")

    same = agree["same_best"].mean() * 100 if len(agree) else float("nan")
    per_algo = summ[summ["statistic"].isin(["pearson_over_stations", "spearman_over_stations"])]
    per_algo = per_algo.pivot_table(index="algo", columns="statistic", values="value",
                                    sort=False).reset_index()
    n_st = summ[(summ["statistic"] == "pearson_over_stations") & (summ["algo"] != "all")]
    per_algo = per_algo.merge(n_st[["algo", "n"]].rename(columns={"n": "stations"}), on="algo",
                              how="left")
    ranking = summ[summ["statistic"].isin(["mean_reward_ou", "mean_reward_real"])].pivot_table(
        index="algo", columns="statistic", values="value", sort=False).reset_index()
    for col in ("mean_reward_ou", "mean_reward_real"):
        if col in ranking:
            ranking[col.replace("mean_reward", "rank")] = ranking[col].rank(ascending=False)
    learned = [a for a in per_algo["algo"] if a != "all" and a not in UNTRAINED]
    r_learned = [stat("pearson_over_stations", a) for a in learned]
    spread = {a: stat("std_over_stations_real", a) / stat("std_over_stations_ou", a)
              for a in ranking["algo"]}
    shift = {a: 100 * stat("mean_difference_real_minus_ou", a) / abs(stat("mean_reward_ou", a))
             for a in ranking["algo"]}
    if len(ranking):
        best_ou = ranking.loc[ranking["mean_reward_ou"].idxmax(), "algo"]
        best_real = ranking.loc[ranking["mean_reward_real"].idxmax(), "algo"]
        best = (f"{algo_label(best_ou)} is best under both" if best_ou == best_real else
                f"the best agent differs: {algo_label(best_ou)} under OU, {algo_label(best_real)} "
                f"under the real weather")
    else:
        best = "no agent has both"
    extremes = tables.ou_vs_real_extremes(both)
    csv_e = w.table("ou_vs_real_extremes", extremes)

    def span(values: list[float], fmt: str) -> str:
        v = [x for x in values if np.isfinite(x)]
        if not v:
            return "n/a"
        lo, hi = (format(x, fmt).replace("-", "−") for x in (min(v), max(v)))
        return lo if lo == hi else f"{lo} to {hi}"

    text = (f"Is the OU surrogate (Tucson weather perturbed with a station's fitted OU "
            f"parameters) a fair stand-in for the station's real weather? On "
            f"{both['scenario'].nunique()} stations evaluated under both at 1 h, per agent the "
            f"correlation over stations of its reward under the two is Pearson r = "
            f"{span(r_learned, '.2f')} for the learned agents, "
            f"{stat('pearson_over_stations', 'rbc'):.2f} for the RBC and "
            f"{stat('pearson_over_stations', 'random'):.2f} for random (all agents' points "
            f"pooled: r = {stat('pearson_over_stations'):.2f}, Spearman ρ = "
            f"{stat('spearman_over_stations'):.2f}, most of it the agents' different levels). "
            f"The surrogate keeps less of the climates' differences than the real weather shows: "
            f"the spread of reward over stations under the real EPW is "
            f"{span(list(spread.values()), '.1f')} times that under OU, and the mean reward "
            f"changes by {span(list(shift.values()), '+.0f')} % under the real weather. The "
            f"ranking of the {len(ranking)} agents by mean reward agrees with Spearman ρ = "
            f"{stat('ranking_spearman'):.2f} and Kendall τ = {stat('ranking_kendall'):.2f}; "
            f"{best}. Per station, the same agent is best under both on {same:.0f} % of "
            f"stations (median per-station Spearman "
            f"{np.nanmedian(agree['spearman']) if len(agree) else float('nan'):.2f}).")
    return [Heading("OU surrogate against real weather"),
            Paragraph(text),
            Figure(png, "Reward under OU against real weather",
                   "One point per agent and station (mean over seeds); the dashed line is "
                   "equality.", [csv, csv_a, csv_s]),
            Table(_fmt_table(per_algo.rename(columns={
                "pearson_over_stations": "Pearson r over stations",
                "spearman_over_stations": "Spearman ρ over stations"})),
                "Per agent: correlation over stations of its reward under the OU surrogate and "
                "under the real EPW ('all': every agent's points pooled).", csv_s),
            Table(_fmt_table(ranking.rename(columns={
                "mean_reward_ou": "mean reward (OU)", "mean_reward_real": "mean reward (real)",
                "rank_ou": "rank (OU)", "rank_real": "rank (real)"})),
                "The agents ranked by mean reward over the stations evaluated under both.", csv_s),
            Table(_fmt_table(extremes.rename(columns={
                "reward_ou": "mean reward (OU)", "reward_real": "mean reward (real)",
                "difference": "real − OU", "side": "side"})),
                "The stations where the surrogate is furthest from the real weather, each side "
                "(reward per hour, means over the agents evaluated under both).", csv_e)]
