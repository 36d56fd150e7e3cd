"""Build reports from synthetic results with the real schema and check what they contain."""
from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from reports import claims
from reports.build import build_report
from reports.document import Figure
from reports.inputs import ReportInputError
from reports.style import ALGO_COLOURS, algo_label
from synthetic_results import make_synthetic_results

ROOT = Path(__file__).resolve().parents[1]
EXPECTED_FIGURES = {"training_curves", "per_scenario_rewards", "sim2real_drop",
                    "us120_improvement", "us120_map", "energy_comfort", "violation_days",
                    "violation_time", "ascent_diagnostics", "ou_vs_real"}


def test_folder_layout(full_report):
    out = full_report.out_dir
    assert (out / "index.html").is_file() and (out / "report.md").is_file()
    pngs = {p.stem for p in (out / "figures").glob("*.png")}
    assert pngs == EXPECTED_FIGURES
    csvs = {p.stem for p in (out / "tables").glob("*.csv")}
    assert {"claims", "agents", "scenarios", "failures", "training_curves",
            "per_scenario_rewards", "sim2real_drop", "us120_improvement", "us120_summary",
            "energy_comfort", "violation_days", "violation_time", "ou_vs_real",
            "ou_vs_real_summary", "ou_vs_real_extremes", "training_milestones", "ascent_diagnostics",
            "hyperparameters_differing", "hyperparameters_shared", "training_curves_per_run"} <= csvs
    assert not list(out.parent.glob(".report.tmp-*")), "staging folder left behind"
    for link in full_report.document.links():
        assert (out / link).is_file(), link


def test_every_png_opens_and_is_not_flat(full_report):
    for p in (full_report.out_dir / "figures").glob("*.png"):
        with Image.open(p) as im:
            im.verify()
        with Image.open(p) as im:
            arr = np.asarray(im.convert("RGB"), dtype=float)
        assert arr.shape[0] > 200 and arr.shape[1] > 300, p.name
        assert arr.std() > 10, f"{p.name} is (nearly) a single colour"
        rgb = arr.astype(np.int64).reshape(-1, 3) @ np.array([1 << 16, 1 << 8, 1])
        assert len(np.unique(rgb)) > 50, p.name


def _csv_of_figures(report, index: int = 0) -> dict[str, pd.DataFrame]:
    out = {}
    for b in report.document.blocks:
        if isinstance(b, Figure) and len(b.csv) > index:
            out[Path(b.png).stem] = pd.read_csv(report.out_dir / b.csv[index])
    return out


def _row(df: pd.DataFrame, keys: dict) -> pd.DataFrame:
    m = np.ones(len(df), bool)
    for k, v in keys.items():
        m &= df[k].astype(str).to_numpy() == v
    return df[m]


