"""The learning proof (reports.learning): paired differences and intervals on hand-built results."""
from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
import scipy.stats as sps

from evaluation.schema import rows_to_table
from reports.__main__ import main
from reports.learning import LearningInputError, proof_table, write_learning_proof

#: Reward per hour of each trained run (by seed) at eval seeds 0, 1, 2; initial policies and
#: baselines below. Numbers chosen so every mean and interval can be computed by hand.
TRAINED = {0: (-0.15, -0.16, -0.17), 1: (-0.14, -0.15, -0.16), 2: (-0.16, -0.17, -0.18)}
INITIAL = {0: (-0.18, -0.19, -0.20), 1: (-0.18, -0.18, -0.18), 2: (-0.19, -0.19, -0.19)}
RBC = (-0.34, -0.33, -0.35)
RANDOM = (-0.15, -0.16, -0.17)  # as good as seed 0: the interval must straddle 0


def _row(agent, algo, train_seed, eval_seed, reward, status="ok"):
    return {"key": f"{agent}-{eval_seed}", "agent": agent, "algo": algo, "train_seed": train_seed,
            "scenario_set": "phi0", "scenario": "phi0", "fidelity": "1h", "eval_seed": eval_seed,
            "episode_days": 365, "start_day": 1, "weather": "ou", "reward_aggregation": "mean",
            "steps": 8760, "reward_mean": reward, "status": status}


def _results(tmp_path):
    rows = []
    for seed in TRAINED:
        for e in range(3):
            rows.append(_row(f"vanilla-s{seed}", "vanilla", seed, e, TRAINED[seed][e]))
            rows.append(_row(f"vanilla-s{seed}-initial", "vanilla-initial", seed, e, INITIAL[seed][e]))
    for e in range(3):
        rows.append(_row("rbc", "rbc", None, e, RBC[e]))
        rows.append(_row("random", "random", None, e, RANDOM[e]))
    rows.append(_row("rbc", "rbc", None, 5, -9.0, status="failed"))  # a failed row is never used
    path = tmp_path / "episodes.parquet"
    pq.write_table(rows_to_table(rows), path)
    runs = []
    for seed in TRAINED:
        run = tmp_path / "runs" / f"vanilla-s{seed}"
        run.mkdir(parents=True)
        (run / "run.json").write_text(json.dumps({"name": f"vanilla-s{seed}", "algo": "vanilla"}))
        (run / "eval_curve.csv").write_text(
            "timesteps,episode,scenario,reward_mean\n0,0,phi0,-0.19\n26280,3,phi0,-0.17\n52560,6,phi0,-0.16\n")
        runs.append(run)
    return path, runs


def test_differences_and_intervals_match_hand_computation(tmp_path):
    import pandas as pd

    path, _ = _results(tmp_path)
    table = proof_table(pd.read_parquet(path), [f"vanilla-s{s}" for s in TRAINED])
    t = float(sps.t.ppf(0.975, 2))
    expected = {
        "vs initial": [np.mean(TRAINED[s]) - np.mean(INITIAL[s]) for s in TRAINED],  # 0.03, 0.03, 0.02
        "vs rbc": [np.mean(TRAINED[s]) - np.mean(RBC) for s in TRAINED],
        "vs random": [np.mean(TRAINED[s]) - np.mean(RANDOM) for s in TRAINED],  # 0, +0.01, -0.01
    }
    for comparison, diffs in expected.items():
        per = table[(table["comparison"] == comparison) & (table["run"] != "mean")]
        np.testing.assert_allclose(per["difference"], diffs, atol=1e-12)
        assert per["n_episodes"].tolist() == [3, 3, 3]
        mean = table[(table["comparison"] == comparison) & (table["run"] == "mean")].iloc[0]
        sem = np.std(diffs, ddof=1) / np.sqrt(3)
        assert mean["difference"] == pytest.approx(np.mean(diffs), abs=1e-12)
        assert mean["ci_low"] == pytest.approx(np.mean(diffs) - t * sem, abs=1e-12)
        assert mean["ci_high"] == pytest.approx(np.mean(diffs) + t * sem, abs=1e-12)
    verdict = table[table["run"] == "mean"].set_index("comparison")["excludes_zero"].to_dict()
    assert verdict == {"vs initial": True, "vs rbc": True, "vs random": False}


