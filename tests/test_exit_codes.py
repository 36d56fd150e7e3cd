"""Exit codes, one matrix per CLI: 0 all done, 1 work ran and something failed (the
summary says what; rerun to retry), 2 refused before any work (bad value, folder not
ours or in use), 130 interrupted (finished work is kept)."""
from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import time

import pytest

from process_helpers import REPO, hold_lock as _hold, repo_env as _env

from replica_fixtures import loopback_only, make_site, manifest, mirror, site  # noqa: F401 (fixtures)
from replica_site import Fault


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_scrape_exit_codes(make_site, tmp_path, capsys):
    from weatherfit.cli import main

    site = make_site(n=4)
    base = ["scrape", "--base-url", site.url, "--rate", "50", "--retries", "0", "--backoff", "0", "--quiet"]

    def run(*extra: str) -> tuple[int, str]:
        try:
            rc = main([*base, *extra])
        except SystemExit as exc:  # argparse's refusal
            rc = exc.code
        return rc, capsys.readouterr().err

    # All files obtained: 0.
    assert run("--n", "2", "--cache", str(tmp_path / "c0"), "--dest", str(tmp_path / "d0"))[0] == 0
    # Partial failure: one of four files is 404 -> 1, the others are kept.
    site.inject(site.stations[1].s3_path("epw"), Fault("status", 404, times=None))
    rc, err = run("--all", "--cache", str(tmp_path / "c1"), "--dest", str(tmp_path / "d1"))
    assert rc == 1 and "HTTP 404" in err
    assert len(list((tmp_path / "d1").glob("*.epw"))) == 3
    # Catalogue down (nothing listening): 1, one line naming the URL.
    down = f"http://127.0.0.1:{_free_port()}"
    rc = main(["scrape", "--base-url", down, "--retries", "0", "--quiet", "--cache", str(tmp_path / "c2"),
               "--dest", str(tmp_path / "d2")])
    err = capsys.readouterr().err
    assert rc == 1 and down in err and len(err.strip().splitlines()) == 1
    # No location matches the filters: 1.
    rc, err = run("--state", "ZZ", "--cache", str(tmp_path / "c3"), "--dest", str(tmp_path / "d3"))
    assert rc == 1 and "has no location matching" in err
    # Destination locked by another run: 2, nothing fetched.
    before = len(site.file_requests())
    with _hold(tmp_path / "d4" / ".weatherfit-download.lock"):
        rc, err = run("--n", "2", "--cache", str(tmp_path / "c4"), "--dest", str(tmp_path / "d4"))
    assert rc == 2 and "another weatherfit download is writing" in err
    assert len(err.strip().splitlines()) == 1 and len(site.file_requests()) == before
    # A bad value: 2 (every flag is in test_cli_bad_input.py).
    rc, err = run("--workers", "0", "--dest", str(tmp_path / "d5"))
    assert rc == 2 and "--workers" in err and not (tmp_path / "d5").exists()


def test_scrape_ctrl_c_exits_130_and_keeps_finished_files(make_site, tmp_path):
    site = make_site(n=8, delay=0.4)
    dest = tmp_path / "d"
    cmd = [sys.executable, "-m", "weatherfit", "scrape", "--all", "--base-url", site.url, "--cache",
           str(tmp_path / "c"), "--dest", str(dest), "--workers", "1", "--rate", "50", "--quiet"]
    proc = subprocess.Popen(cmd, env=_env(), cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while not list(dest.glob("*.epw")):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "interrupted; run the same command again to resume" in err and "Traceback" not in err
    assert 1 <= len(list(dest.glob("*.epw"))) < 8 and not list(dest.glob(".*.part"))


def test_fit_exit_codes(tmp_path, base_epw, packaged_weather):
    good = sorted(packaged_weather.glob("USA_*_TMY3.epw"))[0]
    bad = tmp_path / "bad.epw"
    bad.write_text("LOCATION,nowhere\n")

    def fit(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "weatherfit", "fit", *args, "--base", str(base_epw)],
                              capture_output=True, text=True, env=_env(), timeout=300)

    assert fit(str(good)).returncode == 0
    res = fit(str(bad), str(good))
    assert res.returncode == 1 and "bad.epw" in res.stderr and res.stdout.count("\n") == 6  # header + 5
    res = subprocess.run([sys.executable, "-m", "weatherfit", "fit", str(good), "--base", str(bad)],
                         capture_output=True, text=True, env=_env(), timeout=300)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1 and "--base" in res.stderr


def test_dataset_exit_codes(tmp_path, base_epw, packaged_weather):
    src = tmp_path / "src"
    src.mkdir()
    files = sorted(packaged_weather.glob("USA_*_TMY3.epw"))[:3]
    for f in files:
        shutil.copy(f, src / f.name)
    (src / files[0].name).write_text("<html>not an EPW</html>")

    def dataset(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "weatherfit", "dataset", "--source", str(src), "--base",
                               str(base_epw), "--quiet", *args], capture_output=True, text=True, env=_env(),
                              timeout=600)

    assert dataset("--n", "2", "--out", str(tmp_path / "ok")).returncode == 0
    # Fits ran, too few good stations: 1 (nothing written).
    res = dataset("--n", "3", "--out", str(tmp_path / "few"))
    assert res.returncode == 1 and "only 2 good stations" in res.stderr and not (tmp_path / "few").exists()
    # The source is too small for --n: refused before any fit, 2.
    res = dataset("--n", "5", "--out", str(tmp_path / "big"))
    assert res.returncode == 2 and "offers 3 US TMY3 stations" in res.stderr
    # A folder we did not write, or one another build holds: 2.
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    res = dataset("--n", "2", "--out", str(mine))
    assert res.returncode == 2 and (mine / "notes.txt").read_text() == "keep"
    with _hold(tmp_path / "ok" / ".weatherfit.lock"):
        res = dataset("--n", "2", "--out", str(tmp_path / "ok"))
    assert res.returncode == 2 and "another dataset build" in res.stderr


@pytest.mark.energyplus
def test_evaluation_exit_codes(tmp_path):
    def evaluate(out: str, *args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "evaluation", "run", "--agents", "rbc", "--scenarios", "phi0",
                               "--fidelity", "1h", "--episode-days", "1", "--workers", "1", "--quiet", "--out",
                               str(tmp_path / out), *args], capture_output=True, text=True, env=_env(),
                              timeout=600)

    assert evaluate("ok").returncode == 0
    # Every episode past a tiny wall-clock limit: recorded as failed ("timeout"), exit 1.
    res = evaluate("slow", "--episode-timeout", "0.001")
    assert res.returncode == 1 and "1 episode(s) failed" in res.stderr
    import pandas as pd

    df = pd.read_parquet(tmp_path / "slow" / "episodes.parquet")
    assert (df["status"] == "failed").all() and df["error"].str.startswith("timeout: ").all()
    # Another evaluation holds the folder: 2, nothing run.
    with _hold(tmp_path / "ok" / ".lock"):
        res = evaluate("ok", "--seeds", "1")
    assert res.returncode == 2 and "another evaluation is writing" in res.stderr
    assert len(pd.read_parquet(tmp_path / "ok" / "episodes.parquet")) == 1