def test_every_figure_draws_exactly_its_csv(full_report):
    """The numbers on each figure's artists equal the rows of the CSV linked beside it."""
    csvs = _csv_of_figures(full_report)
    assert set(csvs) == EXPECTED_FIGURES
    per_run = _csv_of_figures(full_report, 1)["training_curves"]  # each seed's own curve
    assert set(per_run["agent"]) and (per_run.groupby("agent")["algo"].nunique() == 1).all()
    drawn = full_report.drawn
    for name, df in csvs.items():
        arts = drawn[name]
        assert arts, f"{name}: nothing drawn"
        n_checked = 0
        for a in arts:
            k = a["keys"]
            if name == "training_curves" and "milestone" in k:
                # a milestone line: drawn only when the curves reach it, at its timestep
                assert a["x"][0] == int(k["milestone"]) <= df["timesteps"].max()
                n_checked += 1
                continue
            if name == "training_curves" and "agent" in k:
                r = _row(per_run, k).sort_values("timesteps")
                assert len(r) >= 2, k
                np.testing.assert_allclose(a["x"], r["timesteps"])
                np.testing.assert_allclose(a["y"], r["reward"])
                n_checked += 1
                continue
            if name in ("training_curves", "ascent_diagnostics"):
                r = _row(df, k).sort_values("timesteps")
                np.testing.assert_allclose(a["x"], r["timesteps"])
                np.testing.assert_allclose(a["y"], r["mean"])
            elif name in ("per_scenario_rewards", "violation_days", "violation_time"):
                r = _row(df, k)
                assert len(r) == 1, (name, k)
                assert a["height"] == pytest.approx(r["mean"].iloc[0], rel=1e-12)
            elif name == "sim2real_drop":
                r = _row(df, {"algo": k["algo"]})
                col = "drop_mean" if k["panel"] == "drop" else f"reward_{k['fidelity']}_mean"
                assert a["height"] == pytest.approx(r[col].iloc[0], rel=1e-12)
            elif name == "us120_improvement":
                r = _row(df, k).sort_values("scenario")
                np.testing.assert_allclose(a["offsets"][:, 1], r["improvement_pct"])
            elif name == "us120_map":
                r = _row(df, k).sort_values("scenario")
                np.testing.assert_allclose(a["offsets"], r[["longitude", "latitude"]])
                np.testing.assert_allclose(a["array"], r["improvement_pct"])
            elif name == "energy_comfort":
                r = _row(df, k).sort_values("scenario")
                xy = (np.column_stack([a["x"], a["y"]]) if a["kind"] == "line"
                      else a["offsets"])
                np.testing.assert_allclose(xy, r[["energy_kwh_mean", "violation_days_mean"]])
            elif name == "ou_vs_real":
                r = _row(df, k).sort_values("scenario")
                np.testing.assert_allclose(a["offsets"], r[["reward_ou", "reward_real"]])
            n_checked += 1
        assert n_checked == len(arts)
    seeds_drawn = {(a["keys"]["panel"], a["keys"]["agent"]) for a in drawn["training_curves"] if "agent" in a["keys"]}
    assert seeds_drawn == set(zip(per_run["panel"], per_run["agent"].astype(str), strict=True))
    # and nothing in the bar tables was left undrawn
    for name in ("per_scenario_rewards", "violation_days", "violation_time"):
        assert len([a for a in drawn[name] if a["kind"] == "bar"]) == len(csvs[name])
    # the synthetic curves reach 300,000 steps: the 250 k milestone is marked, 500 k and 1 M not
    marked = {a["keys"]["milestone"] for a in drawn["training_curves"] if "milestone" in a["keys"]}
    assert marked == {"250000"}
    assert sum(len(a["offsets"]) for a in drawn["us120_map"]) == len(csvs["us120_map"])


def test_one_colour_per_agent_across_figures(full_report):
    seen: dict[str, set] = {}
    for arts in full_report.drawn.values():
        for a in arts:
            algo = a["keys"].get("algo") or a["keys"].get("baseline")
            if algo and a.get("colour"):
                seen.setdefault(algo, set()).add(a["colour"])
    assert set(seen) == set(ALGO_COLOURS)
    for algo, colours in seen.items():
        assert colours == {ALGO_COLOURS[algo].lower()}, (algo, colours)
    assert len({next(iter(c)) for c in seen.values()}) == len(seen)  # all distinct


def test_claims_table_is_complete_and_plain(full_report):
    t = full_report.claims
    assert list(t["key"]) == [c.key for c in claims.PAPER_CLAIMS]
    measured = t[t["verdict"] != claims.NOT_MEASURABLE]
    assert len(measured) == len(t)  # the synthetic run has every agent and scenario set
    assert measured["value"].notna().all()
    # intervals bracket the value for the interval claims (all but the wins count)
    iv = measured[measured["key"] != "us120_activerl_wins_all"]
    assert len(iv) == len(t) - 1 and iv["ci_low"].notna().all()
    assert (iv["ci_low"] <= iv["value"]).all() and (iv["value"] <= iv["ci_high"]).all()
    # each claim's own row of the markdown table carries its verdict, measurement and reason
    md = (full_report.out_dir / "report.md").read_text()
    rows = {line.split(" | ")[0].lstrip("| "): line for line in md.splitlines()
            if line.startswith("| ")}
    for r in t.itertuples():
        line = rows[r.claim]
        assert f"| **{r.verdict}** |" in line and r.measured in line, r.key
        assert r.explanation[:25] in line, r.key
    # and the summary sentence counts them right
    (summary,) = re.findall(r"Verdicts: ([^.]+)\.", md)
    stated = {v: int(n) for n, v in (part.split(" ", 1) for part in summary.split(", "))}
    assert stated == t["verdict"].value_counts().to_dict()


