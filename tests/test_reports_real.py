"""Slow: a report from a small real evaluation (real EnergyPlus episodes via the harness):
both baselines, phi0 and the five extremes, both fidelities, 2-day episodes. The default run
has a 1-day, two-scenario version (tests/test_essentials_smoke.py)."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from reports import claims
from reports.build import build_report

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
@pytest.mark.timeout(2400)
@pytest.mark.energyplus
def test_report_from_a_tiny_real_evaluation(tmp_path):
    results = tmp_path / "results" / "tiny"
    run = subprocess.run(
        [sys.executable, "-m", "evaluation", "run", "--agents", "rbc", "random",
         "--scenarios", "phi0", "extreme", "--fidelity", "1h", "15min", "--seeds", "0",
         # a fixed start day: with the start drawn from the seed (here in July) EnergyPlus's
         # warm-up currently diverges for 2-day episodes (reported to the environment owner)
         "--episode-days", "2", "--start-day", "10", "--workers", "2", "--out", str(results)],
        cwd=ROOT, capture_output=True, text=True, timeout=1800,
        env={**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])})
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
