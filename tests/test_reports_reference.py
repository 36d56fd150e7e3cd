"""The original code's offline results: the restricted unpickler, ``python -m reports
reference`` on a small repository built here and on the real mirror, the committed CSV's
numbers, and the claims table's columns about it."""
from __future__ import annotations

import os
import pickle
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import legacy_pickles as lp
from reports import claims, legacy_pickle, original_claims, reference
from reports.__main__ import main
from test_reports_stats import episodes

#: A git mirror of the original repository (as ``fetch`` leaves it); ``$ORIGINAL_MIRROR`` overrides.
MIRROR = Path(os.environ.get("ORIGINAL_MIRROR", "/work/.mirror/Demosthen+ActiveRL/repo"))


# -- the restricted unpickler ---------------------------------------------------------

def test_refuses_a_pickle_that_reduces_to_os_system(monkeypatch):
    calls = []
    monkeypatch.setattr(os, "system", lambda cmd: calls.append(cmd) or 0)
    hostile = lp.dumps(lp.Reduce(lp.Global("os", "system"), ("echo pwned",)))
    with pytest.raises(legacy_pickle.RefusedGlobal, match=r"refused global os\.system"):
        legacy_pickle.loads(hostile)
    assert calls == []


@pytest.mark.parametrize("module, name", [("builtins", "eval"), ("subprocess", "Popen"),
                                          ("pandas.io.pickle", "read_pickle"),
                                          ("numpy", "load"), ("functools", "reduce")])
def test_the_allowlist_is_exact_not_a_package_prefix(module, name):
    hostile = lp.dumps(lp.Reduce(lp.Global(module, name), ("x",)))
    with pytest.raises(legacy_pickle.RefusedGlobal, match=f"{module}.{name}"):
        legacy_pickle.loads(hostile)


def test_a_refused_global_hidden_inside_a_dataframe_is_refused():
    # The hostile call sits where a DataFrame's state would be, after allowed globals.
    node = lp.Build(lp.NewObj(lp.Global("pandas.core.frame", "DataFrame"), ()),
                    {"_mgr": lp.Reduce(lp.Global("posix", "system"), ("true",))})
    with pytest.raises(legacy_pickle.RefusedGlobal, match="posix.system"):
        legacy_pickle.loads(lp.dumps(node))


def test_reads_a_pandas_15_dataframe_exactly():
    rew = [-0.398382123456789, -1.25, 0.1 + 0.2]
    df, bad = legacy_pickle.loads(lp.per_run_file(rew))
    assert bad == []
    assert list(df.columns) == ["rew", "x", "y", "idx"]
    assert df["rew"].tolist() == rew  # bit for bit
    assert df["idx"].tolist() == [0, 1, 2] and df["idx"].dtype == np.int64


def test_not_a_pickle_is_an_unpickling_error():
    with pytest.raises(pickle.UnpicklingError):
        legacy_pickle.loads(b"not a pickle at all")


# -- the command on a small repository ------------------------------------------------

def _git(repo: Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True,
                          text=True, env={**os.environ, "GIT_AUTHOR_NAME": "t",
                                          "GIT_AUTHOR_EMAIL": "t@t.invalid",
                                          "GIT_COMMITTER_NAME": "t",
                                          "GIT_COMMITTER_EMAIL": "t@t.invalid"}).stdout


def _blocks(base: float, n_runs: int, n_rep: int, n_env: int = 6) -> list[list[float]]:
    return [[base - 0.01 * r - 0.001 * k - 0.1 * e for e in range(n_env)]
            for r in range(n_runs) for k in range(n_rep)]


