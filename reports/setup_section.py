"""The report's setup section: agents, scenarios, fidelities, versions, provenance, wall time."""
from __future__ import annotations

import json
from datetime import datetime
from pathlib import Path

import numpy as np
import pandas as pd

from reports.document import Bullets, Heading, Paragraph, Table
from reports.inputs import Results, manifest_agents
from reports.style import algo_label, algo_order, scenario_order
from weatherfit.fidelities import FIDELITIES

#: Longest error excerpt shown in the failures table (the CSV keeps the whole message).
ERROR_EXCERPT_CHARS = 240


def _short(x, n: int = 12) -> str:
    return "" if x in (None, "") else str(x)[:n]


def _compact(d) -> str:
    if not isinstance(d, dict) or not d:
        return ""
    return "; ".join(f"{k}={v}" for k, v in d.items())


def _code_text(code: dict) -> str:
    """A manifest's code version in words: git's describe, and which code files had changed.

    ``describe`` says ``-dirty`` also when only outputs (results, runs, reports) differ from
    the commit; ``changed_code`` (recorded since it exists) tells code changes apart.
    """
    shown = {k: v for k, v in code.items() if k != "changed_code"}
    text = _compact(shown)
    changed = code.get("changed_code")
    if isinstance(changed, list):
        text += ("; code files changed from the commit: " + ", ".join(changed) if changed else
                 "; no code file changed from the commit (only outputs, if dirty)")
    return text


def _duration(start, end) -> str | None:
    try:
        t0, t1 = datetime.fromisoformat(str(start)), datetime.fromisoformat(str(end))
    except (TypeError, ValueError):
        return None
    return f"{(t1 - t0).total_seconds() / 3600:.2f} h"


def agents_table(res: Results) -> pd.DataFrame:
    """One row per agent: algorithm, seeds, training budget, hyperparameters, provenance.

    Parameters
    ----------
    res : Results
        Loaded results.

    Returns
    -------
    DataFrame
        Display-ready columns (also written as ``tables/agents.csv``).
    """
    ep = res.episodes
    listed = manifest_agents(res.manifest)
    counts = ep.groupby(["agent", "status"]).size().unstack(fill_value=0)
    info = ep.groupby("agent").agg(algo=("algo", "first"), train_seed=("train_seed", "first"))
    order = sorted(info.index, key=lambda a: (algo_order(info["algo"]).index(info.loc[a, "algo"]),
                                              str(a)))
    rows = []
    for agent in order:
        run = res.runs.get(agent)
        rec = run.record if run else None
        m = listed.get(agent)
        ts = info.loc[agent, "train_seed"]
        rows.append({
            "agent": agent, "algorithm": algo_label(str(info.loc[agent, "algo"])),
            "train seed": "" if pd.isna(ts) else int(ts),
            "timesteps": "" if rec is None or rec.timesteps in (None, "") else rec.timesteps,
            "hyperparameters": _compact(rec.hyperparameters if rec else {}),
            "run.json sha256": _short(m.run_json_sha256 if m else None),
            "git commit": _short(rec.git_commit if rec else None),
            "versions": _compact(rec.packages if rec else {}),
            "episodes ok": int(counts.loc[agent].get("ok", 0)),
            "episodes failed": int(counts.loc[agent].get("failed", 0)),
            "run folder": "" if not run or not run.run_dir else _shown_path(run.run_dir),
            "notes": (run.problem or "") if run else "",
        })
    return pd.DataFrame(rows)


