"""reports.curve_comparison: two groups of runs' curves, point by point, and its CLI."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from reports.__main__ import main
from reports.curve_comparison import (CurveInputError, comparison_markdown, curve_comparison,
                                      progress_comparison)

ROOT = Path(__file__).resolve().parents[1]


def _run(tmp: Path, name: str, curve: dict[int, float], progress: dict[int, float] | None = None) -> Path:
    run = tmp / name
    run.mkdir()
    pd.DataFrame({"timesteps": list(curve), "episode": [t // 8760 for t in curve], "scenario": "phi0",
                  "reward_mean": list(curve.values())}).to_csv(run / "eval_curve.csv", index=False)
    if progress is not None:
        pd.DataFrame({"time/total_timesteps": list(progress), "train/approx_kl": list(progress.values()),
                      "rollout/ep_rew_mean": [-1.0] * len(progress)}).to_csv(run / "progress.csv", index=False)
    return run


PAPER = "runs/learning-lean/paper-building"
COMMITTED = {  # committed comparison -> (reference runs, candidate runs, max_timesteps), as its README says
    "runs/learning-lean/curve_vs_sb3.csv": ([f"runs/learning/vanilla-s{s}" for s in range(3)],
                                            [f"runs/learning-lean/vanilla-s{s}" for s in range(3)], None),
    f"{PAPER}/curve_vs_sb3.csv": ([f"{PAPER}/sb3-s{s}" for s in range(3)],
                                  [f"{PAPER}/lean-s0", "runs/zoo-v3/vanilla-s1", "runs/zoo-v3/vanilla-s2"], 262800),
}


@pytest.mark.parametrize("csv", list(COMMITTED))
def test_committed_lean_comparison_is_what_the_code_computes(csv):
    """The committed comparisons are this module's output on the committed runs."""
    ref, cand, cap = COMMITTED[csv]
    committed = pd.read_csv(ROOT / csv)
    table = curve_comparison([ROOT / r for r in ref], [ROOT / c for c in cand], ("sb3", "lean"),
                             max_timesteps=cap)
    assert list(committed.columns) == list(table.columns)
    for col in committed.columns:
        if committed[col].dtype == bool:
            assert (committed[col] == table[col]).all(), col
        else:
            np.testing.assert_allclose(table[col].to_numpy(float), committed[col].to_numpy(float),
                                       rtol=1e-12, atol=1e-15, err_msg=col)


def test_ranges_counts_and_interval(tmp_path):
    ref = [_run(tmp_path, f"r{i}", {0: -1.0, 10: v, 20: -0.5}) for i, v in enumerate([-0.9, -0.8, -0.7])]
    cand = [_run(tmp_path, f"c{i}", {0: -1.0, 10: v}) for i, v in enumerate([-0.85, -0.6, -0.75])]
    table = curve_comparison(ref, cand, ("a", "b"))
    assert table["timesteps"].tolist() == [0, 10]  # 20: the candidate never evaluated it
    row = table.set_index("timesteps").loc[10]
    assert (row["a_min"], row["a_max"], row["n_a"], row["n_b"]) == (-0.9, -0.7, 3, 3)
    assert row["b_seeds_in_a_range"] == 2          # -0.6 is above the reference's max
    assert bool(row["b_mean_in_a_range"])          # mean -0.7333 lies inside [-0.9, -0.7]
    expected = sps.ttest_ind([-0.85, -0.6, -0.75], [-0.9, -0.8, -0.7]).confidence_interval(0.95)
    assert row["diff"] == pytest.approx(np.mean([-0.85, -0.6, -0.75]) - (-0.8))
    assert (row["diff_lo"], row["diff_hi"]) == pytest.approx((expected.low, expected.high))
    # Identical curves: no spread, interval degenerate at 0.
    assert table.set_index("timesteps").loc[0, ["diff", "diff_lo", "diff_hi"]].tolist() == [0, 0, 0]
    # One run on a side: a difference but no interval; the cap drops later points.
    one = curve_comparison(ref, cand[:1], ("a", "b"), max_timesteps=5)
    assert one["timesteps"].tolist() == [0] and np.isnan(one["diff_lo"].iloc[0])
    assert "| 10 | -0.9000 | -0.8000 | -0.7000 |" in comparison_markdown(table, ("a", "b"))


def test_progress_comparison_is_tidy(tmp_path):
    a = [_run(tmp_path, f"a{i}", {0: -1.0}, {100: 0.01 * (i + 1), 200: 0.02}) for i in range(2)]
    b = [_run(tmp_path, "b0", {0: -1.0}, {100: 0.05})]
    out = progress_comparison({"a": a, "b": b}, statistics=("train/approx_kl",), max_timesteps=150)
    assert out.columns.tolist() == ["statistic", "timesteps", "group", "n_runs", "min", "mean", "max"]
    assert out[["group", "n_runs"]].values.tolist() == [["a", 2], ["b", 1]]
    assert out.loc[0, ["min", "mean", "max"]].tolist() == pytest.approx([0.01, 0.015, 0.02])


def test_bad_inputs_are_one_line_exit_2(tmp_path, capsys):
    ok = _run(tmp_path, "ok", {0: -1.0})
    other = _run(tmp_path, "other", {5: -1.0})
    with pytest.raises(CurveInputError, match="share no step count"):
        curve_comparison([ok], [other])
    with pytest.raises(CurveInputError, match="scenario 'extreme'"):
        curve_comparison([ok], [ok], scenario="extreme")
    out = tmp_path / "c.csv"
    assert main(["curves", "--reference", str(tmp_path / "missing"), "--candidate", str(ok),
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "missing/eval_curve.csv" in err and not out.exists()
    assert main(["curves", "--reference", str(ok), "--candidate", str(ok), "--labels", "x", "x",
                 "--out", str(out)]) == 2
    assert "both groups are called 'x'" in capsys.readouterr().err
    assert main(["curves", "--reference", str(ok), "--candidate", str(ok), "--labels", "a", "b",
                 "--out", str(out), "--quiet"]) == 0
    assert pd.read_csv(out)["n_a"].tolist() == [1] and capsys.readouterr().out == ""
