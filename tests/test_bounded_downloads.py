"""Every download ends in bounded time: a server dripping 2 bytes/s (which never trips the
per-read timeout) fails the file at its deadline, and the first Ctrl-C ends ``scrape``
with status 130 even while a read is blocked. The drip server runs on 127.0.0.1 and stops
dripping by itself after a bounded time."""
from __future__ import annotations

import signal
import subprocess
import sys
import time

from process_helpers import REPO, repo_env
from replica_fixtures import loopback_only, make_site, manifest, mirror, site  # noqa: F401 (fixtures)
from replica_site import Fault

#: How long the test server drips one file before it stops by itself (seconds).
DRIP_FOR = 40.0


def test_a_dripping_server_fails_the_download_at_its_deadline(make_site, tmp_path):
    from weatherfit.scrape.catalog import catalog
    from weatherfit.scrape.download import download

    site = make_site(n=2)
    slow, fast = sorted(site.stations, key=lambda s: s.title)
    site.inject(slow.s3_path("epw"), Fault("drip", after=2, delay=DRIP_FOR, times=None))
    rows = catalog("energyplus", base_url=site.url, cache=tmp_path / "cache")
    floor, rate = 2.0, 1e7  # deadline: 2 s + size at 10 MB/s (about 0.2 s for an EPW)
    t0 = time.monotonic()
    out = download(rows, dest=tmp_path / "dest", cache=tmp_path / "cache", retries=0, backoff_factor=0,
                   rate=None, progress=False, deadline_floor=floor, min_rate=rate, timeout=(5.0, 30.0))
    took = time.monotonic() - t0
    by = out.set_index("title")
    assert by.loc[fast.title, "status"] == "downloaded"
    assert by.loc[slow.title, "status"] == "failed"
    reason = by.loc[slow.title, "reason"]
    assert "download too slow" in reason and "deadline" in reason, reason
    # Ended at the deadline (plus at most one wait for the next 2 bytes), not when the drip stopped.
    assert took < floor + 0.5 + 1.5 + 3.0 < DRIP_FOR, took
    assert not (tmp_path / "dest" / f"{slow.title}.epw").exists()
    assert not [p for p in (tmp_path / "dest").iterdir() if p.name.endswith(".part")]


def test_the_first_ctrl_c_ends_scrape_with_130_while_a_read_is_blocked(make_site, tmp_path):
    site = make_site(n=3)
    for st in site.stations:
        site.inject(st.s3_path("epw"), Fault("drip", after=2, delay=DRIP_FOR, times=None))
    cmd = [sys.executable, "-m", "weatherfit", "scrape", "--all", "--base-url", site.url, "--cache",
           str(tmp_path / "c"), "--dest", str(tmp_path / "d"), "--workers", "2", "--rate", "50", "--quiet"]
    proc = subprocess.Popen(cmd, env=repo_env(), cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        deadline = time.monotonic() + 60
        while not [r for r in site.file_requests() if r.sent > 0]:  # a body is dripping
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the scrape never reached the files"
            time.sleep(0.05)
        time.sleep(0.5)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)  # once
        _, err = proc.communicate(timeout=DRIP_FOR - 10)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, err
    assert took < 10, took  # the drip would hold it for DRIP_FOR s
    assert "interrupted; run the same command again to resume" in err and "Traceback" not in err
    assert not list((tmp_path / "d").glob("*.epw"))
    assert not [p for p in (tmp_path / "d").iterdir() if p.name.endswith(".part")]
