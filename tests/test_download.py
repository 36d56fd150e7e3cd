"""Downloads against the loopback replica: full crawl, fault injection, cache hits,
interruption and resume, rate limit and worker bound measured on the server."""
from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from replica_fixtures import loopback_only, make_site, manifest, mirror, site  # noqa: F401 (fixtures)
from replica_site import Fault
from weatherfit.scrape.catalog import catalog
from weatherfit.scrape.download import _DestLock, download, summarize
from weatherfit.scrape.download_index import INDEX_NAME
from weatherfit.epw import read_epw
from weatherfit.scrape.session import user_agent

REPO = Path(__file__).resolve().parents[1]
# Loopback HTTP against the replica: seconds each; a hang (a stuck lock, a request without a
# timeout) fails in two minutes rather than at the global limit.
pytestmark = pytest.mark.timeout(120)
#: Short timeouts and backoff so that fault tests take fractions of a second.
FAST = dict(timeout=(5.0, 3.0), backoff_factor=0.02, retries=2, rate=None, progress=False)


def _sha(path: Path) -> str:
    import hashlib

    return hashlib.sha256(path.read_bytes()).hexdigest()


def assert_clean(dest: Path, manifest: dict[str, str]) -> list[Path]:
    """No temp file left, and every .epw under its final name is complete and the mirror's bytes."""
    assert not list(dest.glob("*.part")) and not list(dest.glob(".*.part"))
    epws = sorted(dest.glob("*.epw"))
    for p in epws:
        assert _sha(p) == manifest[p.stem], f"{p.name}: bytes differ from the mirror"
    return epws


def one(out, title):
    return out.set_index("title").loc[title]


def test_full_crawl_gets_each_station_once_with_the_right_sha256(make_site, manifest, tmp_path):
    # All 200 mirrored stations (~10 s): every one fetched exactly once, bytes as in MANIFEST.csv.
    site = make_site()
    cat = catalog(base_url=site.url, cache=tmp_path)
    assert len(cat) == 200
    out = download(cat, dest=tmp_path / "d", cache=tmp_path, workers=4, rate=100, progress=False)
    assert (out["status"] == "downloaded").all(), summarize(out)
    paths = [r.path for r in site.file_requests()]
    assert len(paths) == 200 and set(paths) == {st.s3_path("epw") for st in site.stations}
    assert all(r.status == 200 for r in site.file_requests())
    assert dict(zip(out["title"], out["sha256"], strict=True)) == manifest
    assert len(assert_clean(tmp_path / "d", manifest)) == 200
    with sqlite3.connect(tmp_path / INDEX_NAME) as db:
        rows = db.execute("SELECT url, path, sha256, bytes, http_status, status, fetched_at "
                          "FROM downloads").fetchall()
    assert len(rows) == 200 and all(r[4] == 200 and r[5] == "ok" and r[6] for r in rows)
    assert {Path(r[1]).stem: r[2] for r in rows} == manifest
    assert {r[0] for r in rows} == {site.url + p for p in paths}


def test_second_run_is_all_cache_hits_with_no_file_request(site, manifest, tmp_path):
    cat = catalog(base_url=site.url, cache=tmp_path)
    first = download(cat, cache=tmp_path, **FAST)
    assert (first["status"] == "downloaded").all()
    n_files = len(site.file_requests())
    n_all = len(site.requests)
    second = download(catalog(base_url=site.url, cache=tmp_path), cache=tmp_path, **FAST)
    assert (second["status"] == "cached").all()
    assert len(site.file_requests()) == n_files and len(site.requests) == n_all  # not even the catalogue
    assert list(second["sha256"]) == list(first["sha256"])
    # Default destination: <cache>/epw/<source>/
    assert all(Path(p).parent == tmp_path / "epw" / "energyplus" for p in second["path"])
    # A file changed on disk is no longer a cache hit: only it is fetched again.
    victim = Path(second.loc[3, "path"])
    victim.write_bytes(victim.read_bytes()[:-10])
    third = download(cat, cache=tmp_path, **FAST)
    assert third["status"].tolist().count("downloaded") == 1 and third.loc[3, "status"] == "downloaded"
    assert len(site.file_requests()) == n_files + 1
    assert_clean(victim.parent, manifest)


def test_same_url_into_another_folder_is_copied_not_fetched(site, manifest, tmp_path):
    cat = catalog(base_url=site.url, cache=tmp_path).head(3)
    download(cat, dest=tmp_path / "a", cache=tmp_path, **FAST)
    n = len(site.file_requests())
    out = download(cat, dest=tmp_path / "b", cache=tmp_path, **FAST)
    assert (out["status"] == "cached").all() and len(site.file_requests()) == n
    assert out["reason"].str.startswith("copied from").all()
    assert len(assert_clean(tmp_path / "b", manifest)) == 3