def test_markdown_links_and_anchors_resolve(full_report):
    out = full_report.out_dir
    md = (out / "report.md").read_text()
    links = re.findall(r"\]\(([^)]+)\)", md)
    assert links
    from reports.document import slug
    anchors = {"#" + slug(h) for h in re.findall(r"^#{2,} (.+)$", md, flags=re.M)}
    for link in links:
        assert not re.match(r"[a-z]+://", link), f"external link {link}"
        if link.startswith("#"):
            assert link in anchors, link
        else:
            assert (out / link).resolve().is_relative_to(out.resolve())
            assert (out / link).is_file(), link
    assert "![" in md


def test_html_is_self_contained(full_report):
    html = (full_report.out_dir / "index.html").read_text()
    assert "<script" not in html.lower()
    for attr in re.findall(r'(?:src|href)="([^"]+)"', html):
        assert not re.match(r"[a-z]+:", attr), f"non-local reference {attr}"
    assert "cdn" not in html.lower()


def test_setup_section_carries_run_metadata(full_report):
    agents = pd.read_csv(full_report.out_dir / "tables" / "agents.csv")
    row = agents[agents["agent"] == "activeplr_s1"].iloc[0]
    assert row["timesteps"] == 300000
    assert "learning_rate=5e-05" in row["hyperparameters"]
    assert len(str(row["run.json sha256"])) == 12
    failures = pd.read_csv(full_report.out_dir / "tables" / "failures.csv")
    assert len(failures) == 3 and failures["error"].str.contains("EnergyPlusError").all()
    html = (full_report.out_dir / "index.html").read_text()
    assert "fedcba9876543210" in html  # code version from the manifest
    assert "2025-01-01T06:30:00+00:00" in html  # end time


def test_partial_results_build_with_not_measurable_sections(tmp_path):
    """No us120, one fidelity, no run folders, no ActivePLR: the report says so plainly."""
    res = make_synthetic_results(tmp_path, n_stations=0, algos=("vanilla", "dr", "rbc"),
                                 fidelities=("1h",), n_failed=0)
    for run in (tmp_path / "runs").iterdir():
        (run / "eval_curve.csv").unlink()
    rep = build_report(res, tmp_path / "out", quiet=True)
    assert rep.reference == "dr"  # fallback when ActivePLR is absent, stated in the setup
    html = (rep.out_dir / "index.html").read_text()
    assert "ActivePLR is absent from this run" in html
    assert "Not available: no run folder with an eval_curve.csv" in html
    assert "Not measurable: needs the handcrafted environments at both" in html
    assert "Not available: no finished us120 episodes" in html
    t = rep.claims.set_index("key")
    assert t.loc["plr_vs_vanilla_phi0", "verdict"] == claims.NOT_MEASURABLE
    assert t.loc["dr_vs_rbc_phi0", "verdict"] != claims.NOT_MEASURABLE
    assert "Not available: no run folder has a levels.csv with ascent diagnostics" in html
    assert "Not available: needs US-120 episodes at 1 h under both the OU surrogate" in html
    assert {p.stem for p in (rep.out_dir / "figures").glob("*.png")} == {
        "per_scenario_rewards", "energy_comfort", "violation_days", "violation_time"}


