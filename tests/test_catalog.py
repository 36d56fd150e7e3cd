"""Catalogue: anchor parsing, master.geojson and onebuilding pages from the replica,
mirror overrides, disk cache with conditional GET."""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import requests

from replica_fixtures import loopback_only, make_site, manifest, mirror, site  # noqa: F401 (fixtures)
from replica_site import GEOJSON, OB_PAGE, SPA_SHELL, Fault
from weatherfit.scrape.catalog import CatalogError, anchors, catalog, parse_energyplus_geojson, parse_stem
from weatherfit.scrape.session import make_session
from weatherfit.scrape.sites import ENERGYPLUS_FILES, resolve_site

# Loopback HTTP against the replica: a hang fails in a minute, not at the global limit.
pytestmark = pytest.mark.timeout(60)


def test_anchor_strings_in_every_spelling():
    url = "https://energyplus-weather.s3.amazonaws.com/a/b/x.epw"
    for markup in (f"<a href={url}>Download Weather File</a>",          # as in master.geojson
                   f'<a href="{url}">Download Weather File</a>',
                   f"<A HREF='{url}' class=btn>Download</A>",
                   f"<a target=_blank href={url}>Download",                # never closed
                   f'<a href="{url.replace("/a/", "/a&amp;/")}">x</a>'):   # entity in the URL
        (href, _text), = anchors(markup)
        assert href == (url if "&amp;" not in markup else url.replace("/a/", "/a&/"))
    assert anchors("Download Weather File") == []


def test_parse_stem_forms():
    assert parse_stem("USA_AZ_Davis-Monthan.AFB.722745_TMY3") == {
        "country": "USA", "state": "AZ", "station": "Davis-Monthan.AFB", "wmo": "722745",
        "dataset": "TMY3", "period": None}
    assert parse_stem("DZA_Algiers.603900_IWEC")["state"] is None
    tmyx = parse_stem("USA_MA_Boston-Logan.Intl.AP.725090_TMYx.2009-2023")
    assert (tmyx["dataset"], tmyx["period"], tmyx["wmo"]) == ("TMYx", "2009-2023", "725090")
    odd = parse_stem("USA_CA_Oakland_CZ2010")
    assert odd["dataset"] == "CZ2010" and odd["wmo"] is None


def test_site_rewrite_maps_both_hosts_onto_one_mirror():
    site = resolve_site("energyplus", "http://127.0.0.1:9/mirror/")
    s3 = f"{ENERGYPLUS_FILES}/north_and_central_america_wmo_region_4/USA/AZ/T/T.epw"
    assert site.rewrite(s3) == "http://127.0.0.1:9/mirror/north_and_central_america_wmo_region_4/USA/AZ/T/T.epw"
    assert site.rewrite("https://energyplus.net/weather-location/x") == "http://127.0.0.1:9/mirror/weather-location/x"
    assert site.rewrite("https://example.org/x.epw") == "https://example.org/x.epw"
    assert site.catalog_url() == "http://127.0.0.1:9/mirror/assets/weather/master.geojson"
    split = resolve_site("energyplus", "http://127.0.0.1:1", files_url="http://127.0.0.1:2")
    assert split.rewrite(s3).startswith("http://127.0.0.1:2/north_")
    assert split.catalog_url().startswith("http://127.0.0.1:1/")
    plain = resolve_site("energyplus")
    assert plain.rewrite(s3) == s3 and plain.catalog_url() == "https://energyplus.net/assets/weather/master.geojson"
    with pytest.raises(ValueError, match="not an http"):
        resolve_site("onebuilding", "ftp://mirror")
    with pytest.raises(ValueError, match="unknown source"):
        resolve_site("noaa")