def test_503_then_success(site, tmp_path):
    cat = catalog(base_url=site.url, cache=tmp_path).head(2)
    st = site.by_title[cat.title[0]]
    site.inject(st.s3_path("epw"), Fault("status", 503), Fault("status", 502))
    out = download(cat, cache=tmp_path, **FAST)
    row = one(out, st.title)
    assert row.status == "downloaded" and row.attempts == 3
    assert [r.status for r in site.requests_for(st.s3_path("epw"))] == [503, 502, 200]


def test_5xx_until_retries_run_out_is_a_recorded_failure(site, tmp_path):
    cat = catalog(base_url=site.url, cache=tmp_path).head(2)
    st = site.by_title[cat.title[1]]
    site.inject(st.s3_path("epw"), Fault("status", 500, times=None))
    out = download(cat, dest=tmp_path / "d", cache=tmp_path, **FAST)
    row = one(out, st.title)
    assert row.status == "failed" and row.reason == "HTTP 500 Internal Server Error after 2 retries"
    assert row.http_status == 500 and len(site.requests_for(st.s3_path("epw"))) == 3
    assert row.attempts == 3
    assert not (tmp_path / "d" / f"{st.title}.epw").exists()
    assert one(out, cat.title[0]).status == "downloaded"  # the run went on


def test_429_retry_after_is_waited_for(site, tmp_path):
    cat = catalog(base_url=site.url, cache=tmp_path).head(1)
    st = site.by_title[cat.title[0]]
    site.inject(st.s3_path("epw"), Fault("status", 429, retry_after="1"))
    out = download(cat, cache=tmp_path, **FAST)  # backoff 0.02 s: only Retry-After explains a 1 s gap
    reqs = site.requests_for(st.s3_path("epw"))
    assert out.status[0] == "downloaded" and [r.status for r in reqs] == [429, 200]
    assert reqs[1].start - reqs[0].end >= 0.95


def test_retry_after_longer_than_the_cap_is_shortened(site, tmp_path):
    cat = catalog(base_url=site.url, cache=tmp_path).head(1)
    st = site.by_title[cat.title[0]]
    site.inject(st.s3_path("epw"), Fault("status", 503, retry_after="3600"))
    out = download(cat, cache=tmp_path, retry_after_max=0.3, **FAST)
    reqs = site.requests_for(st.s3_path("epw"))
    assert out.status[0] == "downloaded" and [r.status for r in reqs] == [503, 200]
    # measured on the server: the retry waited the cap, not the hour (load only adds to it,
    # and a minute is still 60 times shorter than what was asked for)
    assert 0.3 - 0.05 <= reqs[1].start - reqs[0].end < 60


def test_connection_reset_mid_body(site, manifest, tmp_path):
    cat = catalog(base_url=site.url, cache=tmp_path).head(3)
    once, always = (site.by_title[t] for t in cat.title[:2])
    site.inject(once.s3_path("epw"), Fault("reset", after=300_000))
    site.inject(always.s3_path("epw"), Fault("reset", after=300_000, times=None))
    out = download(cat, dest=tmp_path / "d", cache=tmp_path, **FAST)
    assert one(out, once.title).status == "downloaded"
    assert [r.fault for r in site.requests_for(once.s3_path("epw"))] == ["reset", None]
    bad = one(out, always.title)
    assert bad.status == "failed" and "gave up after 3 attempts" in bad.reason
    assert "connection" in bad.reason
    assert not (tmp_path / "d" / f"{always.title}.epw").exists()
    assert len(assert_clean(tmp_path / "d", manifest)) == 2


def test_response_slower_than_the_read_timeout(site, manifest, tmp_path):
    cat = catalog(base_url=site.url, cache=tmp_path).head(3)
    headers, body = (site.by_title[t] for t in cat.title[:2])
    site.inject(headers.s3_path("epw"), Fault("slow_headers", delay=1.5))  # then fine
    site.inject(body.s3_path("epw"), Fault("slow_body", delay=1.5, times=None))  # stalls mid-body
    out = download(cat, dest=tmp_path / "d", cache=tmp_path, **{**FAST, "retries": 1, "timeout": (5.0, 0.5)})
    assert one(out, headers.title).status == "downloaded"
    assert len(site.requests_for(headers.s3_path("epw"))) == 2
    bad = one(out, body.title)
    assert bad.status == "failed" and "read timeout" in bad.reason
    assert len(site.requests_for(body.s3_path("epw"))) == 2
    assert len(assert_clean(tmp_path / "d", manifest)) == 2