def test_episodes_with_tolerated_energyplus_messages_are_listed_and_counted(tmp_path):
    res = make_synthetic_results(tmp_path, n_stations=4, n_failed=0, fidelities=("1h",), algos=("vanilla", "rbc"))
    df = pd.read_parquet(res / "episodes.parquet")
    station = sorted(df.loc[df["scenario_set"] == "us120", "scenario"].unique())[0]
    hit = df["scenario"] == station
    df["err_excerpt"] = df["err_excerpt"].astype(object)
    df.loc[hit, "err_excerpt"] = "   ** Severe  ** CheckWarmupConvergence: Loads Initialization, Zone=\"SPACE1-1\""
    df.to_parquet(res / "episodes.parquet", index=False)
    rep = build_report(res, tmp_path / "out", quiet=True)
    warned = pd.read_csv(rep.out_dir / "tables" / "energyplus_warnings.csv")
    assert len(warned) == hit.sum() > 0 and set(warned["scenario"]) == {station}
    html = (rep.out_dir / "index.html").read_text()
    assert f"{hit.sum()} finished episode(s) on 1 environment(s) ran with Severe messages" in html
    assert "Failed episodes" not in html
    assert station in set(pd.read_csv(rep.out_dir / "tables" / "us120_improvement.csv")["scenario"])


def test_reference_may_be_one_agent(tmp_path):
    res = make_synthetic_results(tmp_path, n_stations=4, n_failed=0, fidelities=("1h",),
                                 algos=("vanilla", "activeplr", "rbc"))
    rep = build_report(res, tmp_path / "out", reference="activeplr_s1", quiet=True)
    per = pd.read_csv(rep.out_dir / "tables" / "us120_improvement.csv")
    assert set(per["baseline"]) == {"vanilla", "rbc"}  # its own algorithm is not a baseline
    assert per.groupby("baseline").size().to_dict() == {"rbc": 4, "vanilla": 4}
    assert "Improvement of activeplr_s1" in (rep.out_dir / "index.html").read_text()


def test_rebuild_replaces_and_refuses_foreign_folders(tmp_path):
    res = make_synthetic_results(tmp_path, n_stations=0, n_failed=0, algos=("vanilla", "rbc"),
                                 fidelities=("1h",))
    out = tmp_path / "out"
    build_report(res, out, quiet=True)
    first = (out / "index.html").stat().st_mtime_ns
    assert (out / ".weatherfit-folder.json").is_file()
    assert oct((out / "figures").stat().st_mode & 0o777) != oct(0o700)  # not mkdtemp's private mode
    build_report(res, out, quiet=True)  # our own report: replaced
    assert (out / "index.html").stat().st_mtime_ns >= first
    # A file the user put beside the report is never deleted: refused, unless --force.
    (out / "stale.txt").write_text("old")
    with pytest.raises(ReportInputError, match="'stale.txt'.*did not write"):
        build_report(res, out, quiet=True)
    assert (out / "stale.txt").read_text() == "old" and (out / "index.html").is_file()
    build_report(res, out, quiet=True, force=True)
    assert not (out / "stale.txt").exists()
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    (foreign / "index.html").write_text("<p>my own page</p>")  # a report's name is not enough
    with pytest.raises(ReportInputError, match="did not write"):
        build_report(res, foreign, quiet=True)
    assert (foreign / "notes.txt").read_text() == "keep me"
    assert (foreign / "index.html").read_text() == "<p>my own page</p>"
    assert not list(tmp_path.glob(".mine.tmp-*"))


def _run_cli(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "reports", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=300,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})


def test_cli_builds_and_reports_bad_input(tmp_path):
    res = make_synthetic_results(tmp_path, n_stations=3, n_failed=1, fidelities=("1h",),
                                 algos=("vanilla", "activerl", "activeplr", "rbc"))
    ok = _run_cli("build", str(res), "--out", str(tmp_path / "out"), "--quiet",
                  "--reference-agent", "activerl")
    assert ok.returncode == 0, ok.stderr
    assert ok.stdout == "" and "%|" not in ok.stderr  # --quiet: no output, no progress bar
    assert "Improvement of ActiveRL" in (tmp_path / "out" / "index.html").read_text()
    bad = _run_cli("build", str(res), "--out", str(tmp_path / "o2"), "--reference-agent", "ppo")
    assert bad.returncode == 2
    assert "--reference-agent 'ppo' is not in the results" in bad.stderr
    assert "activeplr" in bad.stderr
    missing = _run_cli("build", str(tmp_path / "nope"), "--out", str(tmp_path / "o3"))
    assert missing.returncode == 2 and "results folder not found" in missing.stderr