def _make_repo(root: Path, extra: dict[str, bytes] | None = None) -> Path:
    """A git repository shaped like the original's, with a few result pickles."""
    repo = root / "ActiveRL"
    cmp_dir = repo / "checkpoints" / "comparisons"
    cmp_dir.mkdir(parents=True)
    tags = {"results_vanilla": _blocks(-0.40, 2, 2), "results_plr": _blocks(-0.37, 2, 2),
            "results_rbc": _blocks(-0.50, 1, 2)}
    files = {"extreme_1_117_results.pkl": lp.results_file(tags, 6),
             "1_117_active_vs_rbc.pkl": lp.results_file(
                 {"median_activerl": [[-0.3 - 0.001 * i for i in range(120)]],
                  "median_rbc": [[-0.4 - 0.001 * i for i in range(120)]]}, 120)}
    # per-run caches naming the vanilla runs (ids and repeats) of the results file
    for r, run in enumerate(("aaaa1111", "bbbb2222")):
        for k in range(2):
            files[f"extreme_1_117__{run}_{k}.pkl"] = lp.per_run_file(tags["results_vanilla"][2 * r + k])
    files.update(extra or {})
    for name, data in files.items():
        (cmp_dir / name).write_bytes(data)
    (repo / "README.md").write_text("original\n")
    _git(repo.parent, "init", "-q", repo.name)
    _git(repo, "add", "-A")
    _git(repo, "commit", "-q", "-m", "results")
    return repo


def test_command_writes_the_tidy_table_and_reruns_byte_for_byte(tmp_path, capsys):
    repo = _make_repo(tmp_path)
    out = tmp_path / "ref" / "original_results.csv"
    assert main(["reference", "--from", str(repo), "--out", str(out)]) == 0
    assert "rows from 2 result files" in capsys.readouterr().out
    df = pd.read_csv(out, dtype={"run_id": str})
    assert tuple(df.columns) == reference.CSV_COLUMNS
    commit = _git(repo, "rev-parse", "HEAD").strip()
    assert set(df["commit"]) == {commit}
    hand = df[df["source_file"] == "extreme_1_117_results.pkl"]
    assert len(hand) == (4 + 4 + 2) * 6
    assert set(hand["agent"]) == {"vanilla", "rplr", "rbc"}  # the one mapping
    assert hand.loc[hand["environment"] == 0, "scenario"].unique().tolist() == ["phi0"]
    v = hand[(hand["agent"] == "vanilla") & (hand["environment"] == 0)]
    assert v["run_id"].tolist() == ["aaaa1111", "aaaa1111", "bbbb2222", "bbbb2222"]
    assert v["seed"].tolist() == [0, 0, 1, 1] and v["repeat"].tolist() == [0, 1, 0, 1]
    assert v["reward"].tolist() == [b[0] for b in _blocks(-0.40, 2, 2)]  # bit for bit
    # the other tags of the file share its --num_repeats (2): RPLR's blocks get ordinals too
    p = hand[(hand["agent"] == "rplr") & (hand["environment"] == 0)]
    assert p["seed"].tolist() == [0, 0, 1, 1] and p["run_id"].isna().all()
    us = df[df["source_file"] == "1_117_active_vs_rbc.pkl"]
    assert set(us["variant"]) == {"us120-median-runs"} and len(us) == 240
    assert us["scenario"].iloc[0] == "us120_000"
    prov = (out.parent / reference.PROVENANCE_NAME).read_text()
    assert commit in prov and "extreme_1_117__aaaa1111_0.pkl" in prov  # every pickle hashed
    before = out.read_bytes(), (out.parent / reference.PROVENANCE_NAME).read_bytes()
    assert main(["reference", "--from", str(repo), "--out", str(out), "--quiet"]) == 0
    assert (out.read_bytes(), (out.parent / reference.PROVENANCE_NAME).read_bytes()) == before
    # a bare mirror of the same repository gives the same bytes
    bare = tmp_path / "mirror.git"
    subprocess.run(["git", "clone", "-q", "--bare", str(repo), str(bare)], check=True)
    out2 = tmp_path / "ref2" / "original_results.csv"
    assert main(["reference", "--from", str(bare), "--out", str(out2), "--quiet"]) == 0
    assert out2.read_bytes() == before[0]