def test_truncated_body(site, manifest, tmp_path):
    cat = catalog(base_url=site.url, cache=tmp_path).head(3)
    once, always = (site.by_title[t] for t in cat.title[:2])
    site.inject(once.s3_path("epw"), Fault("truncate", after=1000))
    site.inject(always.s3_path("epw"), Fault("truncate", after=500_000, times=None))
    out = download(cat, dest=tmp_path / "d", cache=tmp_path, **FAST)
    assert one(out, once.title).status == "downloaded"
    bad = one(out, always.title)
    assert bad.status == "failed" and bad.reason.startswith("truncated body")
    assert f" of {always.bytes} bytes (Content-Length)" in bad.reason
    assert len(site.requests_for(always.s3_path("epw"))) == 3
    assert len(assert_clean(tmp_path / "d", manifest)) == 2


def test_html_page_404_and_invalid_epw_are_recorded_failures(site, manifest, tmp_path):
    cat = catalog(base_url=site.url, cache=tmp_path).head(4)
    html, missing, broken = (site.by_title[t] for t in cat.title[:3])
    site.inject(html.s3_path("epw"), Fault("html", times=None))
    site.inject(missing.s3_path("epw"), Fault("status", 404, times=None))
    site.inject(broken.s3_path("epw"), Fault("bad_epw", times=None))
    out = download(cat, dest=tmp_path / "d", cache=tmp_path, **FAST)
    r = one(out, html.title)
    assert r.status == "failed" and r.reason.startswith("an HTML page was served instead of a .epw")
    r = one(out, missing.title)
    assert r.status == "failed" and r.reason == "HTTP 404 Not Found" and r.http_status == 404
    r = one(out, broken.title)
    assert r.status == "failed" and r.reason.startswith("read_epw rejected the file")
    assert "100 data rows" in r.reason and str(tmp_path) not in r.reason
    for st in (html, missing, broken):  # permanent failures are not retried
        assert len(site.requests_for(st.s3_path("epw"))) == 1
    assert [p.stem for p in assert_clean(tmp_path / "d", manifest)] == [cat.title[3]]
    text = summarize(out)
    assert text.startswith("4 files: 1 downloaded") and "3 failed" in text and "HTTP 404" in text


def test_zip_with_design_days_and_bad_zips(site, manifest, tmp_path):
    cat = catalog(base_url=site.url, cache=tmp_path).head(4)
    good, no_epw, evil = (site.by_title[t] for t in cat.title[:3])
    site.inject(no_epw.s3_path("zip"), Fault("zip_no_epw", times=None))
    site.inject(evil.s3_path("zip"), Fault("zip_traversal", times=None))
    dest = tmp_path / "box" / "d"
    out = download(cat, dest=dest, cache=tmp_path, keep_design_days=True, **FAST)
    r = one(out, good.title)
    assert r.status == "downloaded" and r.kind == "zip" and r.sha256 == manifest[good.title]
    assert sorted(Path(p).suffix for p in r.extras) == [".ddy", ".stat"]
    assert (dest / f"{good.title}.ddy").read_text().lstrip().startswith("!")
    assert "Site:Location" in (dest / f"{good.title}.ddy").read_text()
    assert f"WMO Station {good.wmo}" in (dest / f"{good.title}.stat").read_text()
    r = one(out, no_epw.title)
    assert r.status == "failed" and "holds no .epw" in r.reason
    r = one(out, evil.title)
    assert r.status == "failed" and "unsafe" in r.reason
    assert not list((tmp_path / "box").glob("*.epw")) and not list(tmp_path.glob("*.epw"))
    assert len(assert_clean(dest, manifest)) == 2
    # Second run with design days: cache hits; a run without them is a hit too.
    n = len(site.file_requests())
    again = download(cat, dest=dest, cache=tmp_path, keep_design_days=True, **FAST)
    assert one(again, good.title).status == "cached"
    assert len(site.file_requests()) == n + 2  # only the two bad zips are tried again
    # Size cap on members, checked against a real zip.
    capped = download(cat.tail(1), dest=tmp_path / "c", cache=tmp_path / "c2", keep_design_days=True,
                      max_member_bytes=10_000, **FAST)
    assert capped.status[0] == "failed" and "over the 10000-byte cap" in capped.reason[0]
    assert not list((tmp_path / "c").glob("*.epw")) and not list((tmp_path / "c").glob(".*.part"))