@pytest.mark.parametrize("mutate,message", [
    (lambda df: df.drop(columns=["comfort_violation_days"]),
     "column 'comfort_violation_days' is empty for 64 finished episode(s)"),
    (lambda df: df.assign(fidelity="30min"), "column 'fidelity' has value(s) ['30min']"),
    (lambda df: df.assign(actions="greedy"), "column 'actions' has value(s) ['greedy']"),
    (lambda df: df.assign(reward_aggregation="max"),
     "column 'reward_aggregation' has value(s) ['max']"),
    (lambda df: pd.concat([df, df.iloc[:1]]), "appears 2 times"),
    (lambda df: df.assign(reward_mean=np.nan), "column 'reward_mean' is empty for"),
    (lambda df: df.assign(train_seed=df["train_seed"].astype("float") + 0.5),
     "column 'train_seed' must hold integers"),
])
def test_bad_episodes_are_named(tmp_path, mutate, message):
    res = make_synthetic_results(tmp_path, n_stations=2, n_failed=0,
                                 algos=("vanilla", "rbc"), fidelities=("1h",))
    path = res / "episodes.parquet"
    mutate(pd.read_parquet(path)).to_parquet(path, index=False)
    with pytest.raises(ReportInputError) as err:
        build_report(res, tmp_path / "out", quiet=True)
    assert message in str(err.value)
    assert str(path) in str(err.value)


def test_bad_manifest_and_run_json_are_reported_not_fatal(tmp_path):
    res = make_synthetic_results(tmp_path, n_stations=2, n_failed=0,
                                 algos=("vanilla", "rbc"), fidelities=("1h",))
    (tmp_path / "runs" / "vanilla_s0" / "run.json").write_text("{not json")
    manifest = json.loads((res / "manifest.json").read_text())
    rep = build_report(res, tmp_path / "out", quiet=True)
    agents = pd.read_csv(rep.out_dir / "tables" / "agents.csv").set_index("agent")
    assert "run.json: not valid JSON" in agents.loc["vanilla_s0", "notes"]
    (res / "manifest.json").write_text("[1, 2")
    rep = build_report(res, tmp_path / "out", quiet=True)
    assert "manifest.json: not valid JSON" in (rep.out_dir / "index.html").read_text()
    assert manifest["agents"]  # the fixture did have agents before we broke it


def test_run_folders_are_found_from_another_checkout(tmp_path, monkeypatch):
    """A manifest's absolute run paths from another machine resolve by their trailing parts."""
    res = make_synthetic_results(tmp_path, n_stations=2, n_failed=0,
                                 algos=("vanilla", "rbc"), fidelities=("1h",))
    manifest = json.loads((res / "manifest.json").read_text())
    for entry in manifest["agents"].values():
        if entry["path"]:
            entry["path"] = "/elsewhere/checkout/" + str(Path(entry["path"]).relative_to(tmp_path))
    (res / "manifest.json").write_text(json.dumps(manifest))
    monkeypatch.chdir(tmp_path)
    rep = build_report(res, tmp_path / "out", quiet=True)
    agents = pd.read_csv(rep.out_dir / "tables" / "agents.csv").set_index("agent")
    notes = agents.loc["vanilla_s0", "notes"]
    assert not isinstance(notes, str) or "not found" not in notes
    # and a folder that exists nowhere is still reported as missing
    manifest["agents"]["vanilla_s0"]["path"] = "/elsewhere/checkout/runs/no-such-run"
    (res / "manifest.json").write_text(json.dumps(manifest))
    rep = build_report(res, tmp_path / "out", quiet=True)
    agents = pd.read_csv(rep.out_dir / "tables" / "agents.csv").set_index("agent")
    assert "not found" in agents.loc["vanilla_s0", "notes"]


