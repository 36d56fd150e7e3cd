"""EPW files from the EnergyPlus weather site or climate.onebuilding.org.

An :class:`weatherfit.sources.EPWSource`: the catalogue gives the entries, and
:meth:`WebSource.fetch` downloads (politely, cached, resumable) only the stems asked for.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pandas as pd

from weatherfit.scrape.catalog import catalog
from weatherfit.scrape.download import download, download_url
from weatherfit.scrape.http_cache import DEFAULT_MAX_AGE
from weatherfit.plumbing.paths import resolve_cache
from weatherfit.scrape.session import (DEFAULT_BACKOFF_FACTOR, DEFAULT_RATE, DEFAULT_RETRIES,
                                DEFAULT_TIMEOUT, make_session)
from weatherfit.scrape.sites import resolve_site
from weatherfit.sources import ENTRY_COLUMNS, EPWSource

_SITE_NAMES = {"energyplus": "EnergyPlus weather site (energyplus.net)",
               "onebuilding": "climate.onebuilding.org"}


class WebSource(EPWSource):
    """A weather website as an EPW source.

    Parameters
    ----------
    site : "energyplus" or "onebuilding".
    base_url : mirror replacing the site's hosts (also ``WEATHERFIT_ENERGYPLUS_URL`` /
        ``WEATHERFIT_ONEBUILDING_URL``; see :mod:`weatherfit.scrape.sites`).
    cache : cache folder (catalogue, download index, and by default the EPWs under
        ``<cache>/epw/<site>/``).
    dest : folder for the downloaded EPWs instead.
    country, dataset : catalogue filters (default USA, TMY3).
    files_url : energyplus only: separate mirror of the S3 file host.
    max_age : seconds the cached catalogue is reused before revalidation.
    workers, rate, retries, backoff_factor, timeout : see :func:`weatherfit.scrape.download.download`.
    keep_design_days : fetch zips and keep ``.ddy``/``.stat`` beside each EPW.
    progress : tqdm bars while downloading.

    Attributes
    ----------
    failures : stem -> reason, for stems :meth:`fetch` could not deliver.
    outcomes : every download outcome so far (DataFrame, see :func:`download`).
    """

    def __init__(self, site: str = "energyplus", base_url: str | None = None,
                 cache: str | os.PathLike | None = None, *, dest: str | os.PathLike | None = None,
                 country: str | None = "USA", dataset: str | None = "TMY3",
                 files_url: str | None = None, max_age: float = DEFAULT_MAX_AGE,
                 workers: int = 4, rate: float | None = DEFAULT_RATE, retries: int = DEFAULT_RETRIES,
                 backoff_factor: float = DEFAULT_BACKOFF_FACTOR,
                 timeout: tuple[float, float] = DEFAULT_TIMEOUT, keep_design_days: bool = False,
                 progress: bool = True) -> None:
        self.site = resolve_site(site, base_url, files_url)  # validates site and URLs now
        self.base_url, self.files_url = base_url, files_url
        self.cache = resolve_cache(cache)
        self.dest = Path(dest) if dest is not None else self.cache / "epw" / site
        self.country, self.dataset, self.max_age = country, dataset, max_age
        self.keep_design_days, self.progress = keep_design_days, progress
        self._download_kw: dict[str, Any] = dict(workers=workers, rate=rate, retries=retries,
                                                 backoff_factor=backoff_factor, timeout=timeout)
        # One session for the catalogue and every batch: one rate limiter, one pool.
        self._session = make_session(rate=rate, retries=retries, backoff_factor=backoff_factor,
                                     pool_size=workers, allowed_hosts=self.site.allowed_hosts())
        self._catalog: pd.DataFrame | None = None
        self.failures: dict[str, str] = {}
        self.outcomes = pd.DataFrame()
        #: stem -> the URL the file's bytes came from after redirects (for provenance).
        self.final_urls: dict[str, str] = {}

    def close(self) -> None:
        """Close the HTTP session."""
        self._session.close()

    def catalog(self) -> pd.DataFrame:
        """The site's catalogue (filtered), fetched once per instance through the disk cache."""
        if self._catalog is None:
            self._catalog = catalog(self.site.source, country=self.country, dataset=self.dataset,
                                    base_url=self.base_url, files_url=self.files_url,
                                    cache=self.cache, max_age=self.max_age, session=self._session,
                                    timeout=self._download_kw["timeout"])
        return self._catalog

    def entries(self) -> pd.DataFrame:
        """One row per location.

        :data:`weatherfit.sources.ENTRY_COLUMNS` (origin = the URL :meth:`fetch` downloads)
        plus latitude, longitude (NaN for onebuilding, whose index page gives none), url_epw,
        url_zip, page.
        """
        cat = self.catalog()
        origin = [download_url(r, self.keep_design_days)[1] for r in cat.to_dict("records")]
        df = pd.DataFrame({"stem": cat["title"], "country": cat["country"], "state": cat["state"],
                           "station": cat["station"], "wmo": cat["wmo"], "dataset": cat["dataset"],
                           "origin": origin, "latitude": cat["latitude"],
                           "longitude": cat["longitude"], "url_epw": cat["url_epw"],
                           "url_zip": cat["url_zip"], "page": cat["page"]})
        return df[ENTRY_COLUMNS + [c for c in df.columns if c not in ENTRY_COLUMNS]]

    def fetch(self, stems: list[str]) -> dict[str, Path]:
        """Download (or find in the cache) the EPWs of ``stems``.

        Returns
        -------
        stem -> local path of a validated EPW; stems left out are in :attr:`failures`
        with the reason (not in the catalogue, HTTP error, invalid file, ...).
        """
        cat = self.catalog()
        wanted = list(dict.fromkeys(stems))
        known = set(cat["title"])
        for stem in wanted:
            if stem not in known:
                self.failures[stem] = f"not in the catalogue of {self.describe()}"
        rows = cat[cat["title"].isin(wanted)]
        if rows.empty:
            return {}
        out = download(rows, dest=self.dest, cache=self.cache, session=self._session,
                       keep_design_days=self.keep_design_days, progress=self.progress,
                       **self._download_kw)
        self.outcomes = pd.concat([self.outcomes, out], ignore_index=True)
        paths = {}
        for row in out.itertuples():
            if row.status in ("downloaded", "cached"):
                paths[row.title] = Path(row.path)
                if isinstance(row.final_url, str) and row.final_url:
                    self.final_urls[row.title] = row.final_url
                self.failures.pop(row.title, None)
            else:
                self.failures[row.title] = f"{row.reason} ({row.url})"
        return paths

    def describe(self) -> str:
        """E.g. ``EnergyPlus weather site (energyplus.net), catalogue https://...``."""
        where = "mirror " if self.site.overridden else ""
        return (f"{_SITE_NAMES[self.site.source]}, {where}catalogue "
                f"{self.site.catalog_url(self.country if self.site.source == 'onebuilding' else None)}")
