"""Slow: a report from a tiny real evaluation (real EnergyPlus episodes via the harness).

Skipped with a reason until the evaluation harness (issue 6) provides
``python -m evaluation run``; the lead enables it by merging the evaluation branch.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from reports import claims
from reports.build import build_report

ROOT = Path(__file__).resolve().parents[1]


def _harness_available() -> bool:
    try:
        r = subprocess.run([sys.executable, "-m", "evaluation", "run", "--help"], cwd=ROOT,
                           capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return r.returncode == 0


@pytest.mark.slow
@pytest.mark.timeout(2400)
@pytest.mark.energyplus
def test_report_from_a_tiny_real_evaluation(tmp_path):
    if not _harness_available():
        pytest.skip("`python -m evaluation run` does not exist yet (issue 6 not merged): "
                    "no real results to build a report from")
    results = tmp_path / "results" / "tiny"
    run = subprocess.run(
        [sys.executable, "-m", "evaluation", "run", "--agents", "rbc", "random",
         "--scenarios", "phi0", "extreme", "--fidelity", "1h", "15min", "--seeds", "0",
         # a fixed start day: with the start drawn from the seed (here in July) EnergyPlus's
         # warm-up currently diverges for 2-day episodes (reported to the environment owner)
         "--episode-days", "2", "--start-day", "10", "--workers", "2", "--out", str(results)],
        cwd=ROOT, capture_output=True, text=True, timeout=1800)
    assert run.returncode == 0, "the evaluation failed:\n" + run.stderr[-3000:]
    rep = build_report(results, tmp_path / "report", quiet=True)
    episodes = pd.read_parquet(results / "episodes.parquet")
    assert set(episodes["algo"]) == {"rbc", "random"}
    out = rep.out_dir
    assert (out / "index.html").is_file() and (out / "report.md").is_file()
    assert (out / "figures" / "per_scenario_rewards.png").is_file()
    assert (out / "figures" / "sim2real_drop.png").is_file()
    assert (out / "figures" / "energy_comfort.png").is_file()
    assert (out / "figures" / "violation_days.png").is_file()
    t = rep.claims.set_index("key")
    # only the untrained baselines ran: every ActivePLR claim is stated as not measurable
    assert t.loc["plr_vs_rbc_phi0", "verdict"] == claims.NOT_MEASURABLE
    per = pd.read_csv(out / "tables" / "per_scenario_rewards.csv")
    ok = episodes[(episodes["status"] == "ok") & (episodes["fidelity"] == "1h")]
    rbc_phi0 = ok[(ok["algo"] == "rbc") & (ok["scenario"] == "phi0")]["reward_mean"].mean()
    row = per[(per["algo"] == "rbc") & (per["scenario"] == "phi0") & (per["fidelity"] == "1h")]
    assert row["mean"].iloc[0] == pytest.approx(rbc_phi0)