def test_onebuilding_zips(make_site, manifest, tmp_path):
    site = make_site(titles=["USA_AZ_Davis-Monthan.AFB.722745_TMY3", "USA_CO_Denver.Intl.AP.725650_TMY3"])
    cat = catalog("onebuilding", base_url=site.url, cache=tmp_path)
    out = download(cat, cache=tmp_path, **FAST)
    assert (out["status"] == "downloaded").all() and set(out["kind"]) == {"zip"}
    dest = tmp_path / "epw" / "onebuilding"
    assert sorted(p.name for p in dest.glob("*.epw")) == [
        "USA_AZ_Tucson-Davis-Monthan.AFB.722745_TMY3.epw", "USA_CO_Denver.Intl.AP.725650_TMY3.epw"]
    by_wmo = {st.wmo: st.title for st in site.stations}
    for row in out.itertuples():
        assert row.sha256 == manifest[by_wmo[row.title.rsplit(".", 1)[1][:6]]]


def test_interrupted_by_a_hook_then_resumed(make_site, manifest, tmp_path):
    site = make_site(n=10)
    cat = catalog(base_url=site.url, cache=tmp_path)
    dest = tmp_path / "d"
    seen = []

    def stop_after_three(outcome):
        seen.append(outcome)
        if len(seen) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        download(cat, dest=dest, cache=tmp_path, workers=2, rate=20, progress=False,
                 on_result=stop_after_three)
    partial = assert_clean(dest, manifest)
    assert 3 <= len(partial) < 10
    with sqlite3.connect(tmp_path / INDEX_NAME) as db:
        indexed = db.execute("SELECT COUNT(*) FROM downloads WHERE status = 'ok'").fetchone()[0]
    assert indexed == len(partial)  # every file on disk is indexed, even those finished while stopping
    before = len(site.file_requests())
    out = download(cat, dest=dest, cache=tmp_path, workers=2, rate=20, progress=False)
    assert out["status"].tolist().count("cached") == len(partial)
    assert out["status"].tolist().count("downloaded") == 10 - len(partial)
    assert len(site.file_requests()) - before == 10 - len(partial)
    assert len(assert_clean(dest, manifest)) == 10


def _cli(site_url: str, cache: Path, dest: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "weatherfit", "scrape", "--all", "--base-url", site_url, "--cache",
            str(cache), "--dest", str(dest), "--workers", "2", "--quiet", *extra]


def test_killed_subprocess_then_resumed(make_site, manifest, tmp_path):
    site = make_site(n=10)
    cache, dest = tmp_path / "cache", tmp_path / "d"
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen(_cli(site.url, cache, dest, "--rate", "4"), env=env, cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while len(list(dest.glob("*.epw"))) < 3:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the scrape made no progress"
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)  # no cleanup handler can run
    finally:
        proc.wait(timeout=30)
    done = assert_clean_finals(dest, manifest)
    assert 3 <= len(done) < 10
    before = len(site.file_requests())
    rerun = subprocess.run(_cli(site.url, cache, dest, "--rate", "50"), env=env, cwd=REPO,
                           capture_output=True, text=True, timeout=120)
    assert rerun.returncode == 0, rerun.stderr
    fetched = len(site.file_requests()) - before
    # Files renamed but not yet indexed when killed (at most one per worker) are fetched again.
    assert 10 - len(done) <= fetched <= 10 - len(done) + 2
    assert len(assert_clean(dest, manifest)) == 10


def assert_clean_finals(dest: Path, manifest: dict[str, str]) -> list[Path]:
    """After a kill, temp files may remain, but every final .epw is complete."""
    epws = sorted(dest.glob("*.epw"))
    for p in epws:
        assert _sha(p) == manifest[p.stem]
        read_epw(p)
    return epws