def test_a_run_folder_that_moved_is_found_by_its_run_json_hash(tmp_path, monkeypatch):
    """runs/zoo-v2/x committed as runs/zoo/x: the manifest's path names neither checkout."""
    res = make_synthetic_results(tmp_path, n_stations=2, n_failed=0,
                                 algos=("vanilla", "rbc"), fidelities=("1h",))
    manifest = json.loads((res / "manifest.json").read_text())
    manifest["agents"]["vanilla_s0"]["path"] = "/elsewhere/checkout/runs/zoo-v2/vanilla_s0"
    (res / "manifest.json").write_text(json.dumps(manifest))
    (tmp_path / "runs" / "zoo").mkdir()
    (tmp_path / "runs" / "vanilla_s0").rename(tmp_path / "runs" / "zoo" / "vanilla_s0")
    monkeypatch.chdir(tmp_path)
    rep = build_report(res, tmp_path / "out", quiet=True)
    agents = pd.read_csv(rep.out_dir / "tables" / "agents.csv").set_index("agent")
    assert agents.loc["vanilla_s0", "run folder"] == str(Path("runs", "zoo", "vanilla_s0"))
    assert pd.isna(agents.loc["vanilla_s0", "notes"])
    # A folder of that name with another run.json (the run trained on after its evaluation)
    # is still the one folder of that name: used, with a note that it is not the one evaluated.
    rj = tmp_path / "runs" / "zoo" / "vanilla_s0" / "run.json"
    rj.write_text(rj.read_text().replace('"seed": 0', '"seed": 7'))
    assert '"seed": 7' in rj.read_text()
    rep = build_report(res, tmp_path / "out", quiet=True)
    agents = pd.read_csv(rep.out_dir / "tables" / "agents.csv").set_index("agent")
    assert agents.loc["vanilla_s0", "run folder"] == str(Path("runs", "zoo", "vanilla_s0"))
    assert "not the run.json evaluated" in agents.loc["vanilla_s0", "notes"]
    # Two folders of that name, neither the one evaluated: which is meant is unknown.
    (tmp_path / "runs" / "other").mkdir()
    shutil.copytree(tmp_path / "runs" / "zoo" / "vanilla_s0", tmp_path / "runs" / "other" / "vanilla_s0")
    rep = build_report(res, tmp_path / "out", quiet=True)
    agents = pd.read_csv(rep.out_dir / "tables" / "agents.csv").set_index("agent")
    assert "run folder /elsewhere/checkout/runs/zoo-v2/vanilla_s0 not found" in agents.loc["vanilla_s0", "notes"]


def test_a_labelled_variant_is_shown_as_its_algorithm_with_the_label():
    assert algo_label("activerl") == "ActiveRL"
    assert algo_label("activerl-gamma0.005") == "ActiveRL (gamma0.005)"
    assert algo_label("vanilla-lr5e-4") == "Vanilla RL (lr5e-4)"
    # Names that are not a variant of one of the paper's algorithms stay as they are.
    assert algo_label("mystery-x") == "mystery-x" and algo_label("rbc2") == "rbc2"


def test_the_synthetic_report_says_the_learning_proof_needs_the_untrained_policies(full_report):
    md = (full_report.out_dir / "report.md").read_text()
    section = md.split("## Learning proof", 1)[1].split("\n## ", 1)[0]
    assert "Not available: no full-year episodes of the runs' untrained policies" in section
    assert not (full_report.out_dir / "tables" / "learning_proof.csv").exists()