def test_cli_writes_only_its_files_and_refuses_missing_agents(tmp_path, capsys):
    path, runs = _results(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    (out / "README.md").write_text("kept")
    assert main(["learning", str(path), "--runs", *map(str, runs), "--out", str(out), "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "README.md", "learning_curve.csv", "learning_curve.png", "learning_proof.csv", "learning_proof.md"]
    assert (out / "README.md").read_text() == "kept"
    md = (out / "learning_proof.md").read_text()
    assert "| vs rbc |" in md and "| vs random |" in md and "learning_curve.png" in md
    assert (out / "learning_curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # A run without an evaluated initial policy: one line, exit 2.
    extra = tmp_path / "runs" / "vanilla-s9"
    extra.mkdir()
    (extra / "run.json").write_text(json.dumps({"name": "vanilla-s9", "algo": "vanilla"}))
    assert main(["learning", str(path), "--runs", str(extra), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "vanilla-s9" in err[0]


def test_no_shared_episode_is_an_input_error(tmp_path):
    import pandas as pd

    path, _ = _results(tmp_path)
    df = pd.read_parquet(path)
    df.loc[df["agent"] == "rbc", "eval_seed"] += 10
    with pytest.raises(LearningInputError, match="share no episode"):
        proof_table(df, ["vanilla-s0"])


def test_write_learning_proof_returns_the_table(tmp_path):
    path, runs = _results(tmp_path)
    table = write_learning_proof(path, runs, tmp_path / "o")
    assert set(table["comparison"]) == {"vs initial", "vs rbc", "vs random"}


#: Sampled actions: the trained runs a little worse than their mean, the untrained policies
#: much worse (the original's untrained agent sampled its actions).
TRAINED_STOCH = {0: (-0.17, -0.18, -0.19), 1: (-0.16, -0.17, -0.18), 2: (-0.18, -0.19, -0.20)}
INITIAL_STOCH = {0: (-0.46, -0.47, -0.48), 1: (-0.45, -0.47, -0.49), 2: (-0.47, -0.47, -0.47)}


def _results_both_modes(tmp_path):
    """The deterministic results plus sampled-action episodes of the runs and their untrained
    policies; the RBC and random only deterministic (they act the same either way)."""
    path, runs = _results(tmp_path)
    rows = pq.read_table(path).to_pylist()
    for seed in TRAINED:
        for e in range(3):
            for agent, algo, value in ((f"vanilla-s{seed}", "vanilla", TRAINED_STOCH[seed][e]),
                                       (f"vanilla-s{seed}-initial", "vanilla-initial", INITIAL_STOCH[seed][e])):
                row = _row(agent, algo, seed, e, value)
                row.update(actions="stochastic", key=f"{agent}-{e}-stochastic")
                rows.append(row)
    pq.write_table(rows_to_table(rows), path)
    return path, runs


def test_the_proof_shows_both_action_modes_paired_within_each(tmp_path):
    import pandas as pd

    from reports.learning import proof_tables

    path, runs = _results_both_modes(tmp_path)
    table = proof_tables(pd.read_parquet(path), [f"vanilla-s{s}" for s in TRAINED])
    assert list(dict.fromkeys(table["actions"])) == ["deterministic", "stochastic"]
    for actions, trained, initial in (("deterministic", TRAINED, INITIAL),
                                      ("stochastic", TRAINED_STOCH, INITIAL_STOCH)):
        mode = table[table["actions"] == actions]
        expected = {"vs initial": [np.mean(trained[s]) - np.mean(initial[s]) for s in TRAINED],
                    "vs rbc": [np.mean(trained[s]) - np.mean(RBC) for s in TRAINED],
                    "vs random": [np.mean(trained[s]) - np.mean(RANDOM) for s in TRAINED]}
        for comparison, diffs in expected.items():
            per = mode[(mode["comparison"] == comparison) & (mode["run"] != "mean")]
            np.testing.assert_allclose(per["difference"], diffs, atol=1e-12)
            assert per["n_episodes"].tolist() == [3, 3, 3]  # the baselines' deterministic episodes
    # The untrained policy's sampled actions: about -0.47 per hour, as in the original's Fig. 3.
    stoch_init = table[(table["actions"] == "stochastic") & (table["comparison"] == "vs initial")
                       & (table["run"] == "mean")].iloc[0]
    assert stoch_init["other"] == pytest.approx(np.mean([np.mean(v) for v in INITIAL_STOCH.values()]), abs=1e-12)
    out = tmp_path / "o"
    write_learning_proof(path, runs, out)
    md = (out / "learning_proof.md").read_text()
    assert "| stochastic | vs initial |" in md and "| deterministic | vs initial |" in md


def test_a_mode_in_which_not_every_untrained_policy_was_evaluated_is_left_out(tmp_path):
    import pandas as pd

    from reports.learning import proof_modes, proof_tables

    path, _ = _results_both_modes(tmp_path)
    df = pd.read_parquet(path)
    df = df[~((df["agent"] == "vanilla-s2-initial") & (df["actions"] == "stochastic"))]
    runs = [f"vanilla-s{s}" for s in TRAINED]
    assert proof_modes(df, runs) == ["deterministic"]
    assert set(proof_tables(df, runs)["actions"]) == {"deterministic"}
    with pytest.raises(LearningInputError, match="no successful episodes in one action mode"):
        proof_tables(df[~df["agent"].str.endswith("-initial")], runs)