def test_energyplus_catalogue_from_replica(site, tmp_path):
    df = catalog(base_url=site.url, cache=tmp_path)
    assert list(df["title"]) == [s.title for s in site.stations]  # USA TMY3 only, sorted
    assert df.attrs["how"] == "fetched" and df.attrs["catalog_url"] == site.url + GEOJSON
    for st, row in zip(site.stations, df.itertuples(), strict=False):
        assert (row.state, row.wmo, row.country, row.dataset) == (st.state, st.wmo, "USA", "TMY3")
        assert row.latitude == pytest.approx(st.latitude, abs=0.006)
        assert row.longitude == pytest.approx(st.longitude, abs=0.006)
        assert row.url_epw == site.url + st.s3_path("epw")
        assert row.url_zip == site.url + st.s3_path("zip")
        assert row.url_ddy.endswith(".ddy") and row.url_stat.endswith(".stat")
        assert row.url_mos.endswith(".mos") and row.page.startswith(site.url + "/weather-location/")
    every = catalog(country=None, dataset=None, base_url=site.url, cache=tmp_path)
    extra = every.set_index("title")
    assert len(every) == len(site.stations) + 5
    assert pd.isna(extra.loc["DZA_Algiers.603900_IWEC", "state"])
    assert extra.loc["DZA_Algiers.603900_IWEC", "region"] == "africa_wmo_region_1"
    assert extra.loc["CAN_ON_Toronto.716240_CWEC", ["country", "state", "dataset"]].tolist() == ["CAN", "ON", "CWEC"]
    assert extra.loc["USA_CA_Arcata.725945_CZ2010", "state"] == "CA"
    assert extra.loc["PRI_San.Juan-Luis.Munoz.Marin.Intl.AP.785260_TMY3", "country"] == "PRI"
    az = catalog(state=["az", "AK"], base_url=site.url, cache=tmp_path)
    assert set(az["state"]) == {"AZ", "AK"} and len(az) == sum(s.state in ("AZ", "AK") for s in site.stations)


def test_catalogue_cache_fresh_then_conditional_get(site, tmp_path):
    catalog(base_url=site.url, cache=tmp_path)
    assert len(site.requests_for(GEOJSON)) == 1
    again = catalog(base_url=site.url, cache=tmp_path)  # fresh: no request at all
    assert again.attrs["how"] == "fresh" and len(site.requests_for(GEOJSON)) == 1
    reval = catalog(base_url=site.url, cache=tmp_path, max_age=0)
    reqs = site.requests_for(GEOJSON)
    assert reval.attrs["how"] == "revalidated" and len(reqs) == 2
    assert reqs[-1].status == 304 and reqs[-1].headers.get("If-None-Match")
    assert reqs[-1].headers.get("If-Modified-Since")
    pd.testing.assert_frame_equal(reval, again)
    site.set_geojson(site.make_geojson(site.stations[:3]))  # the upstream catalogue changes
    changed = catalog(base_url=site.url, cache=tmp_path, max_age=0)
    assert changed.attrs["how"] == "fetched" and len(changed) == 3
    assert site.requests_for(GEOJSON)[-1].status == 200
    assert catalog(base_url=site.url, cache=tmp_path).attrs["how"] == "fresh"


def test_catalogue_stale_copy_used_when_site_is_down(make_site, tmp_path):
    site = make_site(n=4)
    catalog(base_url=site.url, cache=tmp_path)
    url = site.url
    site.stop()
    with pytest.warns(RuntimeWarning, match="using the cached copy"):
        df = catalog(base_url=url, cache=tmp_path, max_age=0,
                     session=make_session(retries=0, rate=None))
    assert df.attrs["how"] == "stale" and len(df) == 4
    with pytest.raises(RuntimeError, match="could not fetch the catalogue"):
        catalog(base_url=url, cache=tmp_path / "empty", session=make_session(retries=0, rate=None))


def test_catalogue_rejects_the_app_shell(site, tmp_path):
    site.inject(GEOJSON, Fault("html"))
    with pytest.raises(CatalogError, match="HTML page, not master.geojson"):
        catalog(base_url=site.url, cache=tmp_path)
    # A base URL that is not the site root: the app's 404 shell.
    with pytest.raises(RuntimeError, match="HTTP 404"):
        catalog(base_url=site.url + "/weather", cache=tmp_path, session=make_session(retries=0))
    with pytest.raises(CatalogError, match="not valid JSON"):
        parse_energyplus_geojson(b"{nope", "u", resolve_site("energyplus"))
    with pytest.raises(CatalogError, match="no features"):
        parse_energyplus_geojson(b'{"type":"FeatureCollection","features":[]}', "u", resolve_site("energyplus"))
    site.inject(OB_PAGE, Fault("html"))  # the page is HTML, but holds no zip link
    with pytest.raises(CatalogError, match="without any .zip link"):
        catalog("onebuilding", base_url=site.url, cache=tmp_path)


