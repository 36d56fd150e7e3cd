"""Training run folders: one process at a time (flock), the sweep skips a locked run and
bounds each run's process, state files reach the disk before they replace the old ones,
and a stranger's run.json cannot make the loader build a huge network."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from process_helpers import REPO, alive as _alive, hold_lock as _hold, repo_env as _env

ZOO_RUN = REPO / "runs" / "zoo" / "vanilla-s0"


#: The lock file inside a run folder (weatherfit.plumbing.locks.LOCK_NAME).
LOCK_NAME = ".weatherfit.lock"


def test_a_second_training_process_on_a_run_folder_is_refused(tmp_path):
    out = tmp_path / "run"
    with _hold(out / LOCK_NAME):
        res = subprocess.run([sys.executable, "-m", "training", "train", "--algo", "vanilla", "--timesteps", "24",
                              "--episode-days", "1", "--out", str(out), "--quiet"], capture_output=True,
                             text=True, timeout=300, env=_env(), cwd=tmp_path)
    assert res.returncode == 2, res.stderr[-2000:]
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "another training run is writing to" in lines[0] and str(out) in lines[0]
    assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME]  # nothing was started


def test_train_holds_the_lock_while_it_runs(tmp_path, monkeypatch):
    from training.runs import train_run as train_mod
    from training.runs.run_lock import run_is_locked
    from weatherfit.plumbing.locks import FolderBusy

    seen = {}

    def body(cfg, out, **kw):
        seen["locked"] = run_is_locked(out)
        with pytest.raises(FolderBusy):
            train_mod.train(cfg, out, **kw)  # a second caller, even in this process
        return Path(out)

    locked = train_mod.locked_run(body)
    locked(None, tmp_path / "r")
    assert seen["locked"] and not run_is_locked(tmp_path / "r")  # released on return


def _hanging_command(pid_file: Path) -> list[str]:
    # Stands in for `python -m training train`: starts a child and never advances. Both carry
    # the PID file's path in their command line, so the test can find them without it.
    code = ("import os, subprocess, sys, time\n"
            f"child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(3600)', {str(pid_file)!r}])\n"
            f"open({str(pid_file)!r}, 'w').write(f'{{os.getpid()}} {{child.pid}}')\n"
            "time.sleep(3600)\n")
    return [sys.executable, "-c", code, str(pid_file)]


def _processes_naming(marker: str) -> list[int]:
    """PIDs of live processes whose command line contains ``marker`` (Linux /proc)."""
    found = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            if marker.encode() in cmdline.read_bytes() and _alive(int(cmdline.parent.name)):
                found.append(int(cmdline.parent.name))
        except (OSError, ValueError):
            pass
    return found


def test_sweep_kills_a_run_past_its_limit_and_skips_a_locked_one(tmp_path, monkeypatch, capsys):
    from training.runs import sweep as sweep_mod

    # On this kernel a process started in a new session (as the sweep starts each run) can
    # wait seconds for its first time slice while both CPUs are busy: a short limit may then
    # kill the stand-in before it has started its child. Every try checks the kill; tries
    # repeat until one got as far as the child, whose death is the point of the test.
    for attempt in range(4):
        pid_file = tmp_path / f"pids-{attempt}"
        ran = tmp_path / f"ran-dr-{attempt}"
        hang, touch = _hanging_command(pid_file), [sys.executable, "-c", f"open({str(ran)!r}, 'w').write('x')"]
        monkeypatch.setattr(sweep_mod.SweepRun, "command",
                            lambda self, t, a, hang=hang, touch=touch: hang if self.algo == "vanilla" else touch)
        out = tmp_path / f"zoo-{attempt}"
        with _hold(out / "dr-s0" / LOCK_NAME):
            t0 = time.monotonic()
            table = sweep_mod.sweep(["vanilla", "dr"], [0], 24, out, workers=2, quiet=True, run_timeout=3.0)
            wall = time.monotonic() - t0
        rows = table.set_index("algo")
        assert rows.loc["vanilla", "note"].startswith("timeout: killed after 3 s")
        assert rows.loc["vanilla", "rc"] != 0
        assert rows.loc["dr", "note"] == "skipped: locked by another process"
        assert not ran.exists()  # the locked run's command never ran
        assert "skipping dr-s0: another process is training it" in capsys.readouterr().err
        assert wall < 60
        assert "[sweep] timeout" in (out / "vanilla-s0" / "train.log").read_text()
        deadline = time.monotonic() + 10
        while _processes_naming(str(pid_file)) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not _processes_naming(str(pid_file)), "the timed-out run (or its child) is still running"
        if pid_file.exists():
            parent, child = map(int, pid_file.read_text().split())
            assert not _alive(parent) and not _alive(child)
            break
    else:
        pytest.fail("in 4 tries the stand-in run never started its child within the 3 s limit")


def test_default_run_limit_is_generous():
    from training.runs.sweep import default_run_timeout

    # The zoo's runs took 188-402 s for 20,160 steps.
    assert default_run_timeout(20160) > 10 * 402


def test_state_files_are_fsynced_before_they_replace_the_old_ones(tmp_path, monkeypatch):
    import torch

    from training.runs.checkpoint import save_checkpoint
    from training.runs.run_files import write_json

    events: list[tuple[str, str]] = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        events.append(("fsync", os.readlink(f"/proc/self/fd/{fd}")))
        return real_fsync(fd)

    def replace(src, dst, *a, **kw):
        events.append(("replace", f"{src} -> {dst}"))
        return real_replace(src, dst, *a, **kw)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)

    def synced_before_rename(final: Path) -> bool:
        for k, (kind, what) in enumerate(events):
            if kind == "replace" and what.endswith(f"-> {final}"):
                src = what.split(" -> ")[0]
                return ("fsync", src) in events[:k]
        return False

    write_json(tmp_path / "run.json", {"status": "running"})
    assert synced_before_rename(tmp_path / "run.json")

    from evaluation.store import atomic_write_table
    import pyarrow as pa

    atomic_write_table(pa.table({"x": [1]}), tmp_path / "ep.ok.parquet")
    assert synced_before_rename(tmp_path / "ep.ok.parquet")

    class Model:  # what save_checkpoint reads from a CurriculumPPO
        num_timesteps, _n_updates, _episode_num, ep_info_buffer = 24, 1, 1, []

        def __init__(self):
            self.policy = torch.nn.Linear(2, 2)
            self.policy.optimizer = torch.optim.Adam(self.policy.parameters())

    events.clear()
    latest = save_checkpoint(tmp_path, Model(), {"buffer": []}, {"episodes": 1})
    tmp_dirs = [w.split(" -> ")[0] for k, w in events if k == "replace" and w.endswith(f"-> {latest}")]
    assert tmp_dirs, events
    synced = {w for k, w in events if k == "fsync"}
    for name in ("policy.pt", "optimizer.pt", "torch_rng.pt", "state.json"):
        assert f"{tmp_dirs[0]}/{name}" in synced, name
    assert tmp_dirs[0] in synced  # the folder's entries too


@pytest.mark.skipif(not (ZOO_RUN / "run.json").is_file(), reason="needs the committed zoo run")
def test_a_huge_network_in_a_strangers_run_json_is_refused_quickly(tmp_path):
    from evaluation.agents import resolve_agent

    run = tmp_path / "stranger"
    run.mkdir()
    info = json.loads((ZOO_RUN / "run.json").read_text())
    info["policy_kwargs"]["hidden_sizes"] = [20000, 20000]
    (run / "run.json").write_text(json.dumps(info))
    shutil.copy(ZOO_RUN / "model.zip", run / "model.zip")
    t0 = time.monotonic()
    with pytest.raises(ValueError, match=r"hidden_sizes \[20000, 20000\].*over the 64 MiB cap"):
        resolve_agent(str(run))
    from training.runs.trained_agent import load_agent

    with pytest.raises(ValueError, match="over the 64 MiB cap"):
        load_agent(run)
    for bad in ([], [0], [64, "x"], [8] * 40, 5):
        info["policy_kwargs"]["hidden_sizes"] = bad
        (run / "run.json").write_text(json.dumps(info))
        with pytest.raises(ValueError, match="hidden_sizes must be"):
            load_agent(run)
    assert time.monotonic() - t0 < 30
    # Through the CLI: one line, exit 2, nothing evaluated.
    info["policy_kwargs"]["hidden_sizes"] = [20000, 20000]
    (run / "run.json").write_text(json.dumps(info))
    res = subprocess.run([sys.executable, "-m", "evaluation", "run", "--agents", str(run), "--scenarios", "phi0",
                          "--out", str(tmp_path / "res"), "--quiet"], capture_output=True, text=True,
                         timeout=300, env=_env())
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert "hidden_sizes" in res.stderr and not (tmp_path / "res").exists()
