"""The training sweep: one run per (algo, seed), resumed and extended by rerunning it."""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import pytest

from training.runs.sweep import on_cpu, plan, sweep

ARGS = ["--episode-days", "1", "--n-envs", "1", "--eval-every", "0", "--checkpoint-every", "1"]


def _run_json(path):
    return json.loads((path / "run.json").read_text())


def test_plan_names_and_rejects_unknown(tmp_path):
    runs = plan(["vanilla", "dr"], [0, 2], tmp_path)
    assert [r.name for r in runs] == ["vanilla-s0", "vanilla-s2", "dr-s0", "dr-s2"]
    with pytest.raises(ValueError, match="unknown algorithms"):
        plan(["ppo"], [0], tmp_path)
    # A labelled variant (an ablation) gets its own run names.
    assert [r.name for r in plan(["activerl"], [1], tmp_path, "gamma0.005")] == ["activerl-gamma0.005-s1"]
    with pytest.raises(ValueError, match="--label"):
        plan(["activerl"], [1], tmp_path, "gamma-0.005")


def test_labelled_run_records_its_label_and_evaluates_as_its_own_algorithm(tmp_path):
    from evaluation.agents import resolve_agent

    out = tmp_path / "zoo"
    table = sweep(["vanilla"], [0], 24, out, train_args=ARGS, workers=1, quiet=True, label="probe")
    assert table["run"].tolist() == [str(out / "vanilla-probe-s0")] and table["status"].tolist() == ["complete"]
    info = _run_json(out / "vanilla-probe-s0")
    assert (info["algo"], info["config"]["label"], info["name"]) == ("vanilla", "probe", "vanilla-probe-s0")
    spec = resolve_agent(str(out / "vanilla-probe-s0"))
    assert (spec.name, spec.algo) == ("vanilla-probe-s0", "vanilla-probe")
    # Its untrained policy is the variant's, suffix last like every other untrained policy.
    init = resolve_agent(str(out / "vanilla-probe-s0" / "initial"))
    assert (init.name, init.algo) == ("vanilla-probe-s0-initial", "vanilla-probe-initial")
    from training.runs.sweep import sweep_status

    st = sweep_status(out).set_index("run").loc["vanilla-probe-s0"]
    assert (st["algo"], st["label"], st["status"], st["episodes"], st["timesteps"]) == \
        ("vanilla", "probe", "complete", 1, 24)
    assert st["wall_time_s"] > 0 and st["phi0_first"] != st["phi0_first"]  # no curve: NaN (eval off)


def test_status_gates_a_milestone_on_every_runs_steps(tmp_path, capsys):
    from training.cli import main

    out = tmp_path / "zoo"
    sweep(["vanilla"], [0], 24, out, train_args=ARGS, workers=1, quiet=True)
    assert main(["status", str(out), "--require-timesteps", "24"]) == 0
    capsys.readouterr()
    assert main(["status", str(out), "--require-timesteps", "25"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "1 of 1 runs have fewer than 25 steps: vanilla-s0 (24)" in err[0]


def test_status_counts_a_stopped_runs_checkpoint_not_its_stale_record(tmp_path, capsys):
    # A sweep stopped mid-run leaves run.json as the process' start wrote it ("running", the
    # counts it started from) and the latest checkpoint with the steps really trained.
    from training.cli import main
    from training.runs.run_folder import RunFolder
    from training.runs.sweep import sweep_status

    out = tmp_path / "zoo"
    sweep(["vanilla"], [0], 48, out, train_args=ARGS, workers=1, quiet=True)
    run = RunFolder(out / "vanilla-s0")
    rec = run.record()
    assert rec.status == "complete" and run.checkpoint_progress().num_timesteps == 48
    data = json.loads(run.run_json.read_text())
    data.update(status="running", num_timesteps=24, episodes=1)
    run.run_json.write_text(json.dumps(data))
    assert run.resumable()
    st = sweep_status(out).set_index("run").loc["vanilla-s0"]
    assert (st["status"], st["episodes"], st["timesteps"]) == ("running", 2, 48)
    assert main(["status", str(out), "--require-timesteps", "48"]) == 0
    capsys.readouterr()
    # A checkpoint whose state.json is not one: one line naming the file, the row unreadable.
    state = run.latest_checkpoint() / "state.json"
    state.write_text('{"num_timesteps": "many"}')
    assert main(["status", str(out)]) == 1
    captured = capsys.readouterr()
    assert len(captured.err.strip().splitlines()) == 1 and str(state) in captured.err
    assert "unreadable" in captured.out
    # Without any checkpoint the record's counts are all there is.
    import shutil

    shutil.rmtree(run.checkpoints)
    assert not run.resumable()
    assert sweep_status(out).set_index("run").loc["vanilla-s0", "timesteps"] == 24


def test_sweep_runs_skips_and_extends(tmp_path):
    out = tmp_path / "zoo"
    table = sweep(["vanilla", "rplr"], [0], 24, out, train_args=ARGS, workers=2, quiet=True)
    assert list(table["status"]) == ["complete", "complete"] and (table["rc"] == 0).all()
    assert list(table["episodes"]) == [1, 1]
    first = (out / "vanilla-s0" / "model.zip").stat().st_mtime_ns
    if len(os.sched_getaffinity(0)) >= 2:  # the two parallel runs went to two different CPUs
        on = [re.findall(r"\[sweep\] on CPU (\d+)", (out / name / "train.log").read_text())
              for name in ("vanilla-s0", "rplr-s0")]
        assert len(on[0]) == len(on[1]) == 1 and on[0] != on[1]
    # Rerun: nothing to do, nothing touched.
    again = sweep(["vanilla", "rplr"], [0], 24, out, train_args=ARGS, workers=2, quiet=True)
    assert (again["wall_s"] == 0).all()
    assert (out / "vanilla-s0" / "model.zip").stat().st_mtime_ns == first
    # A larger budget resumes the runs from their checkpoints instead of starting over.
    more = sweep(["vanilla"], [0], 48, out, train_args=ARGS, workers=1, quiet=True)
    assert more["status"].tolist() == ["complete"] and more["episodes"].tolist() == [2]
    log = (out / "vanilla-s0" / "train.log").read_text()
    assert log.count("--resume") == 1
    levels = (out / "vanilla-s0" / "levels.csv").read_text().strip().splitlines()
    assert len(levels) == 1 + 2  # header + one row per episode, none repeated


def test_on_cpu_runs_the_command_and_its_children_on_that_cpu():
    cpu = max(os.sched_getaffinity(0))
    child = "import os, subprocess, sys; print(sorted(os.sched_getaffinity(0))); sys.stdout.flush(); " \
            "subprocess.run([sys.executable, '-c', 'import os; print(sorted(os.sched_getaffinity(0)))'])"
    res = subprocess.run(on_cpu([sys.executable, "-c", child], cpu), capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == [f"[{cpu}]", f"[{cpu}]"]