def test_the_learning_proof_section_matches_the_committed_proof_and_stays_in_its_section(tmp_path):
    """results/learning holds RUN/initial episodes: the report's proof is the proof CLI's, and
    the untrained policies appear in no other table."""
    repo = Path(__file__).resolve().parents[1]
    rep = build_report(repo / "results" / "learning", tmp_path / "out", quiet=True)
    proof = pd.read_csv(rep.out_dir / "tables" / "learning_proof.csv")
    committed = pd.read_csv(repo / "runs" / "learning" / "learning_proof.csv")
    assert set(proof["algo"]) == {"vanilla"}
    cols = ["comparison", "run", "value", "other", "difference", "ci_low", "ci_high"]
    got = proof[cols].sort_values(["comparison", "run"]).reset_index(drop=True)
    want = committed[cols].sort_values(["comparison", "run"]).reset_index(drop=True)
    pd.testing.assert_frame_equal(got, want, check_dtype=False)
    assert proof.loc[proof["run"] == "mean", "excludes_zero"].all()
    md = (rep.out_dir / "report.md").read_text()
    assert "Learned (beats its untrained policy, the RBC and random, each 95 % interval above 0): Vanilla RL." in md
    for table in (rep.out_dir / "tables").glob("*.csv"):
        if table.name != "learning_proof.csv":
            assert "-initial" not in table.read_text(), table.name


def test_untrained_policies_are_set_apart_by_name_whatever_their_algo():
    """A labelled run's untrained policy was once reported as algo <algo>-initial-<label>."""
    from reports.inputs import load_results, split_initial_policies

    res = load_results(Path(__file__).resolve().parents[1] / "results" / "learning")
    old = res.episodes["agent"] == "vanilla-s0-initial"
    assert old.sum() == 3
    res.episodes.loc[old, "algo"] = "vanilla-initial-probe"
    rest, initial = split_initial_policies(res)
    assert sorted(initial["agent"].unique()) == [f"vanilla-s{s}-initial" for s in range(3)]
    assert not rest.episodes["agent"].str.endswith("-initial").any()
    assert set(rest.runs) == {"vanilla-s0", "vanilla-s1", "vanilla-s2"}


def test_the_learning_proof_shows_the_untrained_policies_sampled_actions_too(tmp_path):
    """With RUN/initial also evaluated with --actions stochastic (make evaluate-zoo, step 3) the
    proof has a row block per action mode; the RBC and random pair from their one mode."""
    import shutil

    import pyarrow.parquet as pq

    from evaluation.schema import rows_to_table
    from evaluation.store import episode_key

    repo = Path(__file__).resolve().parents[1]
    results = tmp_path / "learning"
    shutil.copytree(repo / "results" / "learning", results)
    rows = pq.read_table(results / "episodes.parquet").to_pylist()
    sampled = []
    for row in rows:
        if row["train_seed"] is None or row["status"] != "ok":
            continue
        # The sampled untrained policy far below its mean (the original's Fig. 3 starts near -0.47).
        row = {**row, "actions": "stochastic",
               "reward_mean": row["reward_mean"] - (0.25 if row["agent"].endswith("-initial") else 0.01)}
        sampled.append({**row, "key": episode_key(row)})
    pq.write_table(rows_to_table(rows + sampled), results / "episodes.parquet")
    rep = build_report(results, tmp_path / "out", quiet=True)
    proof = pd.read_csv(rep.out_dir / "tables" / "learning_proof.csv")
    assert list(dict.fromkeys(proof["actions"])) == ["deterministic", "stochastic"]
    means = proof[proof["run"] == "mean"].set_index(["actions", "comparison"])
    det, sto = means.loc[("deterministic", "vs initial")], means.loc[("stochastic", "vs initial")]
    assert sto["other"] == pytest.approx(det["other"] - 0.25, abs=1e-9)
    assert sto["difference"] == pytest.approx(det["difference"] + 0.24, abs=1e-9)
    # The baselines' (deterministic) episodes pair with the sampled ones.
    rbc = means.xs("vs rbc", level="comparison")["other"]
    assert rbc["stochastic"] == pytest.approx(rbc["deterministic"])
    md = (rep.out_dir / "report.md").read_text().split("## Learning proof", 1)[1].split("\n## ", 1)[0]
    assert "Learned (beats its untrained policy, the RBC and random, each 95 % interval above 0): Vanilla RL." in md
    assert "With sampled actions (as the original's untrained agent acted), learned: Vanilla RL." in md
    assert "stochastic" in md and "deterministic" in md
