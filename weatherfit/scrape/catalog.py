"""Catalogue of downloadable EPW locations: energyplus.net or climate.onebuilding.org.

energyplus.net is a single-page app whose lists are all built from one file,
``assets/weather/master.geojson``: one point feature per location whose link
properties (``epw``, ``ddy``, ``stat``, ``all``, ``dir``, ``mos``) are HTML anchor
strings such as ``<a href=https://...epw>Download Weather File</a>``. We read that
file directly (no browser). climate.onebuilding.org is static: a country index page
links one zip per location with hrefs relative to the country folder.

Anchors and pages are parsed with :mod:`html.parser`; regular expressions are used
only on file stems (``USA_AZ_Davis-Monthan.AFB.722745_TMY3``), never on markup.
"""
from __future__ import annotations

import json
import os
from collections.abc import Iterable
from html.parser import HTMLParser
from pathlib import PurePosixPath
from urllib.parse import unquote, urlsplit

import numpy as np
import pandas as pd
import requests

from weatherfit.plumbing.paths import resolve_cache
from weatherfit.scrape.http_cache import DEFAULT_MAX_AGE, fetch_document
from weatherfit.scrape.session import DEFAULT_TIMEOUT, make_session
from weatherfit.scrape.sites import Site, resolve_site
from weatherfit.stems import parse_stem

#: Columns of a catalogue, in order.
COLUMNS: tuple[str, ...] = (
    "title", "dataset", "period", "country", "state", "wmo", "station", "latitude", "longitude",
    "url_epw", "url_ddy", "url_stat", "url_zip", "url_mos", "page", "region", "source",
)
#: master.geojson link property -> catalogue column.
_LINK_PROPERTIES = {"epw": "url_epw", "ddy": "url_ddy", "stat": "url_stat", "all": "url_zip",
                    "mos": "url_mos", "dir": "page"}
# <ISO3>_[<ST>_]<station>.<WMO>_<dataset>[.<period>] -- e.g. USA_AZ_Davis-Monthan.AFB.722745_TMY3,
# DZA_Algiers.603900_IWEC, USA_MA_Boston-Logan.Intl.AP.725090_TMYx.2009-2023

class CatalogError(ValueError):
    """A catalogue document could not be understood; the message names URL and problem."""