def test_a_hostile_pickle_in_the_repository_stops_the_command_and_writes_nothing(tmp_path, capsys):
    hostile = lp.dumps(lp.Reduce(lp.Global("os", "system"), ("echo pwned",)))
    repo = _make_repo(tmp_path, {"extreme_1_117_results_experiment.pkl": hostile})
    out = tmp_path / "ref" / "original_results.csv"
    out.parent.mkdir()
    out.write_text("earlier\n")
    assert main(["reference", "--from", str(repo), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "extreme_1_117_results_experiment.pkl" in err and "os.system" in err
    assert out.read_text() == "earlier\n"  # the earlier table is untouched


@pytest.mark.parametrize("make, needle", [
    (lambda tmp: tmp / "absent", "no such directory"),
    (lambda tmp: tmp, "not a git repository"),
])
def test_bad_mirror_is_one_line_exit_2(tmp_path, capsys, make, needle):
    assert main(["reference", "--from", str(make(tmp_path)), "--out",
                 str(tmp_path / "x.csv")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err


def test_a_repository_without_result_pickles_is_refused(tmp_path, capsys):
    repo = tmp_path / "other"
    repo.mkdir()
    (repo / "a.txt").write_text("x\n")
    _git(tmp_path, "init", "-q", "other")
    _git(repo, "add", "-A")
    _git(repo, "commit", "-q", "-m", "x")
    assert main(["reference", "--from", str(repo), "--out", str(tmp_path / "x.csv")]) == 2
    assert "no checkpoints/comparisons/*.pkl" in capsys.readouterr().err


def test_a_damaged_pickle_is_named(tmp_path, capsys):
    repo = _make_repo(tmp_path, {"extreme_4_117_results.pkl": b"\x80\x04garbage"})
    assert main(["reference", "--from", str(repo), "--out", str(tmp_path / "x.csv")]) == 2
    assert "extreme_4_117_results.pkl: not a readable result pickle" in capsys.readouterr().err


def test_variants_are_named_from_the_file_names():
    assert reference.variant_of("extreme_1_117_results.pkl").name == "handcrafted"
    assert reference.variant_of("extreme_4_117_results.pkl").fidelity == "15min"
    assert reference.variant_of("extreme_2_117_results.pkl").fidelity == "30min"
    assert reference.variant_of("extreme_1_117_results_actrepeat_experiment.pkl").name == \
        "handcrafted-actrepeat"
    assert reference.variant_of("1_117_active_vs_vanilla.pkl").scenario_set == "us120"
    assert reference.variant_of("extreme_1_117__08oybtx0_0.pkl") is None  # a per-run cache
    assert reference.project_agent("results_random_reset") == "dr"
    assert reference.project_agent("median_plr") == "rplr"
    assert reference.project_agent("wahpfea5") == "wahpfea5"


# -- the committed reference ----------------------------------------------------------

def test_committed_reference_reproduces_the_issues_phi0_means():
    ref = reference.load_reference()
    assert ref is not None, "data/reference/original_results.csv is committed"
    phi0 = ref[(ref["source_file"] == "extreme_1_117_results.pkl") & (ref["environment"] == 0)]
    means = phi0.groupby("agent")["reward"].mean().round(4).to_dict()
    assert means == {"vanilla": -0.3956, "activeplr": -0.3858, "activerl": -0.3843,
                     "rplr": -0.3685, "dr": -0.3659, "rbc": -0.4987, "random": -0.5324}
    assert phi0.groupby("agent").size().eq(15).all()  # 5 runs x 3 repeats each
    assert phi0["run_id"].notna().all()


@pytest.mark.original_mirror
def test_regenerating_from_the_mirror_is_byte_for_byte(tmp_path):
    # Deselected by default (`make test-original` runs it): CI has no mirror, and there a skip
    # would fail the run. Asked for explicitly, a missing mirror is a failure, not a skip.
    assert MIRROR.is_dir(), (f"no mirror of the original repository at {MIRROR}: fetch "
                             "Demosthen/ActiveRL, or set ORIGINAL_MIRROR to its git directory")
    out = tmp_path / "original_results.csv"
    assert main(["reference", "--from", str(MIRROR), "--out", str(out), "--quiet"]) == 0
    assert out.read_bytes() == reference.REFERENCE_CSV.read_bytes()
    import json
    mine = json.loads((tmp_path / reference.PROVENANCE_NAME).read_text())
    committed = json.loads((reference.REFERENCE_CSV.parent / reference.PROVENANCE_NAME).read_text())
    assert mine["sha256"] == committed["sha256"] and mine["commit"] == committed["commit"]


# -- the claims table's columns ------------------------------------------------------

def _claim(key: str) -> claims.Claim:
    (c,) = [c for c in claims.PAPER_CLAIMS if c.key == key]
    return c


def _ref_rows(agent: str, file: str, by_seed: dict[int, float], scenario: str = "phi0",
              fidelity: str = "1h", tag: str | None = None) -> list[dict]:
    return [{"variant": "handcrafted", "source_file": file, "original_tag": tag or agent,
             "agent": agent, "scenario_set": "handcrafted", "environment": 0,
             "scenario": scenario, "fidelity": fidelity, "checkpoint_step": 117, "block": s,
             "seed": s, "run_id": "", "repeat": 0, "reward": r, "commit": "c" * 40}
            for s, r in by_seed.items()]


def _ours(a: dict[int, float], b: dict[int, float], algo_a="activeplr", algo_b="vanilla"):
    return episodes([{"algo": algo_a, "train_seed": s, "reward_mean": r} for s, r in a.items()]
                    + [{"algo": algo_b, "train_seed": s, "reward_mean": r} for s, r in b.items()])


def test_original_column_is_the_papers_measure_on_the_reference_and_judges_this_run():
    f = original_claims.PRIMARY_FILES["handcrafted/1h"]
    ref = pd.DataFrame(_ref_rows("activeplr", f, {0: -0.39, 1: -0.38, 2: -0.37})
                       + _ref_rows("vanilla", f, {0: -0.40, 1: -0.40, 2: -0.40}))
    ref["seed"] = ref["seed"].astype("Int64")
    # this run: ActivePLR 9 % better than vanilla (the paper's value), tight over seeds
    ours = _ours({0: -0.364, 1: -0.3641, 2: -0.3639}, {0: -0.4, 1: -0.4, 2: -0.4})
    row = claims.evaluate_claims(ours, claims=(_claim("plr_vs_vanilla_phi0"),),
                                 reference=ref).iloc[0]
    assert row["original_value"] == pytest.approx(100 * (-0.38 + 0.40) / 0.40)  # +5 %
    assert f in row["original"] and "+5.0 %" in row["original"]
    assert row["original_ci_low"] < 5.0 < row["original_ci_high"]
    assert row["verdict"] == claims.HOLDS  # against the paper's +9 %
    # against the original's +5 %: this run's tight +9 % excludes it, on the same side of 0
    assert row["original_verdict"] == claims.DIRECTION_ONLY
    assert "larger than the original's +5.0 %" in row["original_explanation"]


def test_original_verdict_holds_when_this_run_matches_the_original():
    f = original_claims.PRIMARY_FILES["handcrafted/1h"]
    ref = pd.DataFrame(_ref_rows("activeplr", f, {0: -0.39, 1: -0.39})
                       + _ref_rows("vanilla", f, {0: -0.40, 1: -0.40}))
    ours = _ours({0: -0.389, 1: -0.391, 2: -0.390}, {0: -0.4, 1: -0.4, 2: -0.4})
    row = claims.evaluate_claims(ours, claims=(_claim("plr_vs_vanilla_phi0"),),
                                 reference=ref).iloc[0]
    assert row["original_value"] == pytest.approx(2.5)
    assert row["original_verdict"] == claims.HOLDS


def test_dr_and_rplr_claims_also_show_the_later_runs():
    f, alt = original_claims.PRIMARY_FILES["handcrafted/1h"], original_claims.ALTERNATE_1H
    ref = pd.DataFrame(_ref_rows("vanilla", f, {0: -0.40, 1: -0.40})
                       + _ref_rows("dr", f, {0: -0.38, 1: -0.38})
                       + _ref_rows("vanilla", alt, {0: -0.40, 1: -0.40})
                       + _ref_rows("dr", alt, {0: -0.44, 1: -0.44}))
    ours = _ours({0: -0.40, 1: -0.41}, {0: -0.44, 1: -0.43}, "vanilla", "dr")
    row = claims.evaluate_claims(ours, claims=(_claim("vanilla_vs_dr_phi0"),),
                                 reference=ref).iloc[0]
    assert row["original_value"] == pytest.approx(100 * (-0.40 + 0.38) / 0.38)
    assert f"later DR and RPLR runs ({alt}): +9.1 %" in row["original"]


def test_original_column_says_why_when_it_cannot_be_computed():
    ours = _ours({0: -0.39, 1: -0.38}, {0: -0.4, 1: -0.4})
    f = original_claims.PRIMARY_FILES["handcrafted/1h"]
    ref = pd.DataFrame(_ref_rows("vanilla", f, {0: -0.4, 1: -0.41}))
    t = claims.evaluate_claims(ours, claims=(_claim("plr_vs_vanilla_phi0"),
                                             _claim("plr_days_vs_vanilla")),
                               reference=ref).set_index("key")
    assert t.loc["plr_vs_vanilla_phi0", "original"].startswith("n/a: No rewards of ActivePLR")
    assert t.loc["plr_vs_vanilla_phi0", "original_verdict"] == claims.NOT_MEASURABLE
    assert "comfort-violation days were not saved" in t.loc["plr_days_vs_vanilla", "original"]
    absent = claims.evaluate_claims(ours, claims=(_claim("plr_vs_vanilla_phi0"),),
                                    reference=None).iloc[0]
    assert "original_results.csv is absent" in absent["original"]


def test_us120_the_originals_way_takes_the_median_runs():
    recs = []
    for i in range(5):
        scen = f"USA_X{i}"
        for s, off in enumerate((0.00, 0.02, 0.04)):  # run s1 is the median ActiveRL run
            recs.append({"algo": "activerl", "train_seed": s, "scenario": scen,
                         "scenario_set": "us120", "reward_mean": -0.30 - off - 0.01 * i})
        recs.append({"algo": "rbc", "train_seed": None, "scenario": scen,
                     "scenario_set": "us120", "reward_mean": -0.40 - 0.01 * i})
    ok = episodes(recs)
    assert original_claims.median_runs(ok, "activerl")["agent"].unique().tolist() == ["activerl_s1"]
    est = original_claims.median_run_estimate(ok, "activerl", "rbc")
    per_cfg = [100 * ((-0.32 - 0.01 * i) - (-0.40 - 0.01 * i)) / (0.40 + 0.01 * i)
               for i in range(5)]
    assert est.value == pytest.approx(float(np.median(per_cfg)))
    row = claims.evaluate_claims(ok, claims=(_claim("us120_activerl_vs_rbc"),)).iloc[0]
    assert row["median_runs_value"] == pytest.approx(est.value)
    assert "activerl_s1" in row["median_runs"] and row["median_runs_verdict"] in claims.VERDICTS


def test_wins_all_counts_the_originals_median_runs_and_names_missing_baselines():
    rows = []
    for b, base in (("vanilla", -0.35), ("rbc", -0.44)):
        f = original_claims.PRIMARY_FILES[f"us120/{b}"]
        for i in range(120):
            a = -0.33 if i != 7 or b != "rbc" else -0.45  # one loss against the RBC
            for agent, r in (("activerl", a), (b, base)):
                rows.append({"variant": "us120-median-runs", "source_file": f,
                             "original_tag": f"median_{agent}", "agent": agent,
                             "scenario_set": "us120", "environment": i,
                             "scenario": f"us120_{i:03d}", "fidelity": "1h",
                             "checkpoint_step": 117, "block": 0, "seed": 0, "run_id": "",
                             "repeat": 0, "reward": r, "commit": "c" * 40})
    ref = pd.DataFrame(rows)
    ours = _ours({0: -0.39}, {0: -0.4}, "activerl", "vanilla")
    row = claims.evaluate_claims(ours, claims=(_claim("us120_activerl_wins_all"),),
                                 reference=ref).iloc[0]
    assert row["original_value"] == 119
    assert row["original"].startswith("119 of 120")
    assert "without DR, RPLR, Random" in row["original_explanation"]
