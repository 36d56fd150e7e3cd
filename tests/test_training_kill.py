"""SIGKILL ``python -m training train`` between checkpoints, resume, and get the uninterrupted
run's files byte for byte (real EnergyPlus, ActivePLR with a 2-level PLR buffer so that replays
happen on both sides of the kill), under the lean arithmetic (the default) and the sb3 one (the
runs made before it)."""
from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from process_helpers import repo_env as _env
from training.runs.checkpoint import latest_checkpoint
from training.runs.run_files import read_json

pytestmark = [pytest.mark.energyplus, pytest.mark.timeout(900)]

# Six 1-day episodes, training-curve evaluations at episodes 0, 4, 6, checkpoints at 3 and 6:
# the kill lands after episode 5, when the evaluation at 4 is written but not checkpointed.
ARGS = ["--algo", "activeplr", "--n-plr", "2", "--timesteps", str(6 * 24), "--seed", "3", "--n-envs", "1",
        "--episode-days", "1", "--eval-every", "4", "--checkpoint-every", "3", "--quiet"]
KILL_AT_ROWS = 5
COMPARED = ["levels.csv", "eval_curve.csv", "checkpoints/latest/policy.pt",
            "checkpoints/latest/optimizer.pt", "checkpoints/latest/torch_rng.pt"]


def _train(out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "training", "train", *ARGS, "--out", str(out), *extra],
                            env=_env(), cwd=out.parent, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def _rows(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.parametrize("arithmetic", ["lean", "sb3"])
def test_sigkill_between_checkpoints_then_resume_is_bit_for_bit(tmp_path, arithmetic):
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    extra = [] if arithmetic == "lean" else ["--arithmetic", arithmetic]  # lean: the default
    ref = _train(whole, *extra)  # the uninterrupted run, alongside
    proc = _train(killed, *extra)
    deadline = time.monotonic() + 600
    while proc.poll() is None and time.monotonic() < deadline:
        if len(_rows(killed / "levels.csv")) >= KILL_AT_ROWS:
            break
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL, "the run ended before it could be killed"

    # Killed between checkpoints, with written work the resume must throw away and redo.
    ckpt = latest_checkpoint(killed)
    assert ckpt is not None
    state = read_json(ckpt / "state.json")
    assert state["episodes"] == 3, "not killed between the checkpoints at 3 and 6"
    n_levels, n_curve = len(_rows(killed / "levels.csv")), len(_rows(killed / "eval_curve.csv"))
    assert n_levels > state["csv_rows"]["levels.csv"] == 3
    assert n_curve > state["csv_rows"]["eval_curve.csv"]
    assert read_json(killed / "run.json")["status"] == "running"  # no chance to say otherwise

    res = subprocess.run([sys.executable, "-m", "training", "train", "--resume", "--out", str(killed),
                          "--quiet"], env=_env(), cwd=tmp_path, capture_output=True, text=True,
                         timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    out, err = ref.communicate(timeout=600)
    assert ref.returncode == 0, err[-3000:]

    for name in COMPARED:
        assert (killed / name).read_bytes() == (whole / name).read_bytes(), name
    info = read_json(killed / "run.json")
    assert info["status"] == "complete" and info["episodes"] == 6
    # the resume read the arithmetic from run.json (no flag was passed to it)
    assert info["config"]["arithmetic"] == info["hyperparameters"]["arithmetic"] == arithmetic
    levels = _rows(whole / "levels.csv")
    assert [int(r["episode"]) for r in levels] == list(range(6))
    # replays on both sides of the kill, and the curve at every evaluation point
    assert {r["source"] for r in levels[:3]} >= {"ascent", "replay"}
    assert "replay" in {r["source"] for r in levels[3:]}
    curve = _rows(whole / "eval_curve.csv")
    assert sorted({int(r["episode"]) for r in curve}) == [0, 4, 6]
