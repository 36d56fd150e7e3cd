"""The scraper contacts only the configured sites: catalogue links to other hosts, user
info in a link, redirects off the site and https -> http downgrades are refused with a
reason and never fetched; a symlink at a destination file name is not followed."""
from __future__ import annotations

import json

import pytest
import requests

from replica_fixtures import loopback_only, make_site, manifest, mirror, site  # noqa: F401 (fixtures)
from replica_site import Fault
from weatherfit.scrape.catalog import catalog
from weatherfit.scrape.download import download
from weatherfit.scrape.session import make_session
from weatherfit.scrape.sites import resolve_site

FAST = dict(timeout=(5.0, 3.0), backoff_factor=0.02, retries=1, rate=None, progress=False)


def _relink(site, edits: dict[int, str]) -> None:
    """Serve a catalogue whose feature ``k`` links its .epw to ``edits[k]`` (no zip link)."""
    doc = json.loads(site.make_geojson())
    feats = [f for f in doc["features"] if f["properties"]["title"].startswith("USA_")]
    for k, url in edits.items():
        feats[k]["properties"]["epw"] = f"<a href={url}>Download Weather File</a>"
        feats[k]["properties"]["all"] = ""
    site.set_geojson(json.dumps(doc).encode())


def test_links_to_other_hosts_or_with_user_info_are_refused_unfetched(make_site, tmp_path):
    site, other = make_site(n=4), make_site(n=4)
    st = site.stations
    path = st[0].s3_path("epw")
    host = site.url.split("//", 1)[1]
    _relink(site, {0: f"{other.url}{path}",                                        # another host
                   1: f"https://energyplus-weather.s3.amazonaws.com@{host}{st[1].s3_path('epw')}",
                   2: f"ftp://{host}{st[2].s3_path('epw')}"})                       # not http(s)
    cat = catalog(base_url=site.url, cache=tmp_path)
    out = download(cat, dest=tmp_path / "d", cache=tmp_path, **FAST).set_index("title")
    by_title = {s.title: s for s in st}
    refused = out[out["status"] == "failed"]
    assert len(refused) == 3 and len(out) == 4
    reasons = " | ".join(refused["reason"])
    assert "not one of the configured sites" in reasons and "user info" in reasons
    assert "not an http(s) URL" in reasons
    assert all(r.startswith("refused: ") for r in refused["reason"])
    assert other.requests == []  # nothing went to the other host
    ok = out[out["status"] == "downloaded"]
    assert len(ok) == 1 and (tmp_path / "d" / f"{ok.index[0]}.epw").is_file()
    assert set(refused.index) <= set(by_title)
    # Only the one allowed file was requested from the configured site.
    assert len(site.file_requests()) == 1


def test_redirects_are_checked_hop_by_hop_and_the_final_url_recorded(make_site, tmp_path):
    site, other = make_site(n=3), make_site(n=3)
    a, b, c = site.stations
    # a: redirected to another host -> refused; b: redirected within the site -> followed.
    site.inject(a.s3_path("epw"), Fault("redirect", 302, location=f"{other.url}{a.s3_path('epw')}",
                                        times=None))
    site.inject(b.s3_path("epw"), Fault("redirect", 301, location=b.s3_path("epw") + "?moved=1"))
    cat = catalog(base_url=site.url, cache=tmp_path)
    out = download(cat, dest=tmp_path / "d", cache=tmp_path, **FAST).set_index("title")
    assert out.loc[a.title, "status"] == "failed"
    assert out.loc[a.title, "reason"].startswith("refused: ")
    assert "not one of the configured sites" in out.loc[a.title, "reason"]
    assert other.requests == []
    assert out.loc[b.title, "status"] == "downloaded"
    assert out.loc[b.title, "final_url"].endswith("?moved=1")
    assert out.loc[c.title, "final_url"] == out.loc[c.title, "url"]
    # The index keeps the final URL too (provenance of the bytes).
    import sqlite3

    con = sqlite3.connect(tmp_path / "downloads.sqlite")
    got = dict(con.execute("SELECT title, final_url FROM downloads WHERE status = 'ok'").fetchall())
    assert got[b.title].endswith("?moved=1")


def test_https_to_http_redirect_is_refused():
    from weatherfit.scrape.session import URLRefused

    session = make_session(rate=None, allowed_hosts=resolve_site("energyplus").allowed_hosts())
    resp = requests.Response()
    resp.status_code, resp.url = 302, "https://energyplus.net/assets/weather/master.geojson"
    resp.headers["Location"] = "http://energyplus.net/assets/weather/master.geojson"
    resp.request = requests.Request("GET", resp.url).prepare()
    with pytest.raises(URLRefused, match="downgrades https to http"):
        session.get_redirect_target(resp)
    resp.headers["Location"] = "/assets/weather/other.geojson"  # same scheme: allowed
    assert session.get_redirect_target(resp) == "/assets/weather/other.geojson"


def test_the_session_refuses_hosts_outside_the_allowlist_before_connecting(site):
    from weatherfit.scrape.session import URLRefused

    session = make_session(rate=None, retries=0, allowed_hosts=resolve_site("energyplus", site.url).allowed_hosts())
    with pytest.raises(URLRefused, match="not one of the configured sites"):
        session.get("http://127.0.0.2:9/x.epw", timeout=(1, 1))
    assert session.get(f"{site.url}/assets/weather/master.geojson", timeout=(5, 5)).status_code == 200


def test_base_url_with_user_info_is_refused():
    with pytest.raises(ValueError, match="user info"):
        resolve_site("energyplus", "https://energyplus.net@127.0.0.1:8765")


def test_a_symlink_at_the_destination_name_is_not_followed(site, tmp_path):
    cat = catalog(base_url=site.url, cache=tmp_path).head(2)
    dest = tmp_path / "d"
    dest.mkdir()
    outside = tmp_path / "precious.txt"
    outside.write_text("not an EPW; must survive\n")
    title = cat.loc[0, "title"]
    (dest / f"{title}.epw").symlink_to(outside)
    out = download(cat, dest=dest, cache=tmp_path, **FAST).set_index("title")
    assert outside.read_text() == "not an EPW; must survive\n"
    assert (dest / f"{title}.epw").is_symlink()
    assert out.loc[title, "status"] == "failed" and "symbolic link" in out.loc[title, "reason"]
    assert out.loc[cat.loc[1, "title"], "status"] == "downloaded"


def test_published_files_get_normal_permissions(site, tmp_path):
    import os

    old = os.umask(0o022)
    try:
        cat = catalog(base_url=site.url, cache=tmp_path).head(1)
        out = download(cat, dest=tmp_path / "d", cache=tmp_path, keep_design_days=True, **FAST)
    finally:
        os.umask(old)
    files = [out.loc[0, "path"], *out.loc[0, "extras"]]
    assert len(files) == 3
    for f in files:
        assert oct(os.stat(f).st_mode & 0o777) == oct(0o644), f  # not mkstemp's 0600
