"""WebSource: the EPWSource interface over the replica, and a dataset build through it."""
from __future__ import annotations

import json
from pathlib import Path


from replica_fixtures import loopback_only, make_site, manifest, mirror, site  # noqa: F401 (fixtures)
from replica_site import Fault
from weatherfit.source_spec import resolve_source
from weatherfit.sources import ENTRY_COLUMNS, EPWSource
from weatherfit.scrape.web_source import WebSource

BASE = "USA_AZ_Davis-Monthan.AFB.722745_TMY3"


def test_entries_and_fetch(site, manifest, tmp_path):
    src = WebSource("energyplus", base_url=site.url, cache=tmp_path, progress=False, rate=None)
    assert isinstance(src, EPWSource)
    ent = src.entries()
    assert list(ent.columns[:len(ENTRY_COLUMNS)]) == ENTRY_COLUMNS
    assert {"latitude", "longitude", "url_epw", "url_zip"} <= set(ent.columns)
    assert list(ent["stem"]) == [s.title for s in site.stations]
    assert (ent["origin"] == ent["url_epw"]).all() and ent["latitude"].notna().all()
    assert len(src.us_tmy3()) == len(site.stations)
    want = list(ent["stem"][:3])
    broken = site.by_title[ent["stem"][3]]
    site.inject(broken.s3_path("epw"), Fault("status", 404, times=None))
    got = src.fetch(want + [broken.title, "USA_ZZ_Nowhere.999999_TMY3"])
    assert sorted(got) == sorted(want)
    for stem, path in got.items():
        assert path.parent == tmp_path / "epw" / "energyplus" and path.name == f"{stem}.epw"
        assert src.outcomes.set_index("title").loc[stem, "sha256"] == manifest[stem]
    assert src.failures[broken.title].startswith("HTTP 404") and broken.s3_path("epw") in src.failures[broken.title]
    assert "not in the catalogue" in src.failures["USA_ZZ_Nowhere.999999_TMY3"]
    # Only what was asked for was downloaded, and a second fetch is served from the cache.
    assert len(site.file_requests()) == 4
    again = src.fetch(want)
    assert again == got and len(site.file_requests()) == 4
    assert "EnergyPlus weather site" in src.describe() and site.url in src.describe()
    src.close()


def test_onebuilding_source(make_site, tmp_path):
    site = make_site(titles=[BASE, "USA_CO_Denver.Intl.AP.725650_TMY3"])
    src = WebSource("onebuilding", base_url=site.url, cache=tmp_path, progress=False, rate=None)
    ent = src.entries()
    assert (ent["origin"] == ent["url_zip"]).all()
    stems = list(ent["stem"])
    assert "USA_AZ_Tucson-Davis-Monthan.AFB.722745_TMY3" in stems
    got = src.fetch(stems)
    assert sorted(got) == sorted(stems) and all(p.suffix == ".epw" for p in got.values())
    assert "climate.onebuilding.org" in src.describe()


def test_resolve_source_uses_the_environment_override(site, tmp_path, monkeypatch):
    monkeypatch.setenv("WEATHERFIT_ENERGYPLUS_URL", site.url)
    src = resolve_source("energyplus")
    assert isinstance(src, WebSource) and len(src.entries()) == len(site.stations)


def test_dataset_build_downloads_only_what_it_uses(make_site, mirror, tmp_path):
    from weatherfit.dataset import build_dataset

    site = make_site(n=12)
    src = WebSource("energyplus", base_url=site.url, cache=tmp_path / "cache", progress=False, rate=None)
    base = mirror / "AZ" / f"{BASE}.epw.gz"
    out = build_dataset(src, n=2, seed=0, out=tmp_path / "ds", base_path=base, progress=False,
                        log=lambda _m: None)
    prov = json.loads((out / "provenance.json").read_text())
    assert len(prov["inputs"]) == 2
    fetched = {r.path for r in site.file_requests()}
    assert len(fetched) == 2 and len(site.file_requests()) == 2
    for item in prov["inputs"]:
        assert item["origin"].startswith(site.url) and item["origin"].endswith(f"{item['station']}.epw")
        assert item["sha256"] == site.by_title[item["station"]].sha256
        assert Path(item["origin"][len(site.url):]) in {Path(p) for p in fetched}
        assert item["final_url"] == item["origin"]  # no redirect here; recorded all the same
    assert "mirror catalogue" in prov["source"]