def test_the_weather_pages_are_an_empty_app_shell(site):
    # Why the catalogue comes from master.geojson: the pages hold no links to files.
    for path in ("/weather", "/weather-region/north_and_central_america_wmo_region_4/USA/AZ"):
        resp = requests.get(site.url + path, timeout=5)
        assert b"<app-root></app-root>" in resp.content
        assert not [h for h, _ in anchors(resp.text) if h.endswith((".epw", ".zip"))]
    assert requests.get(site.url + "/", timeout=5).content == SPA_SHELL


def test_onebuilding_catalogue_from_relative_hrefs(make_site, tmp_path):
    titles = ["USA_AZ_Davis-Monthan.AFB.722745_TMY3", "USA_IL_Chicago-OHare.Intl.AP.725300_TMY3",
              "USA_AK_Fairbanks.Intl.AP.702610_TMY3", "USA_HI_Honolulu.Intl.AP.911820_TMY3",
              "USA_CO_Denver.Intl.AP.725650_TMY3"]
    site = make_site(titles=titles)
    df = catalog("onebuilding", base_url=site.url, cache=tmp_path)
    by_wmo = df.set_index("wmo")
    assert len(df) == 5 and set(df["dataset"]) == {"TMY3"}
    # onebuilding spells some stations differently from energyplus.net
    assert by_wmo.loc["722745", "title"] == "USA_AZ_Tucson-Davis-Monthan.AFB.722745_TMY3"
    assert by_wmo.loc["725300", "station"] == "Chicago.OHare.Intl.AP"
    for st in site.stations:
        row = by_wmo.loc[st.wmo]
        assert row["url_zip"] == site.url + st.ob_path()  # relative and ./ hrefs resolve alike
        assert row["state"] == st.state and row["page"] == site.url + OB_PAGE
    assert df["latitude"].isna().all()  # the index page carries no coordinates
    every = catalog("onebuilding", dataset=None, base_url=site.url, cache=tmp_path)
    tmyx = every[every["dataset"] == "TMYx"]
    assert len(tmyx) == 5 and set(tmyx["period"]) == {"2009-2023"}
    with pytest.raises(ValueError, match="no known onebuilding index page"):
        catalog("onebuilding", country="FRA", base_url=site.url, cache=tmp_path)


def test_environment_variable_override(site, tmp_path, monkeypatch):
    monkeypatch.setenv("WEATHERFIT_ENERGYPLUS_URL", site.url)
    df = catalog(cache=tmp_path)
    assert len(df) == len(site.stations) and df["url_epw"].str.startswith(site.url).all()
    monkeypatch.setenv("WEATHERFIT_ONEBUILDING_URL", site.url)
    assert len(catalog("onebuilding", cache=tmp_path)) == len(site.stations)


def test_default_urls_are_the_real_sites(tmp_path):
    # The loopback guard refuses the real host: proves the default target without network.
    with pytest.raises(RuntimeError, match=r"https://energyplus\.net/assets/weather/master\.geojson"):
        catalog(cache=tmp_path, session=make_session(retries=0, rate=None))
    with pytest.raises(RuntimeError, match=r"https://climate\.onebuilding\.org/WMO_Region_4_North_and_"
                                           r"Central_America/USA_United_States_of_America/index\.html"):
        catalog("onebuilding", cache=tmp_path, session=make_session(retries=0, rate=None))


def test_geojson_without_links_or_geometry_is_tolerated():
    doc = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"title": "USA_AZ_X.722745_TMY3",
                                           "epw": "https://energyplus-weather.s3.amazonaws.com/"
                                                  "north_and_central_america_wmo_region_4/USA/AZ/"
                                                  "USA_AZ_X.722745_TMY3/USA_AZ_X.722745_TMY3.epw"},
         "geometry": None},
        {"type": "Feature", "properties": {}}]}
    df = parse_energyplus_geojson(json.dumps(doc).encode(), "u", resolve_site("energyplus"))
    assert len(df) == 1 and df.loc[0, "state"] == "AZ" and np.isnan(df.loc[0, "latitude"])
    assert pd.isna(df.loc[0, "url_zip"]) and df.loc[0, "url_epw"].endswith(".epw")


def test_package_level_names_are_callable(site, tmp_path):
    import weatherfit
    import weatherfit.scrape.catalog  # the modules live in weatherfit.scrape: no name clash with the functions
    import weatherfit.scrape.download

    df = weatherfit.catalog(base_url=site.url, cache=tmp_path)
    out = weatherfit.download(df.head(1), cache=tmp_path, rate=None, progress=False)
    assert len(df) == len(site.stations) and out.status[0] == "downloaded"