def test_rate_limit_holds_on_the_server_side(make_site, tmp_path, monkeypatch):
    """Every attempt (the retry too) takes a limiter slot 1/rate after the previous one, and
    the server sees no request before its slot; the server-side spacing is then checked
    against the configured rate with the tolerance this run's own latency spread allows
    (client and server share the monotonic clock: the replica runs in this process). No
    wall-clock bound, so a loaded machine cannot fail it."""
    from weatherfit.scrape.session import RateLimiter

    slots: list[float] = []
    real_wait = RateLimiter.wait

    def recording_wait(self, key):
        t = time.monotonic()
        delay = real_wait(self, key)
        if self.interval > 0:
            slots.append(t + delay)  # the slot reserved (early by the lock wait, microseconds)
        return delay

    monkeypatch.setattr(RateLimiter, "wait", recording_wait)
    site = make_site(n=10)
    cat = catalog(base_url=site.url, cache=tmp_path)
    st = site.by_title[cat.title[0]]
    site.inject(st.s3_path("epw"), Fault("status", 503))  # the retry must queue for a slot too
    rate = 8.0
    slots.clear()  # (the catalogue requests above went through their own session)
    out = download(cat, cache=tmp_path, workers=4, rate=rate, backoff_factor=0, progress=False)
    assert (out["status"] == "downloaded").all()
    starts = sorted(r.start for r in site.file_requests())
    slots.sort()
    assert len(starts) == 11 and len(slots) == len(starts)  # one slot per attempt
    eps = 1e-3
    assert all(b - a >= 1 / rate - eps for a, b in zip(slots, slots[1:], strict=False)), np.diff(slots)
    # the k-th request the server saw started no earlier than the k-th slot
    latency = np.array(starts) - np.array(slots)
    assert latency.min() >= -eps, latency
    jitter = float(latency.max() - latency.min())
    print(f"\nlatency from slot to server: {1000 * latency.min():.1f}-{1000 * latency.max():.1f} ms")
    for i in range(len(starts)):
        for j in range(i + 1, len(starts)):
            assert starts[j] - starts[i] >= (j - i) / rate - jitter - eps, (i, j, np.diff(starts))


def test_worker_bound_holds_on_the_server_side(make_site, tmp_path):
    site = make_site(n=9, delay=0.3)
    cat = catalog(base_url=site.url, cache=tmp_path)
    out = download(cat, cache=tmp_path, workers=3, rate=None, progress=False)
    assert (out["status"] == "downloaded").all()
    assert 2 <= site.max_active <= 3


def test_user_agent_names_the_project_and_its_url(site, tmp_path):
    download(catalog(base_url=site.url, cache=tmp_path).head(1), cache=tmp_path, **FAST)
    uas = {r.headers.get("User-Agent") for r in site.requests}
    assert uas == {user_agent()}
    assert user_agent().startswith("weatherfit/") and "https://github.com/weatherfit/weatherfit" in user_agent()


def test_default_cache_respects_xdg(site, tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    out = download(catalog(base_url=site.url).head(1), **FAST)
    assert Path(out.path[0]).parent == tmp_path / "xdg" / "weatherfit" / "epw" / "energyplus"
    assert (tmp_path / "xdg" / "weatherfit" / INDEX_NAME).is_file()
    assert list((tmp_path / "xdg" / "weatherfit" / "catalog").glob("*.json"))


def test_a_second_run_on_the_same_folder_is_refused(site, tmp_path):
    cat = catalog(base_url=site.url, cache=tmp_path).head(1)
    with _DestLock(tmp_path / "d"):
        with pytest.raises(RuntimeError, match="another weatherfit download is writing"):
            download(cat, dest=tmp_path / "d", cache=tmp_path, **FAST)
    assert site.file_requests() == []


def test_rows_without_links_or_with_unsafe_titles(tmp_path):
    rows = [{"title": "../../etc/passwd", "url_epw": "http://127.0.0.1:1/x.epw"},
            {"title": "USA_AZ_X.722745_TMY3"}]
    out = download(rows, cache=tmp_path, **FAST)
    assert out.status.tolist() == ["failed", "failed"]
    assert "unsafe" in out.reason[0] and "no .epw or .zip link" in out.reason[1]


def test_cli_exit_status(site, tmp_path, capsys):
    from weatherfit.cli import main

    args = ["scrape", "--n", "3", "--seed", "1", "--base-url", site.url, "--cache", str(tmp_path),
            "--rate", "50", "--retries", "0", "--quiet"]
    assert main(args + ["--report", str(tmp_path / "r.csv")]) == 0
    assert (tmp_path / "r.csv").read_text().count("downloaded") == 3
    for st in site.stations:
        site.inject(st.s3_path("epw"), Fault("status", 404, times=None))
    assert main(args[:-1] + ["--cache", str(tmp_path / "other"), "--seed", "2"]) == 1
    err = capsys.readouterr().err
    assert "0 downloaded" in err and "HTTP 404" in err
    assert main(["catalog", "--base-url", site.url, "--cache", str(tmp_path), "--format", "json",
                 "--quiet"]) == 0
    assert '"title":"USA_' in capsys.readouterr().out.replace(" ", "")