class _AnchorParser(HTMLParser):
    """Collects ``(href, text)`` of every ``<a>`` element."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.anchors: list[tuple[str, str]] = []
        self._href: str | None = None
        self._text: list[str] = []

    def handle_starttag(self, tag, attrs):
        if tag == "a":
            href = dict(attrs).get("href")
            if href is not None:
                self._href, self._text = href, []

    def handle_data(self, data):
        if self._href is not None:
            self._text.append(data)

    def handle_endtag(self, tag):
        if tag == "a" and self._href is not None:
            self.anchors.append((self._href, "".join(self._text).strip()))
            self._href = None

    def close(self):
        super().close()
        if self._href is not None:  # an anchor left open at the end still has its href
            self.anchors.append((self._href, "".join(self._text).strip()))
            self._href = None


def anchors(markup: str) -> list[tuple[str, str]]:
    """``(href, text)`` of the anchors in an HTML fragment or page."""
    parser = _AnchorParser()
    parser.feed(markup)
    parser.close()
    return parser.anchors


def _link(value: object) -> str | None:
    """URL held by a master.geojson link property: an anchor string or a bare URL."""
    if not isinstance(value, str) or not value.strip():
        return None
    found = anchors(value)
    if found:
        return found[0][0].strip() or None
    text = value.strip()
    return text if "<" not in text and " " not in text else None



def parse_energyplus_geojson(body: bytes, url: str, site: Site) -> pd.DataFrame:
    """Catalogue rows from the bytes of master.geojson.

    Parameters
    ----------
    body : the document.
    url : where it came from (relative links are resolved against it; errors name it).
    site : effective energyplus URLs (links to upstream hosts are mapped onto a mirror).

    Returns
    -------
    DataFrame with :data:`COLUMNS`, one row per feature that has a title.
    """
    head = body[:256].lstrip().lower()
    if head.startswith(b"<"):
        raise CatalogError(f"{url}: got an HTML page, not master.geojson (the site's app shell "
                           "or an error page); check the base URL")
    try:
        doc = json.loads(body)
    except ValueError as exc:
        raise CatalogError(f"{url}: not valid JSON ({exc})") from exc
    features = doc.get("features") if isinstance(doc, dict) else None
    if not isinstance(features, list):
        raise CatalogError(f"{url}: no 'features' list: not a GeoJSON FeatureCollection")
    if not features:
        raise CatalogError(f"{url}: the FeatureCollection has no features")
    rows = []
    for feat in features:
        if not isinstance(feat, dict):
            continue
        props = feat.get("properties") or {}
        if not isinstance(props, dict):
            continue
        title = str(props.get("title") or "").strip()
        if not title:
            continue
        row: dict[str, object] = {"title": title, "source": "energyplus"}
        for prop, col in _LINK_PROPERTIES.items():
            href = _link(props.get(prop))
            row[col] = site.resolve(href, url) if href else None
        geometry = feat.get("geometry")
        coords = (geometry.get("coordinates") if isinstance(geometry, dict) else None) or [None, None]
        try:
            row["longitude"], row["latitude"] = float(coords[0]), float(coords[1])
        except (TypeError, ValueError, IndexError):
            row["longitude"] = row["latitude"] = np.nan
        parsed = parse_stem(title)
        row.update({key: parsed[key] for key in ("station", "wmo", "dataset", "period")})
        # Region, country and state come from the download path, as on the site itself:
        # <region>/<ISO3>/[<ST>/]<title>/<title>.<ext>
        region = country = state = None
        link = row["url_epw"] or row["url_zip"]
        if link:
            parts = [unquote(p) for p in PurePosixPath(urlsplit(str(link)).path).parts]
            # Located by the region folder so that a mirror's path prefix does not matter.
            idx = next((i for i, p in enumerate(parts) if "wmo_region" in p.lower()), None)
            if idx is not None:
                folders = parts[idx + 1:-1]
                if folders and folders[-1] == title:
                    folders = folders[:-1]
                region = parts[idx]
                country = folders[0] if folders else None
                state = folders[1] if len(folders) > 1 else None
        country = country or parsed["country"]
        if state == "CA-Zones":  # California climate-zone files: a folder, not a state
            state = "CA"
        row.update(region=region, country=country, state=state or parsed["state"])
        rows.append(row)
    return _frame(rows)


def parse_onebuilding_page(body: bytes, url: str, site: Site) -> pd.DataFrame:
    """Catalogue rows from a climate.onebuilding.org country index page.

    Every ``<a href>`` ending in ``.zip`` is a location (hrefs are relative to the
    page's folder, e.g. ``AZ_Arizona/USA_AZ_Tucson-Davis-Monthan.AFB.722745_TMY3.zip``).
    The page gives no coordinates: latitude/longitude are NaN (they are in the EPW).
    """
    text = body.decode("utf-8", errors="replace")
    rows, seen = [], set()
    for href, _text in anchors(text):
        target = site.resolve(href, url)
        path = urlsplit(target).path
        name = unquote(PurePosixPath(path).name)
        if not name.lower().endswith(".zip"):
            continue
        title = name[:-4]
        if title in seen:
            continue
        seen.add(title)
        parsed = parse_stem(title)
        folder = unquote(PurePosixPath(path).parent.name)
        # State folders are <ST>_<State_Name>; the stem says the same for US/CAN files.
        folder_state = folder.split("_", 1)[0] if "_" in folder else None
        state = parsed["state"] or (folder_state if folder_state and len(folder_state) <= 3 else None)
        rows.append({"title": title, "source": "onebuilding", "url_zip": target, "page": url,
                     "country": parsed["country"], "state": state, "station": parsed["station"],
                     "wmo": parsed["wmo"], "dataset": parsed["dataset"], "period": parsed["period"],
                     "latitude": np.nan, "longitude": np.nan, "region": None})
    if not rows:
        what = "an HTML page" if "<" in text[:1024] else "not an HTML page"
        raise CatalogError(f"{url}: {what} without any .zip link; expected a climate.onebuilding.org "
                           "country index page (check the base URL, or the page layout changed)")
    return _frame(rows)


def _frame(rows: list[dict]) -> pd.DataFrame:
    df = pd.DataFrame(rows, columns=list(COLUMNS))
    df["latitude"] = pd.to_numeric(df["latitude"], errors="coerce").astype(float)
    df["longitude"] = pd.to_numeric(df["longitude"], errors="coerce").astype(float)
    return df


def filter_catalog(df: pd.DataFrame, country: str | None = "USA",
                   state: str | Iterable[str] | None = None,
                   dataset: str | Iterable[str] | None = "TMY3") -> pd.DataFrame:
    """Rows matching country (ISO3), state(s) and dataset(s); None keeps all. Case-insensitive."""
    def _norm(v):
        if v is None:
            return None
        return {v.upper()} if isinstance(v, str) else {str(x).upper() for x in v}

    mask = pd.Series(True, index=df.index)
    for col, want in (("country", _norm(country)), ("state", _norm(state)),
                      ("dataset", _norm(dataset))):
        if want is not None:
            mask &= df[col].fillna("").str.upper().isin(want)
    return df[mask].sort_values("title", kind="stable").reset_index(drop=True)


def catalog(source: str = "energyplus", country: str | None = "USA",
            state: str | Iterable[str] | None = None, dataset: str | Iterable[str] | None = "TMY3",
            base_url: str | None = None, cache: str | os.PathLike | None = None,
            max_age: float = DEFAULT_MAX_AGE, *, files_url: str | None = None,
            page: str | None = None, session: requests.Session | None = None,
            timeout: tuple[float, float] = DEFAULT_TIMEOUT) -> pd.DataFrame:
    """The catalogue of EPW locations of a site, filtered.

    Parameters
    ----------
    source : "energyplus" (master.geojson) or "onebuilding" (country index page).
    country : ISO3 code (``"USA"``); None = every country (energyplus only).
    state : two-letter state code(s); None = all.
    dataset : "TMY3", "TMYx", "IWEC", ... (or several); None = all.
    base_url : mirror replacing the site (and energyplus's file host); see
        :mod:`weatherfit.scrape.sites` for the environment variables.
    cache : cache folder (default :func:`weatherfit.plumbing.paths.cache_dir`).
    max_age : seconds the cached catalogue is reused without asking the server;
        after that it is revalidated with a conditional GET.
    files_url : energyplus only: mirror of the S3 file host, if separate.
    page : onebuilding only: index page path relative to the site root, for
        countries not in :data:`weatherfit.scrape.sites.ONEBUILDING_COUNTRY_PAGES`.
    session : HTTP session to use (default: a new polite session).
    timeout : (connect, read) seconds.

    Returns
    -------
    DataFrame with columns :data:`COLUMNS` (one row per location, sorted by title);
    ``attrs`` hold ``catalog_url``, ``fetched_at`` (Unix s), ``how``
    (fetched/revalidated/fresh/stale) and ``sha256`` of the catalogue document.
    """
    site = resolve_site(source, base_url, files_url)
    url = site.catalog_url(country if source == "onebuilding" else None, page)
    cache_dir = resolve_cache(cache) / "catalog"
    own = session is None
    session = session or make_session(allowed_hosts=site.allowed_hosts())
    try:
        doc = fetch_document(session, url, cache_dir, max_age=max_age, timeout=timeout)
    finally:
        if own:
            session.close()
    if source == "energyplus":
        df = parse_energyplus_geojson(doc.body, url, site)
    else:
        df = parse_onebuilding_page(doc.body, url, site)
    out = filter_catalog(df, country, state, dataset)
    out.attrs.update(catalog_url=url, fetched_at=doc.fetched_at, how=doc.how, sha256=doc.sha256,
                     source=source, allowed_hosts=sorted(site.allowed_hosts()))
    return out