def _shown_path(folder: Path) -> str:
    """A run folder relative to the working directory when inside it, else absolute.

    A committed report then names ``runs/zoo/x``, not the checkout it was built in.
    """
    try:
        return str(folder.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(folder)


def agents_display(agents: pd.DataFrame) -> pd.DataFrame:
    """The agents table grouped by algorithm for reading (the CSV keeps one row per agent)."""
    rows = []
    for algo, g in agents.groupby("algorithm", sort=False):
        def one(col: str, g=g) -> str:
            vals = [v for v in dict.fromkeys(g[col].astype(str)) if v]
            return vals[0] if len(vals) == 1 else ("" if not vals else
                                                   f"differs per seed ({len(vals)} values)")
        seeds = [str(s) for s in g["train seed"] if str(s) != ""]
        notes = "; ".join(dict.fromkeys(n for n in g["notes"] if n))
        rows.append({"algorithm": algo, "agents": ", ".join(g["agent"]),
                     "train seeds": ", ".join(seeds) or "none (not trained)",
                     "timesteps": one("timesteps"), "hyperparameters": one("hyperparameters"),
                     "git commit": one("git commit"), "versions": one("versions"),
                     "episodes ok": int(g["episodes ok"].sum()),
                     "episodes failed": int(g["episodes failed"].sum()), "notes": notes})
    return pd.DataFrame(rows)


def _hyperparameters(rj: dict) -> dict[str, str]:
    """A run's hyperparameters as display strings (run.json ``hyperparameters`` + its budget)."""
    hp = rj.get("hyperparameters")
    out = {k: json.dumps(v) if not isinstance(v, str) else v for k, v in (hp or {}).items()} \
        if isinstance(hp, dict) else {}
    if "timesteps" in rj:
        out["timesteps (target)"] = json.dumps(rj["timesteps"])
    return out


def hyperparameter_tables(res: Results) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The trained agents' hyperparameters: those that differ between agents, and the shared ones.

    Parameters
    ----------
    res : Results
        Loaded results (run folders' run.json).

    Returns
    -------
    DataFrame
        ``parameter`` and one column per algorithm (its value; ``differs per seed: a / b``
        when its seeds disagree; empty when its runs do not record it): only the parameters
        whose value is not the same for every trained agent.
    DataFrame
        ``parameter``, ``value``: the parameters every trained agent shares, once.
    """
    per_agent = {a: _hyperparameters(r.run_json) for a, r in res.runs.items() if r.run_json}
    if not per_agent:
        return pd.DataFrame(columns=["parameter"]), pd.DataFrame(columns=["parameter", "value"])
    algo_of = {a: str(res.runs[a].run_json.get("algo", "?")) for a in per_agent}
    keys = list(dict.fromkeys(k for hp in per_agent.values() for k in hp))
    shared, differing = [], []
    algos = algo_order(set(algo_of.values()))
    for k in keys:
        values = {a: hp.get(k) for a, hp in per_agent.items()}
        distinct = set(values.values())
        if len(distinct) == 1 and None not in distinct:
            shared.append({"parameter": k, "value": next(iter(distinct))})
            continue
        row = {"parameter": k}
        for algo in algos:
            vals = list(dict.fromkeys(v for a, v in values.items() if algo_of[a] == algo))
            shown = ["(not recorded)" if v is None else v for v in vals]
            row[algo_label(algo)] = shown[0] if len(shown) == 1 else \
                "differs per seed: " + " / ".join(shown)
        differing.append(row)
    return (pd.DataFrame(differing, columns=["parameter", *[algo_label(a) for a in algos]]),
            pd.DataFrame(shared, columns=["parameter", "value"]))


def scenarios_table(res: Results) -> pd.DataFrame:
    """One row per scenario set and weather: counts, names, fidelities, seeds, episode length."""
    ep = res.episodes
    rows = []
    for (sset, weather), g in ep.groupby(["scenario_set", "weather"], sort=False):
        names = scenario_order(g["scenario"].unique())
        shown = ", ".join(names[:6]) + (f", ... ({len(names) - 6} more)" if len(names) > 6 else "")
        days = sorted({("full year" if pd.isna(d) else str(int(d))) for d in g["episode_days"]})
        starts = sorted({("from the reset seed" if pd.isna(d) else str(int(d)))
                         for d in g["start_day"]})
        fids = [f for f in FIDELITIES if f in set(g["fidelity"])]
        rows.append({"scenario set": sset, "weather": weather, "scenarios": len(names),
                     "names": shown, "fidelities": ", ".join(fids),
                     "eval seeds": ", ".join(str(s) for s in sorted(g["eval_seed"].unique())),
                     "episode days": ", ".join(days), "start day": ", ".join(starts),
                     "episodes": len(g)})
    order = {"phi0": 0, "extreme": 1, "us120": 2}
    return pd.DataFrame(rows).sort_values("scenario set", key=lambda s: s.map(order),
                                          kind="stable").reset_index(drop=True)


def provenance(res: Results) -> list[str]:
    """Where the scenarios came from.

    The manifest's file hashes checked against this checkout, and the committed dataset's
    provenance record when the hashes match.
    """
    from weatherfit.plumbing.paths import DATA_DIR
    from weatherfit.scenarios import scenario_files

    out = []
    files = res.manifest.scenario_files
    try:
        current = scenario_files()
    except (OSError, ValueError) as exc:
        current = {}
        out.append(f"Scenario files of this checkout unreadable ({exc}).")
    if isinstance(files, dict) and files:
        for name, sha in files.items():
            here = current.get(name)
            state = ("same as this checkout" if here == sha else
                     "differs from this checkout" if here else "not in this checkout")
            out.append(f"{name}: sha256 {_short(sha, 16)} ({state})")
    else:
        out.append("The manifest records no scenario-file hashes.")
    npy = next((k for k in (files or {}) if k.endswith("configurations.npy")), None)
    if npy and current.get(npy) == files[npy]:
        prov_path = DATA_DIR.parent / Path(npy).parent / "provenance.json"
        try:
            p = json.loads(prov_path.read_text())
            base = p.get("base", {})
            out.append(f"Dataset {Path(npy).parent}: {p.get('n')} stations sampled with seed "
                       f"{p.get('seed')} from {p.get('catalogue_size')} candidates "
                       f"({p.get('source')}), created {p.get('created')}; base weather "
                       f"{base.get('station')} (sha256 {_short(base.get('sha256'), 16)}).")
        except (OSError, ValueError, AttributeError) as exc:
            out.append(f"Dataset provenance {prov_path} unreadable ({exc}).")
    us = res.episodes[res.episodes["scenario_set"] == "us120"]
    if len(us):
        st = us.drop_duplicates("scenario")
        out.append(f"US configurations in these results: {len(st)} stations, latitude "
                   f"{st['latitude'].min():.1f} to {st['latitude'].max():.1f} °N, longitude "
                   f"{st['longitude'].min():.1f} to {st['longitude'].max():.1f} °E")
    return out


def failures_table(res: Results) -> pd.DataFrame:
    """Failed episodes with the error message (full in the CSV, excerpted for display)."""
    f = res.failed
    cols = ["agent", "scenario_set", "scenario", "fidelity", "eval_seed", "weather", "error",
            "err_excerpt"]
    return f[[c for c in cols if c in f.columns]].reset_index(drop=True)


def warnings_table(res: Results) -> pd.DataFrame:
    """Finished episodes whose EnergyPlus run had tolerated Severe messages (``err_excerpt``)."""
    ep = res.episodes  # every schema column is there (evaluation.load_results completes them)
    w = ep[ep["err_excerpt"].notna()]
    cols = ["agent", "scenario_set", "scenario", "fidelity", "eval_seed", "weather", "err_excerpt"]
    return w[[c for c in cols if c in w.columns]].reset_index(drop=True)


def _argv_values(argv: list, flag: str) -> str:
    """The values given to ``flag`` in an invocation's argv, space-joined ('' when absent)."""
    if flag not in argv:
        return ""
    out = []
    for a in argv[argv.index(flag) + 1:]:
        if a.startswith("--"):
            break
        out.append(a)
    return " ".join(out)


def invocations_table(invs: list) -> pd.DataFrame:
    """One row per evaluation invocation (the manifest's), in order.

    Parameters
    ----------
    invs : list of dict
        The manifest's ``invocations``.

    Returns
    -------
    DataFrame
        ``start_time``, ``wall_time_h`` (empty when stopped before its end), ``to_run``,
        ``ran``, ``ok``, ``failed``, ``scenarios``, ``fidelities``, ``seeds``, ``weather``,
        ``reward_aggregation``, ``actions``, ``episode_days``, ``code_version`` (git describe),
        ``changed_code`` (code files changed from that commit, space-separated; empty when none,
        missing when not recorded), ``agents`` (the agents given).
    """
    rows = []
    for inv in invs:
        if not isinstance(inv, dict):
            continue
        st = inv.get("settings") or {}
        argv = [str(a) for a in inv.get("argv") or []]
        wall = inv.get("wall_time_s")
        cv = inv.get("code_version")
        rows.append({
            "start_time": inv.get("start_time"),
            "wall_time_h": round(float(wall) / 3600, 3) if wall and inv.get("end_time") else None,
            "to_run": inv.get("to_run"), "ran": inv.get("ran"), "ok": inv.get("ok"),
            "failed": inv.get("failed"),
            "scenarios": _argv_values(argv, "--scenarios"),
            "fidelities": " ".join(st.get("fidelities") or []),
            "seeds": " ".join(str(x) for x in st.get("seeds") or []),
            "weather": st.get("weather", "ou"),
            "reward_aggregation": st.get("reward_aggregation", "mean"),
            "actions": st.get("actions", "deterministic"),
            "episode_days": st.get("episode_days"),
            "code_version": cv.get("describe") if isinstance(cv, dict) else None,
            "changed_code": (" ".join(cv["changed_code"]) if isinstance(cv, dict)
                             and isinstance(cv.get("changed_code"), list) else None),
            "agents": _argv_values(argv, "--agents")})
    out = pd.DataFrame(rows, columns=[
        "start_time", "wall_time_h", "to_run", "ran", "ok", "failed", "scenarios", "fidelities",
        "seeds", "weather", "reward_aggregation", "actions", "episode_days", "code_version",
        "changed_code", "agents"])
    for col in ("to_run", "ran", "ok", "failed"):  # counts, empty for a stopped invocation
        out[col] = pd.to_numeric(out[col]).astype("Int64")
    return out


def _invocation_versions(inv_df: pd.DataFrame) -> str:
    """The code versions the invocations ran ('' when none recorded one).

    Read from :func:`invocations_table` (recorded per invocation since manifests carry it).
    """
    seen = list(dict.fromkeys(inv_df["code_version"].dropna().astype(str)))
    missing = int(inv_df["code_version"].isna().sum())
    if not seen:
        return ""
    text = f"; the invocations ran {', '.join(seen)}"
    return text + (f" ({missing} earlier invocation(s) did not record theirs)" if missing else "")


def section(res: Results, reference: str, reference_note: str | None,
            write_table, n_initial: int = 0) -> list:
    """Blocks of the setup section; ``write_table(name, df)`` stores CSVs and returns the path.

    ``n_initial`` episodes of untrained policies were set apart for the learning proof.
    """
    man = res.manifest
    ep = res.episodes
    blocks: list = [Heading("Setup")]
    code = man.code_version
    code_s = _code_text(code) if isinstance(code, dict) else (str(code) if code else
                                                               "not recorded")
    start, end = man.start_time, man.end_time
    dur = _duration(start, end)
    wall = float(np.nansum(ep["wall_time_s"])) / 3600
    man_wall = man.wall_time_s
    invs = man.invocations if isinstance(man.invocations, list) else []
    # A killed invocation (a session's end) never writes its end time or wall time.
    stopped = sum(1 for i in invs if isinstance(i, dict) and not i.get("end_time"))
    inv_df = invocations_table(invs)
    facts = [
        f"Results folder: {res.path}",
        f"Episodes: {len(ep)} ({int((ep['status'] == 'ok').sum())} finished, "
        f"{len(res.failed)} failed)"
        + (f", plus {n_initial} of untrained policies (the learning proof)" if n_initial else "")
        + f"; agents: {ep['agent'].nunique()}; "
        f"algorithms: {', '.join(algo_label(a) for a in algo_order(ep['algo'].unique()))}",
        f"Reference agent for the US-120 figures: {algo_label(reference)}"
        + (f" ({reference_note})" if reference_note else ""),
        f"Code version (the last invocation's): {code_s}{_invocation_versions(inv_df)}",
        f"Evaluation started {start or 'n/a'}, ended {end or 'n/a'}"
        + (f" (elapsed {dur})" if dur else "")
        + (f"; wall time of the {len(invs) - stopped} invocation(s) that ended "
           f"{float(man_wall) / 3600:.2f} h"
           + (f"; {stopped} more were stopped before their end and recorded none" if stopped else "")
           if isinstance(man_wall, (int, float)) else "")
        + f"; summed episode wall time {wall:.2f} h (over parallel workers)",
    ]
    if man.python:
        facts.append(f"Python {man.python} (evaluation)")
    if res.manifest_problem:
        facts.append(f"Manifest: {res.manifest_problem} (setup details that live there are "
                     "missing)")
    blocks.append(Bullets(facts))
    blocks.append(Heading("Agents", 3))
    agents = agents_table(res)
    blocks.append(Table(agents_display(agents).drop(columns=["hyperparameters"]),
                        "One row per algorithm; versions and commit come from each run's "
                        "run.json. The full table (one row per agent, with every hyperparameter, "
                        "run folders and the manifest's run.json hashes) is the CSV.",
                        write_table("agents", agents)))
    differing, shared = hyperparameter_tables(res)
    if len(differing) or len(shared):
        blocks.append(Heading("Hyperparameters", 3))
        blocks.append(Table(differing, "The hyperparameters that differ between the trained "
                            "agents (from each run's run.json), one column per algorithm."
                            if len(differing) else "No hyperparameter differs between the "
                            "trained agents.", write_table("hyperparameters_differing", differing)))
        blocks.append(Table(shared, "The hyperparameters every trained agent shares, once "
                            "(recorded by every run, used or not by its curriculum).",
                            write_table("hyperparameters_shared", shared), max_rows=80))
    blocks.append(Heading("Scenarios, fidelities and episodes", 3))
    scen = scenarios_table(res)
    blocks.append(Table(scen, "", write_table("scenarios", scen)))
    if len(inv_df):
        shown = inv_df[inv_df["to_run"].fillna(0) > 0].drop(columns=["agents"])
        blocks.append(Table(shown, "The evaluation's invocations that had episodes to run, in "
                            "order, with their settings (ran/ok/failed are empty for one stopped "
                            "before its end; it resumed in a later one). The CSV also has the "
                            "invocations that found everything done and each one's agents.",
                            write_table("invocations", inv_df), max_rows=80))
    else:
        settings = man.settings
        if isinstance(settings, dict) and settings:
            blocks.append(Paragraph("Evaluation settings (manifest): " + "; ".join(
                f"{k}={json.dumps(v) if not isinstance(v, str) else v}"
                for k, v in settings.items())))
    blocks.append(Heading("Dataset provenance", 3))
    blocks.append(Bullets(provenance(res)))
    return blocks


def _excerpted(df: pd.DataFrame) -> pd.DataFrame:
    shown = df.copy()
    for col in ("error", "err_excerpt"):
        if col in shown.columns:
            shown[col] = shown[col].map(
                lambda e: "" if e is None or pd.isna(e) else (
                    str(e)[:ERROR_EXCERPT_CHARS]
                    + ("…" if len(str(e)) > ERROR_EXCERPT_CHARS else "")))
    return shown


def failures_section(res: Results, write_table) -> list:
    """Blocks listing failed episodes and finished ones with EnergyPlus warnings (empty when neither)."""
    blocks: list = []
    f = failures_table(res)
    if not f.empty:
        blocks += [Heading("Failed episodes"),
                   Paragraph(f"{len(f)} episode(s) failed and are left out of every statistic; pairs "
                             "that lose a member are dropped. Rerun them with the same "
                             "python -m evaluation run command plus --retry-failed."),
                   Table(_excerpted(f), "", write_table("failures", f), max_rows=50)]
    w = warnings_table(res)
    if not w.empty:
        blocks += [Heading("Episodes with EnergyPlus warnings"),
                   Paragraph(f"{len(w)} finished episode(s) on {w['scenario'].nunique()} environment(s) "
                             "ran with Severe messages that do not fail a run "
                             "(training.env.simulation.TOLERATED_SEVERE: the warm-up reached its cap "
                             "with every zone temperature converged, a load peak still changing); "
                             "they count in every statistic like the others."),
                   Table(_excerpted(w), "", write_table("energyplus_warnings", w), max_rows=50)]
    return blocks
